"""One run of a campaign: its inputs (``Run``) and what it gives (a row of the table).

The runs are the project's own experiments, each drawn from its seed:
- scene ``home``: the paper's fixture tasks on the external pair (``sim.experiment``), the positioning
  with its look-then-move peer measured from the same start and calibration;
- scene ``oru``: the palm cameras' approach, marking approach and positioning (``sim.hand_experiment``),
  and the ORU grasp demo (``grasp``), whose peer is the hand sent open loop to the model's handle;
- scene ``floppy``: the floppy insertion demo (``insertion``), or the same with phase 1 by
  look-then-move (``insertion look-then-move``);
- a session script (``operation = "script"``), with its ``[world]``'s seed, calibration scale and world
  errors set by the campaign.
Errors are measured in the true world, as each experiment's own meters measure them. A run that raises
is a row with status "failed" and the exception as its reason: a run is never dropped.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

OPERATIONS: dict[str, tuple[str, ...]] = {
    "home": ("positioning", "alignment", "insertion"),
    "oru": ("approach", "marking approach", "palm positioning", "grasp"),
    "floppy": ("insertion", "insertion look-then-move"),
}
DEMOS = {("oru", "grasp"), ("floppy", "insertion"), ("floppy", "insertion look-then-move")}
DEFAULT = "default"  # the world error an operation comes with (a demo's own; none for the servo tasks)


def links(scene: str, operation: str) -> bool:
    """Whether the run goes through the delayed link (the demos and scripts) or runs on one site."""
    return operation == "script" or (scene, operation) in DEMOS


@dataclass(frozen=True)
class Run:
    scene: str
    operation: str  # one of OPERATIONS[scene], or "script"
    calibration_scale: float  # the believed calibration's errors, times the defaults
    world_error: str  # DEFAULT, or "OBJECT_MM,OBJECT_DEG,GRASP_MM,GRASP_DEG"
    seed: int
    script: str = ""  # the session script's path, for operation "script"
    delay_s: float = 0.0  # the link's delay each way, for the runs through it

    def key(self) -> tuple:
        """What makes a run the one it is: a table row with this key is this run, done."""
        return (
            self.scene,
            self.operation,
            self.script,
            float(self.calibration_scale),
            self.world_error,
            int(self.seed),
            float(self.delay_s),
        )


NAN = float("nan")
_CACHE: dict[str, Any] = {}  # this process's experiments, built once and reused across its runs


def experiment(name: str):
    """This process's fixture experiment ("home") or palm-camera experiment ("hand"), built on first use."""
    if name not in _CACHE:
        if name == "home":
            from sim.experiment import Experiment

            _CACHE[name] = Experiment()
        else:
            from sim.hand_experiment import HandExperiment

            _CACHE[name] = HandExperiment()
    return _CACHE[name]


def execute(run: Run) -> dict[str, Any]:
    """The run's row: its inputs, status, reason, true-world errors, sim and wall time."""
    t0 = time.perf_counter()
    try:
        out = _dispatch(run)
    except Exception as e:  # a run's own failure is a result: recorded with its reason, never dropped
        out = {"status": "failed", "ok": False, "reason": f"{type(e).__name__}: {e}"}
    return _blank(run) | out | {"wall_s": time.perf_counter() - t0}


def crashed(run: Run, reason: str) -> dict[str, Any]:
    """The row of a run whose worker died under it."""
    return _blank(run) | {"status": "crashed", "reason": reason}


def _blank(run: Run) -> dict[str, Any]:
    """A row with no figures yet: nan where a run does not measure a figure (gestures: -1)."""
    figures = ("error_mm", "error_deg", "peer_mm", "peer_deg", "start_mm", "start_deg", "sim_s", "wall_s")
    return asdict(run) | {"status": "", "ok": False, "reason": ""} | dict.fromkeys(figures, NAN) | {"gestures": -1}


def _dispatch(run: Run) -> dict[str, Any]:
    if run.operation == "script":
        return _script(run)
    if run.scene == "home":
        return _servo(run)
    if (run.scene, run.operation) in DEMOS:
        return _demo(run)
    return _hand(run)


def _servo(run: Run) -> dict[str, Any]:
    t = experiment("home").trial(run.seed, run.operation, run.calibration_scale)
    return {
        "status": t.status,
        "ok": t.status == "converged",
        "reason": t.reason,
        "error_mm": t.servo_mm,
        "error_deg": t.servo_deg if run.operation != "positioning" else NAN,  # a point has no orientation
        "peer_mm": t.baseline_mm,
        "start_mm": t.start_offset_mm,
        "start_deg": t.start_offset_deg,
        "sim_s": t.sim_time_s,
    }


def _hand(run: Run) -> dict[str, Any]:
    from sim.calibration import CalibrationErrorMagnitudes

    t = experiment("hand").trial(run.seed, run.operation, CalibrationErrorMagnitudes().scaled(run.calibration_scale))
    return {
        "status": t.status,
        "ok": t.status == "converged",
        "reason": t.reason,
        "error_mm": t.error_mm,
        "error_deg": t.error_deg,
        "start_mm": t.start_mm,
        "sim_s": t.sim_time_s,
    }


def _world(run: Run) -> dict[str, Any]:
    """The ``[world]`` keys the campaign sets on a demo or a script."""
    world: dict[str, Any] = {"calibration_scale": float(run.calibration_scale)}
    if run.world_error != DEFAULT:
        from sim.world_error import WorldErrorMagnitudes

        w = WorldErrorMagnitudes.parse(run.world_error)
        world |= {
            "object_mm": w.object_mm,
            "object_deg": w.object_deg,
            "grasp_mm": w.grasp_mm,
            "grasp_deg": w.grasp_deg,
        }
    return world


def _demo(run: Run) -> dict[str, Any]:
    quiet = lambda _line: None  # noqa: E731
    if run.scene == "floppy":
        from app.bench.demos import floppy_ok, floppy_why
        from app.demo.run import run_floppy

        phase1 = "look-then-move" if run.operation.endswith("look-then-move") else "servo"
        r = run_floppy(run.seed, run.delay_s, log=quiet, phase1=phase1, world=_world(run))
        ok, mouth = floppy_ok(r), r.get("mouth") or {}
        sim = [r.get("phase1_sim_time_s"), r.get("phase2_sim_time_s")]
        return {
            "status": "seated" if r.get("seated") else r.get("status", "failed"),
            "ok": ok,
            "reason": "" if ok else floppy_why(r),
            "error_mm": mouth.get("lateral_mm", NAN),
            "error_deg": mouth.get("angle_deg", NAN),
            "sim_s": sum(x for x in sim if x is not None) if sim[0] is not None else NAN,
            "gestures": r.get("clicks", -1),
        }
    from app.bench.demos import oru_ok, oru_why
    from app.demo.oru import run_oru

    r = run_oru(run.seed, run.delay_s, log=quiet, world=_world(run))
    ok, g, peer = oru_ok(r), r.get("grasp") or {}, r.get("look_then_move_grasp") or {}
    return {
        "status": "held" if r.get("held") else r.get("status", "failed"),
        "ok": ok,
        "reason": "" if ok else oru_why(r),
        "error_mm": g.get("mm", NAN),
        "error_deg": g.get("angle_deg", NAN),
        "peer_mm": peer.get("mm", NAN),
        "peer_deg": peer.get("angle_deg", NAN),
        "sim_s": r.get("remote_sim_time_s") or NAN,
        "gestures": r.get("clicks", -1),
    }


def _script(run: Run) -> dict[str, Any]:
    from app.session.run import PickFailedError, ScriptedSession
    from app.session.script import load_script
    from sim.catalogue import load_catalogue

    script = load_script(Path(run.script), load_catalogue())
    script.world |= _world(run) | {"seed": run.seed}
    if run.delay_s:
        script.link["delay_s"] = run.delay_s
    runner = ScriptedSession(script, lambda _line: None)
    status, reason, last, sim = "converged", "", {}, 0.0
    try:
        for op in script.operations:
            try:
                rep = runner.run_operation(op)
            except PickFailedError as e:
                return {"status": "rejected", "ok": False, "reason": f"{script.path}:{e.line}: {e.key}: {e.reason}"}
            sim += rep.remote.get("sim_time_s") or 0.0
            if rep.remote.get("final_task_error_mm") is not None:
                last = rep.remote
            if not rep.as_expected and status == "converged":
                status, reason = (
                    rep.status,
                    f"{op.kind} (line {op.line}): {rep.reason or rep.status}, not {rep.expected}",
                )
    finally:
        runner.close()
    return {
        "status": status,
        "ok": status == "converged",
        "reason": reason,
        "error_mm": last.get("final_task_error_mm", NAN),
        "error_deg": last.get("final_task_error_deg", NAN),
        "sim_s": sim,
    }
