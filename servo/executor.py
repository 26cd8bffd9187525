"""The site's executor: the closed loop that runs one operation on images alone.

capture (only what the trackers read) -> the operation's step (track, construct, error and Jacobian
with the believed calibration) -> the checks, the contact guard and the convergence monitor -> the PI
law -> joints. It holds a Site and nothing else, so what it knows of the world is images, encoders and
the believed calibration; the remote site and the local predictive model run it unchanged. What
differs between kinds of operation is theirs (``servo.operations``): the loop has no branch per kind.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from servo.contact import ContactGuard
from servo.control import Monitor, PIRegulator, twist_to_joints
from servo.measure import StereoMeasure
from servo.operation import OperationSpec
from servo.operations import Cycle, End, Move, Operation, TaskError, operation_for
from servo.site import TWIST_FRAME, Frame, Region, Site
from servo.tasks import Measurement
from tracking import warm_up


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
    measured: dict = field(default_factory=dict)  # what a guarded insertion measured on its way (mm, N)


MIN_CONDITIONING = 1e-3  # weakest over strongest singular value of J at the start


class Executor:
    """Runs operation specs on a site, at ``rate_hz`` control cycles (one stereo capture each)."""

    def __init__(self, site: Site, rate_hz: float = 25.0, regulator: PIRegulator | None = None) -> None:
        warm_up()  # before any cycle: the loop's first one must not stop to compile the trackers
        self.site = site
        self.dt = 1.0 / rate_hz
        self.timing: dict[str, float] = {}  # the last cycle's seconds: tracking (and constructions), servo
        self.regulator = regulator or PIRegulator()
        kin = site.believed.kinematics
        self.joints = site.arm_joints
        lo = kin.model.lowerPositionLimit[kin.columns(self.joints)]
        hi = kin.model.upperPositionLimit[kin.columns(self.joints)]
        self._limits = (np.asarray(lo), np.asarray(hi))
        # the stereo measurement, kept from one operation to the next (its trackers start anew each time)
        self.measure = StereoMeasure(site, self.joints)
        self.guard = ContactGuard(site)
        self.operator_twist: np.ndarray | None = None  # shared control: set between cycles
        self.record_joints = False
        self.draws_regions = False  # whether a cycle that captures its own frames asks for regions only
        self.operation: Operation | None = None
        self._spec: OperationSpec | None = None

    @property
    def running(self) -> bool:
        return self._spec is not None

    @property
    def progress(self) -> OperationResult | None:
        """The running operation's result so far (cycles, error history), or None when idle."""
        return self._result if self.running else None

    @property
    def limits(self) -> tuple[np.ndarray, np.ndarray]:
        """The arm's joint position limits (believed model), in the order of ``joints``."""
        return self._limits

    @property
    def last_measurement(self) -> Measurement | None:
        """The running stereo servo's last measurement (image points and lines by name)."""
        return self.operation.last_measurement if self.running else None

    def regions_wanted(self, cameras: Sequence[str]) -> dict[str, list[Region]] | None:
        """What the next cycle reads of each of ``cameras``, for a site that can draw only that (an
        empty list for a camera it does not read); None when it needs whole frames."""
        if not self.running:
            return None
        return self.operation.regions(cameras, self._result.cycles == 0)

    def begin(self, spec: OperationSpec, history: Sequence[Mapping[str, Frame]] = ()) -> OperationResult | None:
        """Start ``spec``; returns its result at once when it is rejected before any motion.

        ``history`` is the site's frames from the one the spec's features were picked on up to now.
        Features picked on an image are found on that frame and followed forward through the rest
        (catch-up), so whatever moved while the spec was in flight does not break their initialisation.
        """
        if self.running:
            return OperationResult(spec.kind, "rejected", f"a {self._spec.kind} is still running: abort it first")
        problems = spec.problems(self.site.carried_targets)
        if problems:
            return OperationResult(spec.kind, "rejected", "; ".join(problems))
        self.regulator.reset()
        op = operation_for(self.site, self.joints, self.measure, spec)
        why = op.begin(history)
        if why:
            return OperationResult(spec.kind, "rejected", why)
        self.operation, self._spec = op, spec
        self._monitor = Monitor(
            spec.tolerance_px, spec.settle_cycles, spec.timeout_s, mean_tolerance_px=spec.settle_mean_px
        )
        self._t0 = self.site.time
        self._result = OperationResult(spec.kind, "failed", warnings=spec.invariance_warnings())
        self.operator_twist = None if spec.operator_twist is None else np.asarray(spec.operator_twist, float)
        self._sigma0: float | None = None
        self.guard.start(self.site.encoders())
        return None

    def cycle(self, frames: Mapping[str, Frame] | None = None) -> OperationResult | None:
        """One control cycle on ``frames`` (captured now when not given, only where the trackers read
        when ``draws_regions``); the result once it ended.

        The caller lets ``dt`` pass between cycles, with the command of this one applied; a caller
        that runs at the rate its machine sustains sets ``dt`` to the time it will hold this command
        (the integral and the bound on each cycle's image motion go by it).
        """
        rig = self._spec.rig
        if frames is None:
            want = self.regions_wanted(rig) if self.draws_regions else None
            frames = self.site.capture(rig) if want is None else self.site.capture(rig, want)
        t0 = time.perf_counter()
        enc = self.site.encoders()
        cycle = Cycle(
            enc,
            self._result.cycles,
            self.site.time - self._t0,
            self.dt,
            self.operator_twist,
            self.guard.from_start(enc),
        )
        step = self.operation.step(frames, cycle)
        t1 = time.perf_counter()
        done = self._servo(step, cycle) if isinstance(step, TaskError) else self._follow(step, enc)
        tracking = t1 - t0 if isinstance(step, TaskError) else 0.0
        self.timing = {"tracking": tracking, "servo": time.perf_counter() - t0 - tracking}
        return done

    def _follow(self, step: Move | End, enc: dict[str, float]) -> OperationResult | None:
        """An operation's own control for this cycle: its twist commanded, or its end."""
        result = self._result
        if isinstance(step, Move) or step.counted:
            result.cycles += 1
            if step.measured is not None:
                result.measured = step.measured
            if np.isfinite(step.image_error_px):
                result.final_image_error_px = step.image_error_px
                result.error_history.append(step.image_error_px)
        if isinstance(step, End):
            return self._stop(step.status, step.reason)
        self._command(step.twist, enc)
        return None

    def _check(self, J: np.ndarray, cycle: Cycle) -> End | None:
        """The Jacobian's conditioning (refused at the start, a singularity on the way) and contact."""
        sigma = np.linalg.svd(J, compute_uv=False)
        if self._sigma0 is None:
            self._sigma0 = sigma[-1]
            if self._sigma0 < 1e-6 * sigma[0]:
                return End("rejected", "the features constrain fewer directions than the task needs (J is singular)")
            # Well-posed tasks here start at 1:100 or better; at 1:1000 the weakest direction is held
            # by a few hundredths of a pixel, so image noise and model error steer it.
            if self._sigma0 < MIN_CONDITIONING * sigma[0]:
                return End(
                    "rejected",
                    f"the features hold one direction of the hand only weakly (1:{sigma[0] / self._sigma0:.0f} "
                    "against the strongest): pick features farther apart, or cameras farther apart",
                )
        elif sigma[-1] < 0.1 * self._sigma0:
            return End(
                "failed",
                "stopped near a visual singularity: the task's weakest direction lost 90% of its image gain on the way",
            )
        met = self.guard.met(cycle.enc)
        if met:
            return End("failed", f"stopped: {met}; the straight path to the goal is blocked - start from elsewhere")
        return None

    def _servo(self, step: TaskError, cycle: Cycle) -> OperationResult | None:
        """Checks, convergence, the PI law and the joint command: the same for every task."""
        stop = self._check(step.J, cycle)
        if stop is not None:
            return self._stop(stop.status, stop.reason)
        result = self._result
        result.cycles += 1
        result.final_image_error_px = float(np.max(np.abs(step.e)))
        result.error_history.append(result.final_image_error_px)
        # a cycle on predicted features never counts towards convergence
        status = self._monitor.update(step.e, cycle.elapsed_s, measured=not step.predicted)
        if status is not None:
            return self._stop("converged", "") if status == "converged" else self._stop("failed", status)
        twist = self.regulator(step.e, step.J, self.dt, step.operator, max_step_px=self.operation.step_bound())
        q_arm = self._command(twist, cycle.enc)
        if self.record_joints:
            result.joint_history.append(q_arm.tolist())
        return None

    def _command(self, twist: np.ndarray, enc: dict[str, float]) -> np.ndarray:
        """The palm's twist as joint velocities (damped least squares, joints at their limits held)."""
        kin = self.site.believed.kinematics
        q_arm = np.array([enc[j] for j in self.joints])
        J_arm = kin.jacobian(kin.q(enc), TWIST_FRAME, self.joints)
        self.site.command_joint_velocity(twist_to_joints(J_arm, twist, q_arm, *self._limits))
        return q_arm

    def abort(self, reason: str) -> OperationResult | None:
        """Stop the running operation now (the arm is commanded to rest in this call)."""
        if not self.running:
            return None
        return self._stop("aborted", reason)

    def _stop(self, status: str, reason: str) -> OperationResult:
        self.site.stop()
        r = self._result
        r.status, r.reason = status, reason
        r.sim_time_s = self.site.time - self._t0
        self._spec = self.operation = None
        return r

    def run(self, spec: OperationSpec, record_joints: bool = False) -> OperationResult:
        """Run ``spec`` to its end on this site, letting the site's time pass between cycles."""
        self.record_joints = record_joints
        try:
            done = self.begin(spec)
            while done is None:
                done = self.cycle()
                if done is None:
                    self.site.advance(self.dt)
            return done
        finally:
            self.record_joints = False
            if self.running:  # an exception mid-cycle: never leave the arm moving
                self.abort("stopped by an error in the executor")
