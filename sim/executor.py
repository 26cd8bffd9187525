"""The site's executor: the closed loop that runs one operation on images alone.

render -> track -> constructions -> error and Jacobian (believed calibration) -> PI law -> joints.
It holds a SiteIO and nothing else, so what it knows of the world is images, encoders and the
believed calibration; the remote site and the local predictive model run it unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from servo.control import Monitor, PIRegulator, twist_to_joints
from servo.tasks import Measurement, PointToPoint, Rig, Task, alignment_4dof, regulator_6dof
from sim.operation import ROLES, LineThrough, Meet, Midpoint, OperationSpec, TargetPoint
from sim.site import SiteIO
from tracking.network import Value, finite, intersection, line_through, midpoint
from tracking.targets import Target

TWIST_FRAME = "palm"  # the twist's reference point: the palm's origin


@dataclass
class OperationResult:
    kind: str
    status: str  # converged, failed, rejected, aborted
    reason: str = ""
    cycles: int = 0
    sim_time_s: float = 0.0
    final_image_error_px: float = float("nan")
    error_history: list[float] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    joint_history: list[list[float]] = field(default_factory=list)


def needed_features(spec: OperationSpec) -> tuple:
    """The spec's features that its roles depend on, in order: only these are tracked."""
    by_name = {f.name: f for f in spec.features}
    need: set[str] = set()
    todo = [spec.roles[r] for rs in ROLES[spec.kind] for r in rs]
    if spec.operator_toward is not None:
        todo.append(spec.operator_toward)
    while todo:
        n = todo.pop()
        if n in need:
            continue
        need.add(n)
        f = by_name[n]
        if isinstance(f, LineThrough | Meet | Midpoint):
            todo += [f.a, f.b]
    return tuple(f for f in spec.features if f.name in need)


def build_task(spec: OperationSpec) -> Task:
    r = spec.roles
    if spec.kind == "positioning":
        return PointToPoint(r["P"], r["Q"])
    if spec.kind == "alignment":
        return alignment_4dof(r["P"], r["R"], r["L"])
    return regulator_6dof(r["P"], r["R"], r["S"], r["L"], r["M"])


class Executor:
    """Runs operation specs on a site, at ``rate_hz`` control cycles (one stereo capture each)."""

    def __init__(self, site: SiteIO, rate_hz: float = 25.0, regulator: PIRegulator | None = None) -> None:
        self.site = site
        self.dt = 1.0 / rate_hz
        self.regulator = regulator or PIRegulator()
        kin = site.believed.kinematics
        self.joints = site.arm_joints
        lo = kin.model.lowerPositionLimit[kin.columns(self.joints)]
        hi = kin.model.upperPositionLimit[kin.columns(self.joints)]
        self._limits = (np.asarray(lo), np.asarray(hi))
        self._trackers: dict[tuple[str, str], Target] = {}
        self._last: dict[tuple[str, str], np.ndarray] = {}
        self._hidden: dict[tuple[str, str], float] = {}
        self.max_hidden_s = 3.0
        self.max_hidden_hand_s = 1.0
        self._on_hand: dict[str, tuple[np.ndarray, dict[str, float], tuple[np.ndarray, np.ndarray]]] = {}
        self.predicted = False
        self.operator_gain = 1.0  # 1/s
        # The wrist reads the hand's weight (a few N) when free and up to about 15 N more while the
        # hand accelerates; this much more, held for contact_cycles, is contact.
        self.contact_limit_n = 20.0
        self.contact_cycles = 5

    # -- measurement --------------------------------------------------------------------------------
    def _measure(
        self, spec: OperationSpec, images: dict[str, np.ndarray], first: bool, enc: dict[str, float], rig: Rig
    ) -> Measurement | str:
        """Track every target feature in both images and evaluate the constructions; or say why not."""
        m = Measurement()
        values: dict[tuple[str, str], Value] = {}
        features = needed_features(spec)
        for cam in spec.rig:
            for f in features:
                key = (f.name, cam)
                if isinstance(f, TargetPoint):
                    if first and self._redetect(key, f, images[cam]) is None:
                        return f"{f.name} (target {f.target_id}) is not seen by {cam}"
                    s = self._trackers[key].track(images[cam])
                    if s.lost:
                        seen = self._scene_fallback(spec, f, cam, images[cam])
                        if seen is None:
                            seen = self._robot_fallback(spec, f, cam, images[cam], enc, rig)
                        if seen is None:
                            return f"{f.name}: {s.reason} in {cam}"
                        self.predicted = True
                        values[key] = seen
                    else:
                        self._hidden.pop(key, None)
                        self._last[key] = s.centre
                        values[key] = Value("point", np.array([*s.centre, 1.0]))
                elif isinstance(f, LineThrough):
                    values[key] = line_through(values[(f.a, cam)], values[(f.b, cam)])
                elif isinstance(f, Meet):
                    values[key] = intersection(values[(f.a, cam)], values[(f.b, cam)])
                elif isinstance(f, Midpoint):
                    values[key] = midpoint(values[(f.a, cam)], values[(f.b, cam)])
                if not values[key].ok:
                    return f"{f.name} in {cam}: {values[key].reason}"
        for f in features:
            a, b = values[(f.name, spec.rig[0])], values[(f.name, spec.rig[1])]
            if a.kind == "point":
                pa, pb = finite(a.h), finite(b.h)
                if pa is None or pb is None:
                    return f"{f.name} lies at infinity in one image: it cannot be servoed onto"
                m.points[f.name] = (pa, pb)
            else:
                m.lines[f.name] = (a.h, b.h)
        # remember where the hand's points are on the hand, for the down-link when one is hidden
        kin = self.site.believed.kinematics
        p0, R0 = kin.frame_pose(kin.q(enc), TWIST_FRAME)
        for f in features:
            seen = all((f.name, c) not in self._hidden for c in spec.rig)
            if isinstance(f, TargetPoint) and f.name in self._robot_names(spec) and f.name in m.points and seen:
                X = rig.point(m, f.name)
                self._on_hand[f.name] = (R0.T @ (X - p0), dict(enc), m.points[f.name])
        return m

    @staticmethod
    def _robot_names(spec: OperationSpec) -> set[str]:
        return {spec.roles[r] for r in ROLES[spec.kind][0]}

    def _robot_fallback(
        self, spec: OperationSpec, f: TargetPoint, cam: str, image: np.ndarray, enc: dict[str, float], rig: Rig
    ) -> Value | None:
        """A hand target hidden for a moment (it passes behind a scene target): the hand predicts it.

        Its place on the hand was estimated while it was seen; how far the hand has moved since
        comes from the encoders through the believed kinematics and cameras. Only the motion since
        then is predicted, so the model's errors enter in proportion to that motion, for at most
        ``max_hidden_hand_s``. Cycles on a prediction never count towards convergence.
        """
        key = (f.name, cam)
        if f.name not in self._robot_names(spec) or f.name not in self._on_hand:
            return None
        since = self._hidden.setdefault(key, self.site.time)
        if self.site.time - since > self.max_hidden_hand_s:
            return None
        again = self._redetect(key, f, image)
        if again is not None:
            return Value("point", np.array([*again, 1.0]))
        local, enc_then, seen = self._on_hand[f.name]
        kin = self.site.believed.kinematics
        i = spec.rig.index(cam)
        then = self.site.believed.camera(cam, enc_then)
        p_then, R_then = kin.frame_pose(kin.q(enc_then), TWIST_FRAME)
        p_now, R_now = kin.frame_pose(kin.q(enc), TWIST_FRAME)
        moved = rig.cams[i].project((p_now + R_now @ local)[None])[0] - then.project((p_then + R_then @ local)[None])[0]
        return Value("point", np.array([*(seen[i] + moved), 1.0]))

    def _scene_fallback(self, spec: OperationSpec, f: TargetPoint, cam: str, image: np.ndarray) -> Value | None:
        """A scene target hidden for a moment (the hand passing in front): the scene does not move.

        The rig is fixed while servoing, so a scene feature's last image position stands in for it
        (the rigid scene's down-link) and the whole image is searched for it again each cycle; a
        manipulator's feature has no such stand-in, nor does one hidden longer than ``max_hidden_s``.
        """
        key = (f.name, cam)
        if f.name in self._robot_names(spec) or key not in self._last:
            return None
        since = self._hidden.setdefault(key, self.site.time)
        if self.site.time - since > self.max_hidden_s:
            return None
        again = self._redetect(key, f, image)
        if again is not None:
            self._last[key] = again
        return Value("point", np.array([*self._last[key], 1.0]))

    def _redetect(self, key: tuple[str, str], f: TargetPoint, image: np.ndarray) -> np.ndarray | None:
        """Search the whole image for a hidden target; on success it is tracked again from there."""
        t = Target()
        found = [d for d in t.detector.detect(image) if d.target_id == f.target_id]
        if not (found and t.initialise(image, found[0].centre)):
            return None
        self._trackers[key] = t
        self._hidden.pop(key, None)
        return t.state.centre

    def _rig(self, spec: OperationSpec, encoders: dict[str, float]) -> Rig:
        b = self.site.believed
        return Rig((b.camera(spec.rig[0], encoders), b.camera(spec.rig[1], encoders)), spec.rig)

    # -- the loop -------------------------------------------------------------------------------------
    def run(self, spec: OperationSpec, record_joints: bool = False) -> OperationResult:
        problems = spec.problems()
        if problems:
            return OperationResult(spec.kind, "rejected", "; ".join(problems))
        task = build_task(spec)
        kin = self.site.believed.kinematics
        monitor = Monitor(spec.tolerance_px, spec.settle_cycles, spec.timeout_s)
        self.regulator.reset()
        self._trackers.clear()
        self._last.clear()
        self._hidden.clear()
        self._on_hand.clear()
        t0 = self.site.time
        result = OperationResult(spec.kind, "failed", warnings=spec.invariance_warnings())
        operator = None if spec.operator_twist is None else np.asarray(spec.operator_twist, float)
        sigma0 = None
        force0 = np.asarray(self.site.sensors().wrist_force, float)
        pushing = 0
        try:
            while True:
                frames = self.site.capture(spec.rig)
                enc = self.site.encoders()
                rig = self._rig(spec, enc)
                self.predicted = False
                m = self._measure(spec, {c: f.image for c, f in frames.items()}, result.cycles == 0, enc, rig)
                if isinstance(m, str):
                    result.status = "rejected" if result.cycles == 0 else "failed"
                    result.reason = m
                    return result
                if result.cycles == 0:
                    why = task.check(m, rig)
                    if why:
                        result.status, result.reason = "rejected", why
                        return result
                e = task.error(m, rig)
                J = task.jacobian(m, rig, kin.point(kin.q(enc), TWIST_FRAME))
                sigma = np.linalg.svd(J, compute_uv=False)
                if sigma0 is None:
                    sigma0 = sigma[-1]
                    if sigma0 < 1e-6 * sigma[0]:
                        result.status = "rejected"
                        result.reason = "the features constrain fewer directions than the task needs (J is singular)"
                        return result
                elif sigma[-1] < 0.1 * sigma0:
                    result.reason = (
                        "stopped near a visual singularity: the task's weakest direction lost 90% of its "
                        "image gain on the way"
                    )
                    return result
                push = float(np.linalg.norm(np.asarray(self.site.sensors().wrist_force, float) - force0))
                pushing = pushing + 1 if push > self.contact_limit_n else 0
                if pushing >= self.contact_cycles:
                    result.reason = (
                        f"stopped: the hand met an obstacle (the wrist force rose by {push:.0f} N); "
                        "the straight path to the goal is blocked - start from elsewhere"
                    )
                    return result
                result.cycles += 1
                result.final_image_error_px = float(np.max(np.abs(e)))
                result.error_history.append(result.final_image_error_px)
                # a cycle on predicted features never counts towards convergence
                status = monitor.update(e, self.site.time - t0, measured=not self.predicted)
                if status is not None:
                    result.status = "converged" if status == "converged" else "failed"
                    result.reason = "" if status == "converged" else status
                    return result
                if spec.operator_toward is not None:
                    # what an operator does with the free DOF: push P towards the point they chose
                    # (estimated like everything else, from the images and the believed rig)
                    gap = rig.point(m, spec.operator_toward) - rig.point(m, spec.roles["P"])
                    operator = np.r_[self.operator_gain * gap, np.zeros(3)]
                twist = self.regulator(e, J, self.dt, operator)
                q = kin.q(enc)
                q_arm = np.array([enc[j] for j in self.joints])
                J_arm = kin.jacobian(q, TWIST_FRAME, self.joints)
                qdot, _held = twist_to_joints(J_arm, twist, q_arm, *self._limits)
                self.site.command_joint_velocity(qdot)
                if record_joints:
                    result.joint_history.append(q_arm.tolist())
                self.site.advance(self.dt)
        finally:
            self.site.stop()
            result.sim_time_s = self.site.time - t0
