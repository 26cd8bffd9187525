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
from app.demo.guide import FloppyGuide, play_phase1
from app.session.checks import held_measurement
from app.session.operations import RIGS
from app.session.run import OperationReport, ScriptedSession, _jsonable
from app.session.script import Script
from app.session.truth import OperatorEye, mouth_error, seat_error
from servo.look_then_move import insertion_goal
from servo.site import ARM_JOINTS

# the world: the disk slipped in the gripper, the drive off its modelled pose
FLOPPY_WORLD = {"scene": "floppy", "object_mm": 10.0, "object_deg": 3.0, "grasp_mm": 5.0, "grasp_deg": 5.0}
FLOPPY_WORLD_ERROR = ",".join(f"{FLOPPY_WORLD[k]:g}" for k in ("object_mm", "object_deg", "grasp_mm", "grasp_deg"))
# the goal for the disk at the end of phase 1 (the slot leaves 2.75 mm across and 3 mm along)
MOUTH_MM, MOUTH_DEG = 0.3, 0.1
SETTLED_S = 1.0  # the arm at rest on the images the operator confirms phase 1 on


def run_floppy(
    seed: int = 1,
    delay_s: float = 3.0,
    log: Callable[[str], None] = print,
    phase1: str = "servo",
    jitter_s: float = 0.0,
    loss: float = 0.0,
    pace: bool = True,
    world: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The floppy insertion, headless: phase 1 to the mouth, then (confirmed) phase 2 into the slot; the
    report (as JSON-ready data). ``phase1`` "look-then-move" is the peer: the same picks triangulated once
    and the arm sent to the believed goal open loop. ``jitter_s`` and ``loss`` impair the link each way;
    ``pace``: the operator takes a person's few seconds a click (the link's time runs on meanwhile);
    ``world``: a script's ``[world]`` keys over the demo's own (calibration_scale, object_mm, ...)."""
    link = {"delay_s": delay_s, "jitter_s": jitter_s, "loss": loss}
    script = Script(Path("<demo floppy>"), {**FLOPPY_WORLD, **(world or {}), "seed": seed}, link, [])
    runner = ScriptedSession(script, log)
    try:
        eye = OperatorEye(runner.truth.world, runner.catalogue, seed, pace=runner.sites.run_for if pace else None)
        log(f"floppy insertion, seed {seed}, {delay_s:g} s each way: {floppy.clicks()} clicks when none is refused")
        frames = runner.frames(RIGS["external"])
        guide = FloppyGuide()
        started = guide.start(runner.session, frames)  # F from the targets: the tight epipolar band
        clicks, why = play_phase1(guide, runner.session, frames.index, eye) if started.ok else (0, started.text)
        if why:
            log(f"  not dispatched after {clicks} clicks: {why}")
            return {"seed": seed, "status": "rejected", "reason": why, "clicks": clicks, "at_mouth": False}
        log(f"  picked and built in {clicks} clicks, {eye.thought_s:.0f} s of the operator's time")
        t0 = runner.sites.clock.now()
        if phase1 == "look-then-move":
            rep = _look_then_move(runner, log)
        else:
            rep = runner.run_operation(floppy.PHASE1, built=True)
        err = mouth_error(runner.truth.world, runner.catalogue)
        ok = rep.status == "converged" and err.lateral_mm <= MOUTH_MM and err.angle_deg <= MOUTH_DEG
        log(
            f"  phase 1 ({phase1}) {rep.status}{': ' + rep.reason if rep.reason else ''}: "
            f"the disk {err.lateral_mm:.2f} mm "
            f"off the insertion axis ({err.across_mm:+.2f} across, {err.along_slot_mm:+.2f} along the slot), "
            f"{err.angle_deg:.3f} deg from parallel, {err.stand_off_mm:.1f} mm above the lip (asked "
            f"{floppy.STAND_OFF_MM:g})"
        )
        reps = [rep]
        seat, elapsed = None, None
        if rep.status == "converged":
            rep2 = _phase2(runner, log)
            reps.append(rep2)
            seat = seat_error(runner.truth.world, runner.catalogue)
            # the seat was reached on the remote when its result left, a downlink delay ago
            elapsed = runner.sites.clock.now() - runner.link.downlink.delay_s - t0
            peak = (rep2.remote.get("measured") or {}).get("peak_force_n", float("nan"))
            log(
                f"  phase 2 {rep2.status}{': ' + rep2.reason if rep2.reason else ''}: the disk "
                f"{'seated' if seat.seated else 'not seated'}, its leading edge {seat.depth_mm:.1f} mm below the lip, "
                f"{seat.floor_gap_mm:.1f} mm above the floor; peak force {peak:.1f} N"
            )
        out = runner.report(reps)
        phase2 = reps[1] if len(reps) > 1 else None
        out.update(
            seed=seed,
            status=rep.status,
            reason=rep.reason,
            mouth=asdict(err) | {"lateral_mm": err.lateral_mm},
            at_mouth=ok,
            clicks=clicks,
            picking_s=eye.thought_s,
            phase1_sim_time_s=rep.remote.get("sim_time_s"),
            phase2_status=phase2.status if phase2 else "not run",
            phase2_reason=phase2.reason if phase2 else "phase 1 did not converge",
            phase2_sim_time_s=phase2.remote.get("sim_time_s") if phase2 else None,
            phase2_measured=phase2.remote.get("measured") if phase2 else None,
            seat=(asdict(seat) | {"seated": seat.seated}) if seat else None,
            seated=bool(seat and seat.seated and phase2.status == "converged"),
            phase1=phase1,
            # dispatch to seated: both phases, the link's delays and the operator's confirmation between
            time_s=elapsed if seat and seat.seated and phase2.status == "converged" else None,
        )
        return out
    finally:
        runner.close()


def _look_then_move(runner: ScriptedSession, log: Callable[[str], None]) -> OperationReport:
    """Phase 1's peer: the session's picks triangulated once with the believed rig, the goal pose solved
    there, and the arm sent to its joints open loop; waits until telemetry shows it there."""
    s = runner.session
    m, rig, joints = held_measurement(s)
    goal = insertion_goal(rig, m, s.roles, runner.believed.kinematics, ARM_JOINTS, joints)
    if isinstance(goal, str):
        return OperationReport("look-then-move", "rejected", goal)
    there, note, moved = runner.move_joints(goal, 60.0)
    if not there:
        why = note or "the arm did not reach the believed goal within 60 s: stopped"
        return OperationReport("look-then-move", "failed", why)
    log(f"  look-then-move: at the believed goal after {moved:.1f} s of motion")
    return OperationReport("look-then-move", "converged", remote={"sim_time_s": moved})


def _phase2(runner: ScriptedSession, log: Callable[[str], None]):
    """The operator confirms phase 1 on the images that came down after it converged (headless: the
    session's checks pass on them), and the guarded insertion goes up."""
    runner.sites.run_for(SETTLED_S)
    frames = runner.frames(RIGS["external"])
    why = floppy.build_phase2(runner.session, frames)
    if why:
        log(f"  phase 2 not dispatched: {why}")
        return OperationReport("guarded insertion", "rejected", why)
    return runner.run_operation(floppy.PHASE2, built=True)


def main(
    demo: str,
    headless: bool,
    seed: int,
    delay_s: float,
    report: Path | None,
    phase1: str = "servo",
    log=print,
    port: int = 8080,
    jitter_s: float = 0.0,
    loss: float = 0.0,
) -> int:
    """A guided demo in the page (its scene and world errors, the guide's folder open), or headless with
    its report: exit 0 when it ended as it should (the disk seated, the ORU held)."""
    from app.demo.oru import ORU_WORLD_ERROR, run_oru

    if demo not in ("floppy", "oru"):
        log(f"teleservo demo: there is no {demo} demo (floppy, oru)")
        return 2
    if not headless:
        import time

        from app.launch import serve

        serve(
            port=port,
            scene=demo,
            delay_s=delay_s,
            seed=seed,
            log_path=Path("sessions") / time.strftime(f"%Y%m%d-%H%M%S-{demo}.log"),
            world_error=FLOPPY_WORLD_ERROR if demo == "floppy" else ORU_WORLD_ERROR,
            guided=True,
        )
        return 0
    impaired = {"jitter_s": jitter_s, "loss": loss}
    if demo == "floppy":
        out = run_floppy(seed, delay_s, log, phase1, **impaired)
    else:
        out = run_oru(seed, delay_s, log, **impaired)
    if report is not None:
        report.parent.mkdir(parents=True, exist_ok=True)
        report.write_text(json.dumps(out, indent=2, default=_jsonable) + "\n")
    return 0 if out.get("seated" if demo == "floppy" else "held") else 1
