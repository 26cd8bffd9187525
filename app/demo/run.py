"""`teleservo demo floppy --headless`: the guided steps played by a simulated operator, through the link.

Both sites on one simulated clock as in `teleservo run`: the operator's clicks land on the delayed
images the ground holds and are snapped there by the session; the spec goes up the link; the remote
servoes on its own; the report's errors are measured in the true world.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from app.demo import floppy
from app.session.operations import RIGS
from app.session.run import ScriptedSession, _jsonable
from app.session.script import Script
from app.session.truth import OperatorEye, mouth_error

# the world: the disk slipped in the gripper, the drive off its modelled pose
FLOPPY_WORLD = {"scene": "floppy", "object_mm": 10.0, "object_deg": 3.0, "grasp_mm": 5.0, "grasp_deg": 5.0}
# phase 1 holds when the disk ends this close to the mouth (the slot leaves 2.25 mm each side)
MOUTH_MM, MOUTH_DEG = 0.3, 0.1


def run_floppy(seed: int = 1, delay_s: float = 3.0, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Phase 1 of the floppy insertion, headless; the report (as JSON-ready data)."""
    script = Script(Path("<demo floppy>"), {**FLOPPY_WORLD, "seed": seed}, {"delay_s": delay_s}, [])
    runner = ScriptedSession(script, log)
    try:
        eye = OperatorEye(runner.truth.world, runner.catalogue, seed)
        log(f"floppy insertion, seed {seed}, {delay_s:g} s each way: {floppy.clicks()} clicks when none is refused")
        frames = runner.frames(RIGS["external"])
        runner.session.begin("insertion", frames, "targets")  # F from the targets: the tight epipolar band
        clicks, why = floppy.build_phase1(runner.session, frames.index, eye)
        if why:
            log(f"  not dispatched after {clicks} clicks: {why}")
            return {"seed": seed, "status": "rejected", "reason": why, "clicks": clicks, "at_mouth": False}
        log(f"  picked and built in {clicks} clicks")
        rep = runner.run_operation(floppy.PHASE1, built=True)
        err = mouth_error(runner.truth.world, runner.catalogue)
        ok = rep.status == "converged" and err.lateral_mm <= MOUTH_MM and err.angle_deg <= MOUTH_DEG
        log(
            f"  phase 1 {rep.status}{': ' + rep.reason if rep.reason else ''}: the disk {err.lateral_mm:.2f} mm "
            f"off the insertion axis ({err.across_mm:+.2f} across, {err.along_slot_mm:+.2f} along the slot), "
            f"{err.angle_deg:.3f} deg from parallel, {err.stand_off_mm:.1f} mm above the lip (asked "
            f"{floppy.STAND_OFF_MM:g})"
        )
        out = runner.report([rep])
        out.update(
            seed=seed,
            status=rep.status,
            reason=rep.reason,
            mouth=asdict(err) | {"lateral_mm": err.lateral_mm},
            at_mouth=ok,
            clicks=clicks,
            phase1_sim_time_s=rep.remote.get("sim_time_s"),
        )
        return out
    finally:
        runner.close()


def main(demo: str, headless: bool, seed: int, delay_s: float, report: Path | None, log=print) -> int:
    if demo != "floppy":
        log(f"teleservo demo: the {demo} demo is not built yet")
        return 2
    if not headless:
        log("teleservo demo: the guided page mode is not built yet: run it with --headless")
        return 2
    out = run_floppy(seed, delay_s, log)
    if report is not None:
        report.parent.mkdir(parents=True, exist_ok=True)
        report.write_text(json.dumps(out, indent=2, default=_jsonable) + "\n")
    return 0 if out.get("at_mouth") else 1
