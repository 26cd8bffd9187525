"""`teleservo run SESSION.toml`: a scripted session, headless, both sites on one simulated clock.

The script's operations are done as an operator would do them: the session holds the delayed images
that have come down the link, the picks snap on them, the checks run, the preview runs on the local
model, the spec goes up the link, the remote servoes on its own, and the result comes back. The
report's errors are measured in the true world (``app.session.truth``); exit 0 when every operation
ended as the script expected, 1 otherwise, 2 for a bad script (nothing is dispatched from it).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from app.session.preview import for_model, model_goal
from app.session.script import Script, ScriptError, ScriptOperation, load_script
from app.session.session import FrameSet, Reply, Session
from app.session.truth import TruthMeter, believed_for, build_true_world, grasp_error, oru_pose
from sim.catalogue import load_catalogue
from sim.link.channel import DirectionSettings, LinkSettings
from sim.linked import LinkedSites
from sim.local import LocalModel, drift_between

PREVIEW_RATE_HZ = 12.5  # as the station previews: fewer, longer cycles than the remote's


@dataclass
class OperationReport:
    kind: str
    status: str
    reason: str = ""
    expected: str = "converged"
    as_expected: bool = False
    checks: list[dict[str, str]] = field(default_factory=list)
    remote: dict[str, Any] = field(default_factory=dict)
    preview: dict[str, Any] = field(default_factory=dict)
    predicted_vs_remote_mm: float | None = None
    wall_s: float = 0.0


class PickFailedError(Exception):
    """A pick or construction the script asks for cannot be made: the script is wrong for this scene."""

    def __init__(self, line: int, key: str, reason: str) -> None:
        super().__init__(reason)
        self.line, self.key, self.reason = line, key, reason


def _link(link: dict[str, float]) -> LinkSettings:
    d = link.get("delay_s", 3.0)  # ROTEX-like, as the workstation's default
    up = DirectionSettings(link.get("uplink_delay_s", d), link.get("jitter_s", 0.0), link.get("loss", 0.0))
    down = DirectionSettings(link.get("downlink_delay_s", d), link.get("jitter_s", 0.0), link.get("loss", 0.0))
    return LinkSettings(uplink=up, downlink=down)


class ScriptedSession:
    """The script's world, link, local model and operator session, stepped together."""

    def __init__(self, script: Script, log: Callable[[str], None] = print) -> None:
        self.script, self.log = script, log
        self.catalogue = load_catalogue()
        self.truth = build_true_world(script.world)
        self.believed = believed_for(self.truth)
        scene = script.world.get("scene", "fixture")
        link = _link(script.link)
        self.local = LocalModel(self.believed, "home" if scene == "fixture" else scene, link.uplink.delay_s)
        self.sites = LinkedSites(self.truth.world, self.believed, link, renderer=self.truth.renderer, local=self.local)
        self.session = Session(self.believed, self.catalogue, self.local, scene)
        self.meter = TruthMeter(self.truth.world, self.catalogue)
        self.link = link
        self.dispatched_frame: int | None = None  # the frame the last operation sent was picked on
        # as the workstation does each cycle: the frame being picked on kept at the remote
        self.sites.ground_tick = lambda: self.sites.ground.keep(self.session.picked_on(self.dispatched_frame))

    def close(self) -> None:
        self.local.close()
        self.sites.close()
        self.truth.close()

    # -- images as the ground has them -------------------------------------------------------------------
    def frames(self, cameras: tuple[str, str], timeout_s: float = 15.0) -> FrameSet:
        """The newest set of both cameras' images of one instant that has come down (waiting for one)."""
        ground = self.sites.ground

        def ready() -> bool:
            return ground.pair(cameras) is not None

        if not ready() and not self.sites.run_until(ready, timeout_s):
            raise PickFailedError(0, "link", f"no images of {' and '.join(cameras)} came down within {timeout_s:.0f} s")
        return FrameSet.came_down(ground.pair(cameras), cameras)

    def move_joints(self, q: np.ndarray, timeout_s: float) -> tuple[bool, str, float]:
        """Arm joint targets (ARM_JOINTS order) up the link, waiting until telemetry shows the arm there:
        (there, the remote's note if its contact guard stopped them, seconds of motion telemetry saw).
        Not there, the arm is aborted to rest and the abort given time to arrive."""
        from servo.site import ARM_JOINTS

        g = self.sites.ground
        heard = len(g.joint_stops)
        start = np.array([g.telemetry["joints"][j] for j in ARM_JOINTS])
        began: list[float] = []
        g.joints(q)

        def stopped() -> str:
            return g.joint_stops[heard] if len(g.joint_stops) > heard else ""

        def there() -> bool:
            t = g.telemetry
            now = np.array([t["joints"][j] for j in ARM_JOINTS])
            if not began and np.abs(now - start).max() > 1e-4:
                began.append(t["sim_time_s"])
            return bool(np.abs(now - q).max() < 2e-4) or bool(stopped())

        if not self.sites.run_until(there, timeout_s) or stopped():
            g.abort()  # the arm to rest, whatever it was doing
            self.sites.run_for(self.link.uplink.delay_s + 0.5)
            return False, stopped(), 0.0
        t = g.telemetry["sim_time_s"]
        return True, "", t - (began[0] if began else t)

    # -- one operation ----------------------------------------------------------------------------------
    def build(self, op: ScriptOperation, frames: FrameSet) -> None:
        s = self.session
        got = s.follow_on(op.kind, frames) if op.follow_on else s.begin(op.kind, frames, op.epipolar)
        if not got.ok:
            raise PickFailedError(op.line, "follow_on" if op.follow_on else "kind", got.text)
        if op.settings:
            self._ok(s.configure(**op.settings), op.line, "settings")
        for label, name in op.uses:
            self._ok(s.use(label, name), op.line, f"use {label}")
        for p in op.picks:
            if p.label is not None:
                self._ok(s.pick_label(p.label, p.name), p.line, f"pick {p.name}")
                continue
            cams = list(p.at)
            first = cams[0]
            got = s.pick(first, *p.at[first], frame=frames.index, type=p.type, name=p.name, to=p.to.get(first))
            if p.alternative is not None:  # the click fits several features: the script says which
                got = s.choose(p.alternative)
            self._ok(got, p.line, f"pick {p.name}")
            if len(cams) > 1:
                second = s.pick(cams[1], *p.at[cams[1]], frame=frames.index, to=p.to.get(cams[1]))
                self._ok(second, p.line, f"pick {p.name} in {cams[1]}")
            elif not s.operation.one_camera:
                self._ok(s.accept(p.accept), p.line, f"pick {p.name}: accept {p.accept}")
        for c in op.constructs:
            self._ok(s.construct(c.kind, c.of, c.name, c.height_mm), c.line, f"construct {c.name}")
        for role, name in op.roles.items():
            self._ok(s.assign(role, name), op.line, f"roles.{role}")
        for label, name in op.register.items():
            self._ok(s.register(label, name), op.line, f"register.{label}")

    @staticmethod
    def _ok(r: Reply, line: int, key: str) -> None:
        if not r.ok:
            raise PickFailedError(line, key, r.text)

    def run_operation(self, op: ScriptOperation, built: bool = False) -> OperationReport:
        """Build the operation in the session from the script (or take it as ``built`` there already, as a
        demo's operator does step by step), check, preview, dispatch, wait for the remote's result."""
        t0 = time.perf_counter()
        s = self.session
        if op.kind == "teach":
            return self._teach(op, t0)
        if op.kind == "jog":
            return self._jog(op, t0)
        from app.session.operations import OPERATIONS

        if not built:
            self.build(op, self.frames(OPERATIONS[op.kind].cameras))
        options = dict(op.options)
        if op.operator_toward is not None:
            options["operator_toward"] = op.operator_toward
        checks = s.checks()
        rep = OperationReport(
            op.kind, "rejected", expected=op.expect, checks=[{"level": c.level, "text": c.text} for c in checks]
        )
        refused = [c.text for c in checks if c.level == "refuse"]
        if refused:
            rep.reason = "; ".join(refused)
            self.log(f"  refused before dispatch: {rep.reason}")
            return self._end(rep, op, t0)
        spec = s.spec(**options)
        if op.preview:
            rep.preview = self._preview(op, options)
        if not op.dispatch:
            rep.status, rep.reason = (
                "converged" if rep.preview.get("status") == "converged" else "failed",
                "previewed only",
            )
            return self._end(rep, op, t0)
        # the local model predicts the same operation, re-picked on its own images, from now on
        predicted = self._model_history(op, options)
        if predicted is not None:
            self.local.dispatch(*predicted)
        oru0 = oru_pose(self.truth.world) if spec.kind == "grasp" else None  # the meter's, before it is touched
        res = self._dispatched(op, spec)
        if isinstance(res, str):
            rep.status, rep.reason = "failed", res
            return self._end(rep, op, t0)
        self._remote_report(rep, res, oru0)
        return self._end(rep, op, t0)

    def _teach(self, op: ScriptOperation, t0: float) -> OperationReport:
        """The palm image kept as the approach's goal (and the model's own view of it)."""
        s = self.session
        r = s.teach(self.frames(("palm_left", "palm_right")))
        if r.ok:
            self.meter.teach()
            s.model_goal_image = model_goal(s, self.local)
        status = "converged" if r.ok else "rejected"
        return OperationReport(
            "teach", status, "" if r.ok else r.text, op.expect, status == op.expect, wall_s=time.perf_counter() - t0
        )

    def _dispatched(self, op: ScriptOperation, spec) -> dict | str:
        """``spec`` up the link with the script's operator inputs at their times, until its result comes
        down (a progress line every 2 s of link time); why not, once it has been aborted."""
        opn = self.sites.ground.dispatch(spec)
        self.dispatched_frame = spec.frame_id
        start = self.sites.clock.now()
        pending = sorted(op.operator, key=lambda u: u.at_s)
        timeout = spec.timeout_s + 2 * (self.link.uplink.delay_s + self.link.downlink.delay_s) + 10.0
        last = [0.0]

        def progress() -> bool:
            now = self.sites.clock.now()
            while pending and now - start >= pending[0].at_s:
                u = pending.pop(0)
                # the operation's own input: the remote drops it once the operation has ended
                self.sites.ground.velocity(np.array(u.twist), u.for_s, op=opn)
            t = self.sites.ground.telemetry
            if now - last[0] >= 2.0 and t is not None:
                last[0] = now
                err = t["image_error_px"][-1] if t["image_error_px"] else float("nan")
                self.log(f"  t={now - start:5.1f} s  remote cycle {t['cycles']:4d}  image error {err:7.2f} px")
            return self.sites.ground.result(opn) is not None

        if not self.sites.run_until(progress, timeout):
            self.sites.ground.abort()
            self.sites.run_for(2 * self.link.uplink.delay_s + 1.0)
            return f"no result from the remote within {timeout:.0f} s of link time: aborted"
        return self.sites.ground.result(opn)

    def _remote_report(self, rep: OperationReport, res: dict, oru0) -> None:
        """The remote's result into the report, its task error measured in the true world."""
        mm, deg, note = self.meter.task_error(self.session)
        if oru0 is not None:  # the grasp: the true palm at the remote's touchdown against the true handle
            g = grasp_error(self.truth.world, res.get("measured", {}).get("touchdown_joints"), oru0)
            mm, deg = (g.mm, g.angle_deg) if g is not None else (float("nan"), float("nan"))
            note = "the palm at touchdown from the handle's centre and axis" if g is not None else "no touchdown"
        rep.status, rep.reason = res["status"], res["reason"]
        rep.remote = {
            "sim_time_s": res["sim_time_s"],
            "cycles": res["cycles"],
            "final_image_error_px": res["final_image_error_px"],
            "final_task_error_mm": mm,
            "final_task_error_deg": deg,
            "error_history_px": res["error_history"],
            "note": note,
            "joints": res.get("joints"),
            "warnings": res.get("warnings", []),
            "measured": res.get("measured", {}),
        }
        lr = self.local.last_result
        if lr is not None and self.local.last_joints is not None and res.get("joints"):
            rep.predicted_vs_remote_mm = drift_between(self.believed, self.local.last_joints, res["joints"]).mm[
                "tool_plate"
            ]
            rep.remote["predicted_error_history_px"] = lr.error_history

    def _jog(self, op: ScriptOperation, t0: float) -> OperationReport:
        """The operator's twists with nothing running (a jog), then time for them to reach the ground."""
        start = self.sites.clock.now()
        for u in sorted(op.operator, key=lambda u: u.at_s):
            self.sites.run_until(lambda u=u: self.sites.clock.now() - start >= u.at_s, u.at_s + 1.0)
            self.sites.ground.velocity(np.array(u.twist), u.for_s)
        end = max((u.at_s + u.for_s for u in op.operator), default=0.0)
        self.sites.run_for(end - (self.sites.clock.now() - start) + self.link.round_trip_s + 1.0)
        return OperationReport(
            "jog", "converged", "", op.expect, op.expect == "converged", wall_s=time.perf_counter() - t0
        )

    def _model_history(self, op: ScriptOperation, options: dict):
        """The spec re-picked on the model's own frame, with that frame: what the prediction runs."""
        got = for_model(self.session, self.local, **options)
        if isinstance(got, str):
            self.log(f"  the local model cannot predict it: {got}")
            return None
        return got

    def _preview(self, op: ScriptOperation, options: dict) -> dict[str, Any]:
        got = self._model_history(op, options)
        if got is None:
            return {"status": "skipped", "reason": "the model cannot follow features it does not know"}
        spec, history = got
        model_meter = TruthMeter(self.local.world, self.catalogue)
        p = self.local.preview(
            spec, rate_hz=PREVIEW_RATE_HZ, history=history, measure=lambda _w: model_meter.task_error(self.session)
        )
        mm, deg, note = p.measured
        self.log(
            f"  preview: {p.result.status} {p.result.reason} ({p.result.sim_time_s:.1f} s, {mm:.2f} mm on the model)"
        )
        return {
            "status": p.result.status,
            "reason": p.result.reason,
            "sim_time_s": p.result.sim_time_s,
            "final_image_error_px": p.result.final_image_error_px,
            "final_task_error_mm": mm,
            "final_task_error_deg": deg,
            "error_history_px": p.result.error_history,
            "note": note,
        }

    def _end(self, rep: OperationReport, op: ScriptOperation, t0: float) -> OperationReport:
        rep.as_expected = rep.status == op.expect and (
            not op.reason_contains or op.reason_contains.lower() in rep.reason.lower()
        )
        rep.wall_s = time.perf_counter() - t0
        return rep

    def report(self, ops: list[OperationReport]) -> dict[str, Any]:
        joints = self.sites.ground.telemetry["joints"] if self.sites.ground.telemetry else {}
        return {
            "script": str(self.script.path),
            "world": {**self.script.world, "world_error": self.truth.error.magnitudes.__dict__},
            "calibration": {"believed": self.truth.calibration_error.summary(), "true": "the workcell as rendered"},
            "link": self.link.summary(),
            "operations": [op.__dict__ for op in ops],
            "remote_final_joints": joints,
            "all_as_expected": all(o.as_expected for o in ops),
        }


def run(
    path: Path, report_path: Path | None = None, plot_dir: Path | None = None, log: Callable[[str], None] = print
) -> int:
    catalogue = load_catalogue()
    try:
        script = load_script(path, catalogue)
    except ScriptError as e:
        log(f"teleservo run: {e}")
        return 2
    runner = ScriptedSession(script, log)
    reports: list[OperationReport] = []
    try:
        for n, op in enumerate(script.operations, 1):
            log(f"[{n}/{len(script.operations)}] {op.kind}")
            try:
                rep = runner.run_operation(op)
            except PickFailedError as e:
                log(f"teleservo run: {path}:{e.line or op.line}: {e.key}: {e.reason} (not dispatched)")
                return 2
            reports.append(rep)
            r = rep.remote
            tail = (
                f" · {r['final_task_error_mm']:.3f} mm, {r['final_task_error_deg']:.3f} deg in the true world"
                if r.get("final_task_error_mm") is not None
                else ""
            )
            log(
                f"  {rep.status}{': ' + rep.reason if rep.reason else ''}{tail}"
                f" · {'as expected' if rep.as_expected else 'NOT as expected (' + rep.expected + ')'}"
            )
        out = runner.report(reports)
    finally:
        runner.close()
    if report_path is not None:
        report_path.parent.mkdir(parents=True, exist_ok=True)
        report_path.write_text(json.dumps(out, indent=2, default=_jsonable) + "\n")
    if plot_dir is not None:
        from app.session.plots import plot_errors

        for path_png in plot_errors(reports, plot_dir):
            log(f"  plot: {path_png}")
    return 0 if out["all_as_expected"] else 1


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.floating | np.integer):
        return x.item()
    return str(x)
