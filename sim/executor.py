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
from sim.operation import ROLES, LineThrough, Meet, OperationSpec, TargetPoint
from sim.site import SiteIO
from tracking.network import Value, finite, intersection, line_through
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
    joint_history: list[list[float]] = field(default_factory=list)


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

    # -- measurement --------------------------------------------------------------------------------
    def _measure(self, spec: OperationSpec, images: dict[str, np.ndarray], first: bool) -> Measurement | str:
        """Track every target feature in both images and evaluate the constructions; or say why not."""
        m = Measurement()
        values: dict[tuple[str, str], Value] = {}
        for cam in spec.rig:
            for f in spec.features:
                key = (f.name, cam)
                if isinstance(f, TargetPoint):
                    if first:
                        t = Target()
                        found = [d for d in t.detector.detect(images[cam]) if d.target_id == f.target_id]
                        if not found or not t.initialise(images[cam], found[0].centre):
                            return f"{f.name} (target {f.target_id}) is not seen by {cam}"
                        self._trackers[key] = t
                    s = self._trackers[key].track(images[cam])
                    if s.lost:
                        seen = self._scene_fallback(spec, f, cam, images[cam])
                        if seen is None:
                            return f"{f.name}: {s.reason} in {cam}"
                        values[key] = seen
                    else:
                        self._hidden.pop(key, None)
                        self._last[key] = s.centre
                        values[key] = Value("point", np.array([*s.centre, 1.0]))
                elif isinstance(f, LineThrough):
                    values[key] = line_through(values[(f.a, cam)], values[(f.b, cam)])
                elif isinstance(f, Meet):
                    values[key] = intersection(values[(f.a, cam)], values[(f.b, cam)])
                if not values[key].ok:
                    return f"{f.name} in {cam}: {values[key].reason}"
        for f in spec.features:
            a, b = values[(f.name, spec.rig[0])], values[(f.name, spec.rig[1])]
            if a.kind == "point":
                pa, pb = finite(a.h), finite(b.h)
                if pa is None or pb is None:
                    return f"{f.name} lies at infinity in one image: it cannot be servoed onto"
                m.points[f.name] = (pa, pb)
            else:
                m.lines[f.name] = (a.h, b.h)
        return m

    def _scene_fallback(self, spec: OperationSpec, f: TargetPoint, cam: str, image: np.ndarray) -> Value | None:
        """A scene target hidden for a moment (the hand passing in front): the scene does not move.

        The rig is fixed while servoing, so a scene feature's last image position stands in for it
        (the rigid scene's down-link) and the whole image is searched for it again each cycle; a
        manipulator's feature has no such stand-in, nor does one hidden longer than ``max_hidden_s``.
        """
        robot_names = {spec.roles[r] for r in ROLES[spec.kind][0]}
        key = (f.name, cam)
        if f.name in robot_names or key not in self._last:
            return None
        since = self._hidden.setdefault(key, self.site.time)
        if self.site.time - since > self.max_hidden_s:
            return None
        t = Target()
        found = [d for d in t.detector.detect(image) if d.target_id == f.target_id]
        if found and t.initialise(image, found[0].centre):
            self._trackers[key] = t
            self._hidden.pop(key, None)
            self._last[key] = t.state.centre
        return Value("point", np.array([*self._last[key], 1.0]))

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
        t0 = self.site.time
        result = OperationResult(spec.kind, "failed")
        operator = None if spec.operator_twist is None else np.asarray(spec.operator_twist, float)
        sigma0 = None
        try:
            while True:
                frames = self.site.capture(spec.rig)
                m = self._measure(spec, {c: f.image for c, f in frames.items()}, first=result.cycles == 0)
                if isinstance(m, str):
                    result.status = "rejected" if result.cycles == 0 else "failed"
                    result.reason = m
                    return result
                enc = self.site.encoders()
                rig = self._rig(spec, enc)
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
                result.cycles += 1
                result.final_image_error_px = float(np.max(np.abs(e)))
                result.error_history.append(result.final_image_error_px)
                status = monitor.update(e, self.site.time - t0)
                if status is not None:
                    result.status = "converged" if status == "converged" else "failed"
                    result.reason = "" if status == "converged" else status
                    return result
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
