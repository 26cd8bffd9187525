"""One ``Operation`` per kind: what it does on its first frames, once a cycle, and how it ends.

The executor runs every kind through the same loop. An operation's ``step`` gives the loop one of:
- ``TaskError``: an image error and its Jacobian (the stereo servo, the approach); the loop checks the
  Jacobian, guards against contact, judges convergence and runs the PI law;
- ``Move``: a twist of the operation's own control (the grasp, the guarded insertion);
- ``End``: the operation's end, with its status and reason.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from servo.approach import Approach
from servo.grasp import Grasp
from servo.guarded import GuardedInsertion, InsertionPlan, measured_axis
from servo.measure import StereoMeasure, fixed_point_problem, step_bound
from servo.operation import OperationSpec
from servo.site import TWIST_FRAME, Frame, Region, Site
from servo.tasks import Measurement, PointToPoint, Rig, Task, alignment_4dof, regulator_6dof

# A spec's via_mm raises its stand-offs until the image error is this small: the large turns of the way in
# happen clear of the goal's object, and the last step is a short move down the lines. Above 2 px the
# via stage never counts as converged (the tolerances are under 1 px).
VIA_SWITCH_PX = 2.0
OPERATOR_GAIN = 1.0  # 1/s: how fast an operator_toward pushes P towards its point, per metre between them


@dataclass(frozen=True)
class Cycle:
    """What the loop knows at the start of one cycle."""

    enc: dict[str, float]
    count: int  # the cycles counted so far
    elapsed_s: float  # site time since the operation began
    dt: float  # how long this cycle's command will be held
    operator: np.ndarray | None  # the operator's twist held now (world axes), None when released
    wrist_change: np.ndarray  # the wrist force's change since the start (world axes, N)

    @property
    def first(self) -> bool:
        return self.count == 0


@dataclass(frozen=True)
class TaskError:
    e: np.ndarray  # px
    J: np.ndarray  # d e / d twist
    operator: np.ndarray | None = None  # a twist for the free degrees of freedom
    predicted: bool = False  # some feature was stood in for: the cycle cannot count towards convergence


@dataclass(frozen=True)
class Move:
    twist: np.ndarray  # world axes at the palm
    image_error_px: float = float("nan")
    measured: dict = field(default_factory=dict)


@dataclass(frozen=True)
class End:
    status: str  # converged, failed, rejected
    reason: str = ""
    counted: bool = False  # the cycle that ended it counts (it ran its control)
    image_error_px: float = float("nan")
    measured: dict | None = None


Step = TaskError | Move | End


class Operation(Protocol):
    def begin(self, history: Sequence[Mapping[str, Frame]]) -> str:
        """Set up on the frames the spec was picked on, up to now; why not, or ""."""

    def step(self, frames: Mapping[str, Frame], cycle: Cycle) -> Step: ...

    def regions(self, cameras: Sequence[str], first: bool) -> dict[str, list[Region]] | None:
        """What the next cycle reads of each camera; None for whole frames."""

    def step_bound(self) -> float | None:
        """The image motion per cycle its trackers can follow (px), or None."""

    @property
    def last_measurement(self) -> Measurement | None: ...


def build_task(spec: OperationSpec) -> Task:
    r = spec.roles
    if spec.kind == "positioning":
        return PointToPoint(r["P"], r["Q"])
    hand_lines = None
    if spec.hand == "lines":
        by_name = {f.name: f for f in spec.features}
        hand_lines = {r[k]: (by_name[r[k]].a, by_name[r[k]].b) for k in ("L", "M") if k in r}
    if spec.kind == "alignment":
        return alignment_4dof(r["P"], r["R"], r["L"], hand_lines)
    return regulator_6dof(r["P"], r["R"], r["S"], r["L"], r["M"], hand_lines)


def rig_for(site: Site, spec: OperationSpec, joints: Sequence[str], enc: dict[str, float]) -> Rig:
    """The spec's camera pair, believed, at the encoders now."""
    b = site.believed
    on_hand = b.kinematics.carried_by(spec.rig[0], joints)
    return Rig((b.camera(spec.rig[0], enc), b.camera(spec.rig[1], enc)), spec.rig, on_hand)


class StereoServo:
    """Positioning, alignment and insertion (paper section 2.1): a task on both images of a rig."""

    def __init__(self, site: Site, joints: Sequence[str], measure: StereoMeasure, spec: OperationSpec) -> None:
        self.site, self.joints, self.measure, self.spec = site, joints, measure, spec
        self.last_measurement: Measurement | None = None
        self._via_m = float(spec.extra.get("via_mm", 0.0)) / 1000

    def begin(self, history: Sequence[Mapping[str, Frame]]) -> str:
        why = fixed_point_problem(self.site, self.joints, self.spec) or self.measure.begin(self.spec, history)
        if not why:
            self.task = build_task(self.spec)
            self.measure.raise_m = self._via_m
        return why

    def step(self, frames: Mapping[str, Frame], cycle: Cycle) -> Step:
        spec, kin = self.spec, self.site.believed.kinematics
        rig = rig_for(self.site, spec, self.joints, cycle.enc)
        m = self.measure.measure(frames, cycle.enc, rig, cycle.count)
        why = m if isinstance(m, str) else (self.task.check(m, rig) if cycle.first else None)
        if why:
            return End("rejected" if cycle.first else "failed", why)
        self.last_measurement = m
        e = self.task.error(m, rig)
        J = self.task.jacobian(m, rig, kin.point(kin.q(cycle.enc), TWIST_FRAME))
        operator = cycle.operator
        if spec.operator_toward is not None:
            # what an operator does with the free DOF: push P towards the point they chose
            # (estimated like everything else, from the images and the believed rig)
            gap = rig.point(m, spec.operator_toward) - rig.point(m, spec.roles["P"])
            operator = np.r_[OPERATOR_GAIN * gap, np.zeros(3)]
        predicted = self.measure.predicted
        if float(np.max(np.abs(e))) < VIA_SWITCH_PX and not predicted:
            self.measure.outline = True  # the outline is corrected from the next cycle on
            self.measure.raise_m = 0.0  # at the via: the stand-offs go down to their own height
        return TaskError(e, J, operator, predicted)

    def regions(self, cameras: Sequence[str], first: bool) -> dict[str, list[Region]] | None:
        return self.measure.regions(cameras, first)

    def step_bound(self) -> float | None:
        return step_bound(self.measure.step_trackers())


class ApproachOperation:
    """The eye-in-hand approach (``servo.approach``): one palm camera onto a taught goal image."""

    last_measurement = None

    def __init__(self, site: Site, spec: OperationSpec) -> None:
        self.approach = Approach(site, spec)

    def begin(self, history: Sequence[Mapping[str, Frame]]) -> str:
        return self.approach.initialise()

    def step(self, frames: Mapping[str, Frame], cycle: Cycle) -> Step:
        got = self.approach.measure(frames, cycle.enc)
        if isinstance(got, str):
            return End("rejected" if cycle.first else "failed", got)
        e, J, operator = got
        return TaskError(e, J, operator)

    def regions(self, cameras: Sequence[str], first: bool) -> dict[str, list[Region]] | None:
        # one palm camera, drawn whole (captured by the approach itself when not given)
        return {c: [] for c in cameras if c != self.approach.camera}

    def step_bound(self) -> float | None:
        # its edge windows are moved by its targets' motion before they search: the targets bound it
        return step_bound(self.approach.trackers)


class GraspOperation:
    """The ORU grasp (``servo.grasp``): its phase decides the palm's twist each cycle."""

    last_measurement = None

    def __init__(self, site: Site, joints: Sequence[str], spec: OperationSpec) -> None:
        self.site, self.joints, self.spec = site, joints, spec
        self.grasp = Grasp(site, spec)

    def begin(self, history: Sequence[Mapping[str, Frame]]) -> str:
        why = fixed_point_problem(self.site, self.joints, self.spec)
        cam = self.grasp.camera
        return why or self.grasp.initialise(self.site.capture((cam,))[cam].image)

    def step(self, frames: Mapping[str, Frame], cycle: Cycle) -> Step:
        f_env = -cycle.wrist_change  # the sensor reads the hand's pull on the wrist
        out = self.grasp.step(frames, cycle.enc, cycle.operator, f_env, cycle.dt)
        st = self.grasp.state
        seen = dict(image_error_px=st.image_error_px, measured=st.summary())
        if isinstance(out, tuple):
            return End(*out, counted=True, **seen)
        if cycle.elapsed_s > self.spec.timeout_s:
            why = f"timed out after {self.spec.timeout_s:.0f} s in the grasp's {st.phase} phase"
            return End("failed", why, counted=True, **seen)
        return Move(out, **seen)

    def regions(self, cameras: Sequence[str], first: bool) -> dict[str, list[Region]] | None:
        return {c: [] for c in cameras if c != self.grasp.camera}  # its palm camera, drawn whole

    def step_bound(self) -> float | None:
        return None  # its own control bounds its motion


class GuardedOperation:
    """The guarded insertion (``servo.guarded``): its axis measured on the confirmed images in the first
    cycle, then the palm's twist from its believed pose and the wrist force, with no more images."""

    last_measurement = None

    def __init__(self, site: Site, joints: Sequence[str], measure: StereoMeasure, spec: OperationSpec) -> None:
        self.site, self.joints, self.measure, self.spec = site, joints, measure, spec
        self.guarded: GuardedInsertion | None = None

    def begin(self, history: Sequence[Mapping[str, Frame]]) -> str:
        return fixed_point_problem(self.site, self.joints, self.spec) or self.measure.begin(self.spec, history)

    def step(self, frames: Mapping[str, Frame], cycle: Cycle) -> Step:
        kin = self.site.believed.kinematics
        p, R = kin.frame_pose(kin.q(cycle.enc), TWIST_FRAME)
        if self.guarded is None:
            rig = rig_for(self.site, self.spec, self.joints, cycle.enc)
            m = self.measure.measure(frames, cycle.enc, rig, 0)  # L, Q and Q2 on the confirmed frames
            axis = m if isinstance(m, str) else measured_axis(rig, m, self.spec.roles, p)
            if isinstance(axis, str):
                return End("rejected", axis)
            plan = InsertionPlan.from_extra(self.spec.extra)  # problems() has refused a plan that is a sentence
            self.guarded = GuardedInsertion(plan, axis, p, R)
        out = self.guarded.step(p, R, -cycle.wrist_change)  # the sensor reads the hand's pull on the wrist
        measured = self.guarded.summary()
        if isinstance(out, tuple):
            return End(*out, counted=True, measured=measured)
        if cycle.elapsed_s > self.spec.timeout_s:
            travel = measured["travel_mm"]
            why = f"timed out after {self.spec.timeout_s:.0f} s, {travel:.1f} mm along the axis"
            return End("failed", why, counted=True, measured=measured)
        return Move(out, measured=measured)

    def regions(self, cameras: Sequence[str], first: bool) -> dict[str, list[Region]] | None:
        # vision's part is its first cycle (the axis): after it, no image
        return None if self.guarded is None else {c: [] for c in cameras}

    def step_bound(self) -> float | None:
        return None


def operation_for(site: Site, joints: Sequence[str], measure: StereoMeasure, spec: OperationSpec) -> Operation:
    """The operation that runs ``spec``: every kind the spec knows has one here."""
    if spec.kind == "grasp":
        return GraspOperation(site, joints, spec)
    if spec.kind == "approach":
        return ApproachOperation(site, spec)
    if spec.kind == "guarded-insertion":
        return GuardedOperation(site, joints, measure, spec)
    return StereoServo(site, joints, measure, spec)
