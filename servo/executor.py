"""The site's executor: the closed loop that runs one operation on images alone.

render -> track -> constructions -> error and Jacobian (believed calibration) -> PI law -> joints.
It holds a Site and nothing else, so what it knows of the world is images, encoders and the
believed calibration; the remote site and the local predictive model run it unchanged.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from servo.approach import Approach
from servo.control import Monitor, PIRegulator, twist_to_joints
from servo.geometry import stand_off
from servo.grasp import GRASP, Grasp
from servo.guarded import GuardedInsertion, InsertionAxis, InsertionPlan, measured_axis
from servo.operation import (
    CONSTRUCTIONS,
    ROLES,
    TRACKED_FROM_FRAME,
    CornerPoint,
    EdgeLine,
    FixedPoint,
    LineThrough,
    Meet,
    Midpoint,
    OperationSpec,
    PatternPoint,
    StandOff,
    TargetPoint,
    Towards,
    Vanishing,
    hand_features,
)
from servo.outline import Face, outline_shifts
from servo.regions import covered, regions_for
from servo.site import TWIST_FRAME, Frame, Region, Site
from servo.tasks import Measurement, PointToPoint, Rig, Task, alignment_4dof, regulator_6dof
from tracking import warm_up
from tracking.corners import Corner
from tracking.edges import NARROW_SEARCH_PX, EdgeGeometry, EdgeSegment, EdgeState
from tracking.network import (
    EdgeAnchor,
    FarWindow,
    RigidGroup,
    Value,
    finite,
    intersection,
    line_through,
    line_towards,
    midpoint,
    same_edge,
    vanishing_point,
)
from tracking.ssd import SSDPattern
from tracking.stereo import fundamental_from_targets
from tracking.targets import Target, TargetDetection, TargetDetector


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
# A hidden scene target carried by the others' affine motion counts as measured while they agree
# with one affine map to this (their tracking noise is a few hundredths of a pixel).
MAX_GROUP_RESIDUAL_PX = 0.3
# Each cycle's predicted image motion stays within this fraction of the tightest tracker's search.
STEP_FRACTION = 0.4
SSD_REACH_PX = 10.0  # how far a two-level 20 px pattern converges from
WRIST_SENSOR = "ft"  # the force-torque sensor's frame
# A spec's via_mm raises its stand-offs until the image error is this small: the large turns of the way in
# happen clear of the goal's object, and the last step is a short move down the lines. Above 2 px the
# via stage never counts as converged (the tolerances are under 1 px).
VIA_SWITCH_PX = 2.0
# A far window refused or dropped (one that slid onto another edge passing behind the disk on its way
# in) is tried again this many cycles later, on a whole image of its camera. Without it the floppy's
# leading edge ended phase 1 on its clicked windows alone on bench seeds 2 and 3, and S, 70 px along it
# from the click, sat 0.5 px off its true image (seed 2, right camera): S holds the disk's turn about L.
FAR_RETRY_CYCLES = 10
# Tries in a row that find no edge there before an edge goes on without one: the label's top edge does
# not run on beside R, and each try draws its camera's whole image. A far window dropped starts again
# (the leading edge's, dropped on the way in, was placed again on its fourth try: seed 2).
FAR_ATTEMPTS = 6
GUARDED = "guarded-insertion"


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
        if isinstance(f, CONSTRUCTIONS):
            todo += [f.a, f.b]
    return tuple(f for f in spec.features if f.name in need)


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
        self._trackers: dict[tuple[str, str], Target | SSDPattern | Corner | EdgeSegment] = {}
        self._detector = TargetDetector()
        # this cycle's whole-image target search per camera, with the image it was made on
        self._whole: dict[str, tuple[np.ndarray, list[TargetDetection]]] = {}
        self._last: dict[tuple[str, str], np.ndarray] = {}
        self._hidden: dict[tuple[str, str], float] = {}
        self._group_ref: dict[tuple[str, str], dict[str, np.ndarray]] = {}
        self.max_hidden_s = 3.0
        # A hand target predicted from the encoders is off by the believed model's error on the
        # motion since it was seen (a few percent of it); cycles on it never count. A plate marker
        # turned edge-on for 1.1 s on its way in (bench seed 31) outlasted the earlier 1 s.
        self.max_hidden_hand_s = 2.0
        self._on_hand: dict[str, tuple[np.ndarray, dict[str, float], tuple[np.ndarray, np.ndarray]]] = {}
        self._anchor: dict[tuple[str, str], EdgeAnchor] = {}  # hand edges' windows, by their corners
        # a plate's outline edges (servo.outline): what moves each onto its front face's edge, per camera
        self._outline: dict[tuple[str, str], float] = {}
        self._far: dict[tuple[str, str], FarWindow | None] = {}  # edges' second windows (None: none for now)
        self._far_retry: dict[tuple[str, str], float] = {}  # the cycle from which a missing one is tried again
        self._far_tries: dict[tuple[str, str], int] = {}  # tries in a row that found no edge there
        self._edge_corners: dict[str, list[str]] = {}  # each hand edge: the meets (corners) it is in
        self._F: np.ndarray | None = None  # first camera to second, from the targets (stand-offs)
        self._via_m = 0.0  # how much higher the stand-offs stand for now (the spec's via_mm, until there)
        self._near_goal = False  # the image error has come under VIA_SWITCH_PX (the outline is corrected from then)
        self.predicted = False
        self.operator_gain = 1.0  # 1/s
        # Contact: the wrist force in world axes (the sensor's frame turned by the believed kinematics,
        # so the hand's own weight stays one constant vector as the wrist turns) rising this far above
        # its value at the start, in one cycle. Free motion moves it by under 0.1 N (measured over the
        # fixture tasks); a finger brushing the ORU's handle on one bench path reads 9 N and passes;
        # the arm pressing on, as a task no pose satisfies does, passes 12 N and stops the cycle it does.
        self.contact_limit_n = 12.0
        self._spec: OperationSpec | None = None
        self.operator_twist: np.ndarray | None = None  # shared control: set between cycles
        self.record_joints = False
        self.last_measurement: Measurement | None = None
        self._approach: Approach | None = None
        self._guarded: GuardedInsertion | None = None
        self._grasp: Grasp | None = None
        # the frames of this cycle drawn only in regions (servo.regions), and their whole images once
        # something had to read beyond them (drawn again at the same instant)
        self._partial: dict[str, tuple[Region, ...]] = {}
        self._completed: dict[str, np.ndarray] = {}
        self.redrawn = 0  # frames drawn whole again because a window left its region
        self.draws_regions = False  # whether a cycle that captures its own frames asks for regions only

    # -- the regions a cycle reads ------------------------------------------------------------------
    def regions_wanted(self, cameras: Sequence[str]) -> dict[str, list[Region]] | None:
        """What the next cycle reads of each of ``cameras``, for a site that can draw only that: every
        tracker's window with its search, grown by ``servo.regions.MARGIN_PX``; an empty list for a
        camera it does not read. None when it needs whole frames: before its first measurement, while
        a marker is hidden (the whole image is searched for it) or while an edge's far window is still
        to be placed."""
        spec = self._spec
        if spec is None:
            return None
        if spec.kind == GUARDED:  # vision's part is its first cycle (the axis): after it, no image
            return None if self._guarded is None else {c: [] for c in cameras}
        if spec.kind == GRASP or self._approach is not None:
            # one palm camera, drawn whole (captured by the grasp or the approach itself when not given)
            used = self._grasp.camera if self._grasp is not None else self._approach.camera
            return {c: [] for c in cameras if c != used}
        if self._result.cycles == 0 or self._hidden or self._far_to_place(spec):
            return None
        size = {c: (i.width, i.height) for c, i in self.site.believed.intrinsics.items()}
        return {c: regions_for(self._footprints(c), size[c]) if c in spec.rig else [] for c in cameras}

    def _footprints(self, cam: str) -> list[np.ndarray]:
        trackers = [t for (_, c), t in self._trackers.items() if c == cam]
        trackers += [f.segment for (_, c), f in self._far.items() if c == cam and f is not None]
        return [b for t in trackers if (b := t.footprint()) is not None]

    def _far_to_place(self, spec: OperationSpec) -> bool:
        """Whether an edge may still get its far window (placed on a whole image, a window and a half
        or more from its first)."""
        scene_far = not self.site.believed.kinematics.carried_by(spec.rig[0], self.joints)
        hand = self._robot_names(spec)
        for f in needed_features(spec):
            gets_one = isinstance(f, EdgeLine) and (f.name in self._edge_corners or (scene_far and f.name not in hand))
            if gets_one and any((f.name, c) not in self._far for c in spec.rig):
                return True
        return False

    def _complete(self, cam: str, image: np.ndarray) -> np.ndarray:
        """The whole image of this cycle's ``cam`` (drawn again now, once, when the frame was partial:
        the site has not moved since it drew the regions)."""
        if cam not in self._partial:
            return image
        if cam not in self._completed:
            self._completed[cam] = self.site.capture((cam,))[cam].image
            self.redrawn += 1
        return self._completed[cam]

    def _within_regions(self, spec: OperationSpec, images: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The images to measure: this cycle's, or whole ones where a window has left what was drawn."""
        for cam in list(self._partial):
            size = images[cam].shape[1::-1]
            if not all(covered(b, self._partial[cam], size) for b in self._footprints(cam)):
                images = {**images, cam: self._complete(cam, images[cam])}
        return images

    # -- measurement --------------------------------------------------------------------------------
    def _measure(
        self, spec: OperationSpec, images: dict[str, np.ndarray], first: bool, enc: dict[str, float], rig: Rig
    ) -> Measurement | str:
        """Track every target feature in both images and evaluate the constructions; or say why not."""
        m = Measurement()
        self._whole.clear()
        values: dict[tuple[str, str], Value] = {}
        features = needed_features(spec)
        basics = [
            f for f in features if isinstance(f, TargetPoint | PatternPoint | CornerPoint | FixedPoint | EdgeLine)
        ]
        role_names = set(spec.roles.values())
        before = dict(self._last)  # where each target was seen last, before this cycle's images
        if not first and not rig.on_hand:
            self._follow_hand(spec, enc, rig)
        images = self._within_regions(spec, images)
        for cam in spec.rig:
            hidden: list[tuple[TargetPoint, str]] = []
            for f in basics:
                key = (f.name, cam)
                if isinstance(f, TargetPoint):
                    if first and self._redetect(key, f, images[cam]) is None:
                        return f"{f.name} (target {f.target_id}) is not seen by {cam}"
                    s = self._trackers[key].track(images[cam])
                    if s.lost:
                        hidden.append((f, s.reason))  # once the rest of this image is measured
                    else:
                        self._hidden.pop(key, None)
                        self._group_ref.pop(key, None)
                        self._last[key] = s.centre
                        values[key] = Value("point", np.array([*s.centre, 1.0]))
                elif isinstance(f, FixedPoint):
                    values[key] = Value("point", np.array([*f.click(cam), 1.0]))
                elif isinstance(f, EdgeLine):
                    s = self._trackers[key].track(images[cam])
                    if s.lost:
                        return f"{f.name} in {cam}: {s.reason}"
                    line = self._with_far_window(key, s, images[cam])
                    values[key] = Value("line", line + [0.0, 0.0, self._outline.get(key, 0.0)])
                elif isinstance(f, CornerPoint):
                    s = self._trackers[key].track(images[cam])
                    if s.lost:
                        return f"{f.name} in {cam}: {s.reason}"
                    values[key] = Value("point", np.array([*s.point, 1.0]))
                else:
                    s = self._trackers[key].track(images[cam])
                    if s.lost:
                        return f"{f.name}: {s.reason}"
                    values[key] = Value("point", np.array([*s.centre, 1.0]))
            seen_here = {n: v for (n, c), v in values.items() if c == cam}
            for f, reason in hidden:
                key = (f.name, cam)
                held = self._scene_fallback(spec, f, cam, images[cam], rig, seen_here, before)
                if held is None:
                    held = self._robot_fallback(spec, f, cam, images[cam], enc, rig)
                    self.predicted = self.predicted or held is not None
                if held is None:
                    return f"{f.name}: {reason} in {cam}"
                values[key] = held
        # constructions, in the spec's order, in both images (a stand-off needs both at once)
        for f in features:
            if isinstance(f, StandOff):
                got = self._stand_off(spec, f, values, rig)
                if isinstance(got, str):
                    return f"{f.name}: {got}"
                for cam, uv in zip(spec.rig, got, strict=True):
                    values[(f.name, cam)] = Value("point", np.array([*uv, 1.0]))
                continue
            if not isinstance(f, CONSTRUCTIONS):
                continue
            for cam in spec.rig:
                key = (f.name, cam)
                if isinstance(f, LineThrough):
                    values[key] = line_through(values[(f.a, cam)], values[(f.b, cam)])
                elif isinstance(f, Meet):
                    values[key] = intersection(values[(f.a, cam)], values[(f.b, cam)])
                elif isinstance(f, Midpoint):
                    values[key] = midpoint(values[(f.a, cam)], values[(f.b, cam)])
                elif isinstance(f, Vanishing):
                    values[key] = vanishing_point([values[(f.a, cam)], values[(f.b, cam)]])
                elif isinstance(f, Towards):
                    values[key] = line_towards(values[(f.a, cam)], values[(f.b, cam)])
                if not values[key].ok:
                    return f"{f.name} in {cam}: {values[key].reason}"
        self._down_link(spec, values, images)
        self._scene_far_windows(spec, images)
        for f in features:
            a, b = values[(f.name, spec.rig[0])], values[(f.name, spec.rig[1])]
            if a.kind == "point":
                pa, pb = finite(a.h), finite(b.h)
                if (pa is None or pb is None) and f.name not in role_names:
                    continue  # a vanishing point at infinity serves its lines, not the task
                if pa is None or pb is None:
                    return f"{f.name} lies at infinity in one image: it cannot be servoed onto"
                m.points[f.name] = (pa, pb)
            else:
                m.lines[f.name] = (a.h, b.h)
                if isinstance(f, LineThrough):
                    m.through[f.name] = (f.a, f.b)
        # A plate's outline (servo.outline), from the cycle after the image error first came under 2 px:
        # its shifts are a fraction of a pixel that matters at the goal; on the way in, the same shifts
        # moved one seed's start enough that its leading edge, at the end of a narrow search beside a
        # parallel edge, was lost in the sixth cycle (it had held there by as little without them).
        if "plate_mm" in spec.extra and self._near_goal:
            corners = list(dict.fromkeys(c for cs in self._edge_corners.values() for c in cs))
            face = Face.from_extra(spec.extra["face"])
            shifts = outline_shifts(rig, m, spec.extra["outline"], corners, spec.extra["plate_mm"] / 1000, face)
            self._outline = {(e, spec.rig[i]): v for (e, i), v in shifts.items()}
        # remember where the hand's points are on the hand, for the down-link when one is hidden
        kin = self.site.believed.kinematics
        p0, R0 = kin.frame_pose(kin.q(enc), TWIST_FRAME)
        hand_corners = {c for cs in self._edge_corners.values() for c in cs}
        for f in features:
            seen = all((f.name, c) not in self._hidden for c in spec.rig)
            if (
                (
                    (isinstance(f, TargetPoint | PatternPoint | CornerPoint) and f.name in self._robot_names(spec))
                    or f.name in hand_corners
                )
                and f.name in m.points
                and seen
            ):
                X = rig.point(m, f.name)
                self._on_hand[f.name] = (R0.T @ (X - p0), dict(enc), m.points[f.name])
        return m

    @staticmethod
    def _robot_names(spec: OperationSpec) -> set[str]:
        return hand_features(spec)

    def _stand_off(
        self, spec: OperationSpec, f: StandOff, values: dict[tuple[str, str], Value], rig: Rig
    ) -> tuple[np.ndarray, np.ndarray] | str:
        if self._F is None:
            return "no epipolar geometry from the targets to place it by"
        a, b = spec.rig
        x = [finite(values[(f.b, c)].h) for c in (a, b)]
        if any(p is None for p in x):
            return f"{f.b} lies at infinity"
        height = f.height_m + self._via_m
        return stand_off(*rig.cams, self._F, (values[(f.a, a)].h, values[(f.a, b)].h), (x[0], x[1]), height)

    def _epipolar_from_targets(self, spec: OperationSpec, history: Sequence[Mapping[str, Frame]]) -> str:
        """F from the targets both cameras of the rig see, for the stand-off points (weak calibration)."""
        self._F = None
        if not any(isinstance(f, StandOff) for f in needed_features(spec)):
            return ""
        frames = history[0] if history else self.site.capture(spec.rig)
        det = TargetDetector()
        try:
            self._F = fundamental_from_targets(*(det.detect(frames[c].image) for c in spec.rig))
        except ValueError as e:
            return f"a stand-off needs the epipolar geometry from the targets: {e}"
        return ""

    def _corners_of_edges(self, spec: OperationSpec) -> dict[str, list[str]]:
        """The hand's edges that corners are built on, each with those corners (meets), in spec order."""
        hand = self._robot_names(spec)
        out: dict[str, list[str]] = {}
        for f in needed_features(spec):
            if isinstance(f, Meet) and (f.a in hand or f.b in hand):
                for e in (f.a, f.b):
                    out.setdefault(e, []).append(f.name)
        return out

    def _with_far_window(self, key: tuple[str, str], s: EdgeState, image: np.ndarray) -> np.ndarray:
        """The edge's line: through both of its windows when it has a far one (``FarWindow``), else
        its one window's. A far window lost is dropped, and the edge goes on on its clicked window."""
        far = self._far.get(key)
        if far is None:
            return s.line
        s2 = far.segment.track(image)
        # checked every cycle: a far window that slides onto another edge passing behind the plate (the
        # floppy's leading edge on its way in) would turn the line with it; looser than at the start
        if s2.lost or not same_edge(s, s2, off_px=2.0, turn_deg=5.0):
            self._set_far(key, None, dropped=True)
            return s.line
        return FarWindow.line(s.point, s2.point, s.line)

    def _down_link(
        self, spec: OperationSpec, values: dict[tuple[str, str], Value], images: Mapping[str, np.ndarray]
    ) -> None:
        """Each hand edge picked for a corner (a meet of two edges) keeps its window's place along the
        edge, between its two corners or from its one (``EdgeAnchor``): otherwise the window stays put
        while the edge slides along itself, and runs off its end. Each such edge gets a far window
        too, on the first image, beside the corner farthest from its click (``FarWindow``), kept in
        place the same way."""
        for e, meets in self._edge_corners.items():
            for cam in spec.rig:
                t = self._trackers.get((e, cam))
                at = [finite(values[(m, cam)].h) for m in meets[:2]]
                if not isinstance(t, EdgeSegment) or t.state is None or t.state.lost or any(p is None for p in at):
                    continue
                other = at[1] if len(at) > 1 else None
                anchor = self._anchor.setdefault((e, cam), EdgeAnchor(t.window.centre, at[0], other))
                t.predict(anchor.place(t.state.direction, at[0], other))
                if self._far_due((e, cam)):
                    place = FarWindow.place(t.state.point, at, t.geometry.length)
                    seg = self._far_segment(t, [] if place is None else [place], self._complete(cam, images[cam]))
                    self._set_far((e, cam), seg and FarWindow(seg, EdgeAnchor(seg.window.centre, at[0], other)))
                far = self._far[(e, cam)]
                if far is not None and far.anchor is not None:
                    far.segment.predict(far.anchor.place(t.state.direction, at[0], other))

    def _follow_hand(self, spec: OperationSpec, enc: dict[str, float], rig: Rig) -> None:
        """Down-link from the hand's motion, before a fixed rig's images are measured: each hand edge's
        windows move as the hand moved since its corner was last seen (encoders through the believed
        kinematics and cameras), so the search is centred where the edge should be, not where it was.

        Left where they were, the windows had the whole cycle's motion to find (up to 0.4 of their
        search by the step bound, more when the calibration's error makes the true motion larger),
        and the floppy's leading edge, a narrow search beside a parallel edge 6 px off, was lost at
        the end of its search on some paths. The model's error enters in proportion to one cycle's
        motion (a few percent of it: a tenth of a pixel at the step bound).
        """
        kin = self.site.believed.kinematics
        p_now, R_now = kin.frame_pose(kin.q(enc), TWIST_FRAME)
        for e, meets in self._edge_corners.items():
            if not meets or meets[0] not in self._on_hand:
                continue
            local, enc_then, _ = self._on_hand[meets[0]]
            p_then, R_then = kin.frame_pose(kin.q(enc_then), TWIST_FRAME)
            ends = np.array([p_then + R_then @ local, p_now + R_now @ local])
            for i, cam in enumerate(spec.rig):
                t = self._trackers.get((e, cam))
                if not isinstance(t, EdgeSegment) or t.window is None or (t.state is not None and t.state.lost):
                    continue
                then, now = rig.cams[i].project(ends)
                moved = now - then
                t.predict(t.window.centre + moved)
                far = self._far.get((e, cam))
                if far is not None and far.segment.window is not None:
                    far.segment.predict(far.segment.window.centre + moved)

    def _scene_far_windows(self, spec: OperationSpec, images: Mapping[str, np.ndarray]) -> None:
        """A scene edge seen by a fixed rig stands still in the images: its far window goes a window and
        a half along it from the click, on whichever side the edge goes on, once (the drive's front
        edges that give the floppy's V1: their angle is the vanishing point's)."""
        if self.site.believed.kinematics.carried_by(spec.rig[0], self.joints):
            return
        hand = self._robot_names(spec)
        for f in needed_features(spec):
            if not isinstance(f, EdgeLine) or f.name in hand or f.name in self._edge_corners:
                continue
            for cam in spec.rig:
                t = self._trackers.get((f.name, cam))
                due = self._far_due((f.name, cam))
                if not due or not isinstance(t, EdgeSegment) or t.state is None or t.state.lost:
                    continue
                step = 1.5 * t.geometry.length * t.state.direction
                image = self._complete(cam, images[cam])
                seg = self._far_segment(t, [t.state.point + step, t.state.point - step], image)
                self._set_far((f.name, cam), seg and FarWindow(seg, None))

    def _far_due(self, key: tuple[str, str]) -> bool:
        """Whether an edge's far window is to be placed this cycle: never tried, or refused or dropped
        ``FAR_RETRY_CYCLES`` ago (the scene behind a hand edge changes as the hand moves)."""
        if key not in self._far:
            return True
        return self._far[key] is None and self._result.cycles >= self._far_retry.get(key, 0)

    def _set_far(self, key: tuple[str, str], far: FarWindow | None, dropped: bool = False) -> None:
        """A far window placed, refused where it was tried, or ``dropped`` (it lost its edge)."""
        self._far[key] = far
        tries = 0 if far is not None or dropped else self._far_tries.get(key, 0) + 1
        self._far_tries[key] = tries
        if far is None:
            again = tries < FAR_ATTEMPTS
            self._far_retry[key] = self._result.cycles + FAR_RETRY_CYCLES if again else np.inf

    @staticmethod
    def _far_segment(t: EdgeSegment, candidates: list[np.ndarray], image: np.ndarray) -> EdgeSegment | None:
        """A second window on the edge of ``t`` at the first of ``candidates`` where it locks on the
        same edge (its polarity, within a pixel of its line and a few degrees of its direction),
        searching ``FarWindow.SEARCH_PX`` across it."""
        g = t.geometry
        geometry = EdgeGeometry(g.length, min(g.search, FarWindow.SEARCH_PX), g.mask)
        for at in candidates:
            seg = EdgeSegment(geometry, t.min_contrast, name=f"{t.name} (far window)")
            if not seg.initialise(image, at, t.state.angle):
                continue
            if seg.polarity == t.polarity and same_edge(t.state, seg.state):
                return seg
        return None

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
        if self._hidden_too_long(key, self.max_hidden_hand_s):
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

    def _scene_fallback(
        self,
        spec: OperationSpec,
        f: TargetPoint,
        cam: str,
        image: np.ndarray,
        rig: Rig,
        seen: Mapping[str, Value],
        before: Mapping[tuple[str, str], np.ndarray],
    ) -> Value | None:
        """A scene target hidden (the hand passing in front, or resting there at the goal).

        The whole image is searched for it again each cycle. Meanwhile the scene's other targets
        stand in for it, the rigid scene's down-link: three or more of them seen now, and where
        they were when it was last seen, give the affine map that carries it along, a measurement
        as good as theirs when they agree to ``MAX_GROUP_RESIDUAL_PX``. Without them a fixed rig's
        last image position stands in for up to ``max_hidden_s``, as a prediction that never
        counts towards convergence. A manipulator's feature has none of this, nor does a scene
        feature seen by cameras the hand carries without its group (there the scene moves).
        """
        key = (f.name, cam)
        if f.name in self._robot_names(spec) or key not in self._last:
            return None
        # where the others were when this one was last seen: remembered at its first miss
        ref = self._group_ref.setdefault(
            key,
            {
                n: before[(n, cam)]
                for n in seen
                if (n, cam) in before and n != f.name and n not in self._robot_names(spec)
            },
        )
        again = self._redetect(key, f, image)
        if again is not None:
            self._last[key] = again
            self._group_ref.pop(key, None)
            return Value("point", np.array([*again, 1.0]))
        self._hidden.setdefault(key, self.site.time)
        now = {n: seen[n].uv for n in ref if n in seen and seen[n].kind == "point" and seen[n].uv is not None}
        if len(now) >= 3:
            group = RigidGroup({**{n: ref[n] for n in now}, f.name: self._last[key]})
            out, why = group.predict(now)
            if not why and group.residual_px <= MAX_GROUP_RESIDUAL_PX:
                return Value("point", np.array([*out[f.name], 1.0]))
        if rig.on_hand or self._hidden_too_long(key, self.max_hidden_s):
            return None
        self.predicted = True
        return Value("point", np.array([*self._last[key], 1.0]))

    def _hidden_too_long(self, key: tuple[str, str], limit_s: float) -> bool:
        """Whether a feature unseen since a first miss (remembered now if this is it) is past ``limit_s``."""
        return self.site.time - self._hidden.setdefault(key, self.site.time) > limit_s

    def _redetect(self, key: tuple[str, str], f: TargetPoint, image: np.ndarray) -> np.ndarray | None:
        """Search the whole image for a hidden target; on success it is tracked again from there.

        The search is made once per camera and cycle, whichever targets it is for: it is the dearest
        thing a cycle does (two detector passes over the whole frame, 15-20 ms), and the first cycle,
        or the hand passing in front of a group, asks it for several targets at once.
        """
        cam = key[1]
        image = self._complete(cam, image)
        if cam not in self._whole or self._whole[cam][0] is not image:
            self._whole[cam] = (image, self._detector.detect(image))
        found = [d for d in self._whole[cam][1] if d.target_id == f.target_id]
        if not found:
            return None
        t = Target(self._detector)
        t.start(found[0])
        self._trackers[key] = t
        self._hidden.pop(key, None)
        return t.state.centre

    def _rig(self, spec: OperationSpec, encoders: dict[str, float]) -> Rig:
        b = self.site.believed
        on_hand = b.kinematics.carried_by(spec.rig[0], self.joints)
        return Rig((b.camera(spec.rig[0], encoders), b.camera(spec.rig[1], encoders)), spec.rig, on_hand)

    # -- the loop -------------------------------------------------------------------------------------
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

    def begin(self, spec: OperationSpec, history: Sequence[Mapping[str, Frame]] = ()) -> OperationResult | None:
        """Start ``spec``; returns its result at once when it is rejected before any motion.

        ``history`` is the site's frames from the one the spec's features were picked on up to now.
        Pattern points are found on that frame and followed forward through the rest (catch-up), so
        whatever moved while the spec was in flight does not break their initialisation.
        """
        if self.running:
            return OperationResult(spec.kind, "rejected", f"a {self._spec.kind} is still running: abort it first")
        problems = spec.problems()
        if problems:
            return OperationResult(spec.kind, "rejected", "; ".join(problems))
        self.regulator.reset()
        self._trackers.clear()
        self._last.clear()
        self._hidden.clear()
        self._group_ref.clear()
        self._on_hand.clear()
        self._anchor.clear()
        self._far.clear()
        self._far_retry.clear()
        self._far_tries.clear()
        self._outline.clear()
        self._partial, self._completed = {}, {}
        self._edge_corners = self._corners_of_edges(spec)
        self._approach = None
        why = self._fixed_point_problem(spec)
        if why:
            return OperationResult(spec.kind, "rejected", why)
        self._grasp = None
        if spec.kind == GRASP:
            grasp = Grasp(self.site, spec)
            why = grasp.initialise(self.site.capture((grasp.camera,))[grasp.camera].image)
            if why:
                return OperationResult(spec.kind, "rejected", why)
            self._grasp = grasp
        elif spec.kind == "approach":
            approach = Approach(self.site, spec)
            why = approach.initialise()
            if why:
                return OperationResult(spec.kind, "rejected", why)
            self._approach = approach
        else:
            why = self._epipolar_from_targets(spec, history)
            why = why or self._catch_up(spec, history)
            if why:
                return OperationResult(spec.kind, "rejected", why)
        self._spec = spec
        self._guarded = None
        self._via_m = float(spec.extra.get("via_mm", 0.0)) / 1000 if spec.kind != GUARDED else 0.0
        self._near_goal = False
        self._task = None if self._approach is not None or spec.kind in (GUARDED, GRASP) else build_task(spec)
        self._monitor = Monitor(
            spec.tolerance_px, spec.settle_cycles, spec.timeout_s, mean_tolerance_px=spec.settle_mean_px
        )
        self._t0 = self.site.time
        self._result = OperationResult(spec.kind, "failed", warnings=spec.invariance_warnings())
        self.operator_twist = None if spec.operator_twist is None else np.asarray(spec.operator_twist, float)
        self._sigma0 = None
        self._force0 = self.wrist_force(self.site.encoders())
        return None

    def _fixed_point_problem(self, spec: OperationSpec) -> str:
        """A fixed point stands still in the images: it can only be the hand's on a rig the hand
        carries, and only the scene's on a fixed one."""
        if spec.kind == "approach":
            return ""  # its goal image positions are its own, not features
        carried = self.site.believed.kinematics.carried_by(spec.rig[0], self.joints)
        hand = hand_features(spec)
        for f in needed_features(spec):
            if isinstance(f, FixedPoint) and (f.name in hand) != carried:
                side, rig = ("the hand's", "fixed in the cell") if not carried else ("the scene's", "on the hand")
                return (
                    f"{f.name} is a fixed point, which cannot be {side} with the cameras {rig}: "
                    "it would never move in the images"
                )
        return ""

    def _catch_up(self, spec: OperationSpec, history: Sequence[Mapping[str, Frame]]) -> str:
        """Features picked on an image (patterns, corners, edges) are found on the frame they were
        picked on and followed forward through the frames since, to the present."""
        picked = [f for f in needed_features(spec) if isinstance(f, TRACKED_FROM_FRAME)]
        if not picked:
            return ""
        if not history or history[0][spec.rig[0]].index != spec.frame_id:
            oldest = history[0][spec.rig[0]].index if history else None
            held = f"the oldest held is {oldest}" if oldest is not None else "none are held"
            return f"frame {spec.frame_id} the features were picked on is no longer held ({held}): pick them again"
        # a scene feature seen by a fixed rig does not move in its images: a narrow search does for it,
        # and keeps clear of a neighbouring edge that a wide one would call ambiguous
        fixed = not self.site.believed.kinematics.carried_by(spec.rig[0], self.joints)
        still = {f.name: fixed and f.name not in self._robot_names(spec) for f in picked}
        for f in picked:
            for cam in spec.rig:
                tracker, ok = self._initialise_picked(f, cam, history[0][cam].image, still[f.name])
                if not ok:
                    return f"on frame {spec.frame_id}: {ok.reason}"
                self._trackers[(f.name, cam)] = tracker
        for frames in history[1:]:
            for f in picked:
                for cam in spec.rig:
                    s = self._trackers[(f.name, cam)].track(frames[cam].image)
                    if s.lost:
                        return f"while catching up to the present (frame {frames[cam].index}): {s.reason}"
        return ""

    @staticmethod
    def _initialise_picked(f, cam: str, image: np.ndarray, still: bool = False):
        """The tracker of a feature picked at a click, initialised there, and its verdict (``still``: a
        scene feature of a fixed rig, which never moves in the images)."""
        click = f.click(cam)
        name = f"{f.name} in {cam}"
        if isinstance(f, CornerPoint):
            t = Corner(name=name, far_arms=still)
            return t, t.initialise(image, np.asarray(click[:2], float))
        if isinstance(f, EdgeLine):
            search = min(f.search_px or EdgeGeometry.search, NARROW_SEARCH_PX if still else EdgeGeometry.search)
            geometry = EdgeGeometry(search=search) if search != EdgeGeometry.search else None
            t = EdgeSegment(geometry, name=name)
            return t, t.initialise(image, np.asarray(click[:2], float), np.radians(click[2]))
        # two levels reach the few pixels a frame moves, and let a click sit 22 px from the border
        t = SSDPattern(levels=2, name=name)
        return t, t.initialise(image, np.asarray(click, float))

    def abort(self, reason: str) -> OperationResult | None:
        """Stop the running operation now (the arm is commanded to rest in this call)."""
        if not self.running:
            return None
        self._result.status, self._result.reason = "aborted", reason
        return self._end()

    def _end(self) -> OperationResult:
        self.site.stop()
        r = self._result
        r.sim_time_s = self.site.time - self._t0
        self._spec = None
        self.last_measurement = None
        return r

    def _stop(self, status: str, reason: str) -> OperationResult:
        self._result.status, self._result.reason = status, reason
        return self._end()

    def cycle(self, frames: Mapping[str, Frame] | None = None) -> OperationResult | None:
        """One control cycle on ``frames`` (captured now when not given, only where the trackers read
        when ``draws_regions``); the result once it ended.

        The caller lets ``dt`` pass between cycles, with the command of this one applied; a caller
        that runs at the rate its machine sustains sets ``dt`` to the time it will hold this command
        (the integral and the bound on each cycle's image motion go by it).
        """
        spec = self._spec
        if frames is None:
            want = self.regions_wanted(spec.rig) if self.draws_regions else None
            frames = self.site.capture(spec.rig) if want is None else self.site.capture(spec.rig, want)
        t0 = time.perf_counter()
        enc = self.site.encoders()
        self.predicted = False
        first = self._result.cycles == 0
        if spec.kind == GRASP:
            done = self._grasp_cycle(frames, enc)
            self.timing = {"tracking": 0.0, "servo": time.perf_counter() - t0}
            return done
        if spec.kind == GUARDED:
            done = self._guarded_cycle(frames, enc)
            self.timing = {"tracking": 0.0, "servo": time.perf_counter() - t0}
            return done
        got = self._approach.measure(frames, enc) if self._approach is not None else self._stereo(frames, enc, first)
        t1 = time.perf_counter()
        if isinstance(got, str):
            return self._stop("rejected" if first else "failed", got)
        e, J, operator = got
        done = self._servo(e, J, operator, enc)
        self.timing = {"tracking": t1 - t0, "servo": time.perf_counter() - t1}
        return done

    def _stereo(self, frames: Mapping[str, Frame], enc: dict[str, float], first: bool) -> tuple | str:
        """The stereo task's error, Jacobian and operator twist from both images; or why not."""
        spec, task = self._spec, self._task
        kin = self.site.believed.kinematics
        rig = self._rig(spec, enc)
        self._drawn(frames, spec.rig)
        m = self._measure(spec, {c: frames[c].image for c in spec.rig}, first, enc, rig)
        if isinstance(m, str):
            return m
        self.last_measurement = m
        if first:
            why = task.check(m, rig)
            if why:
                return why
        e = task.error(m, rig)
        J = task.jacobian(m, rig, kin.point(kin.q(enc), TWIST_FRAME))
        operator = self.operator_twist
        if spec.operator_toward is not None:
            # what an operator does with the free DOF: push P towards the point they chose
            # (estimated like everything else, from the images and the believed rig)
            gap = rig.point(m, spec.operator_toward) - rig.point(m, spec.roles["P"])
            operator = np.r_[self.operator_gain * gap, np.zeros(3)]
        return e, J, operator

    def _guarded_cycle(self, frames: Mapping[str, Frame], enc: dict[str, float]) -> OperationResult | None:
        """One cycle of the guarded insertion: on the first, its axis from the confirmed images; then the
        palm's twist from its believed pose and the wrist force, no tracking (vision's part is done)."""
        spec, result = self._spec, self._result
        kin = self.site.believed.kinematics
        p, R = kin.frame_pose(kin.q(enc), TWIST_FRAME)
        if self._guarded is None:
            got = self._insertion_axis(spec, frames, enc, p)
            if isinstance(got, str):
                return self._stop("rejected", got)
            plan = InsertionPlan.from_extra(spec.extra)  # problems() has refused a plan that is a sentence
            self._guarded = GuardedInsertion(plan, got, p, R)
        f_env = -(self.wrist_force(enc) - self._force0)  # the sensor reads the hand's pull on the wrist
        out = self._guarded.step(p, R, f_env)
        result.cycles += 1
        result.measured = self._guarded.summary()
        if isinstance(out, tuple):
            return self._stop(*out)
        if self.site.time - self._t0 > spec.timeout_s:
            travel = result.measured["travel_mm"]
            return self._stop("failed", f"timed out after {spec.timeout_s:.0f} s, {travel:.1f} mm along the axis")
        q_arm = np.array([enc[j] for j in self.joints])
        J_arm = kin.jacobian(kin.q(enc), TWIST_FRAME, self.joints)
        qdot, _held = twist_to_joints(J_arm, out, q_arm, *self._limits)
        self.site.command_joint_velocity(qdot)
        return None

    def _grasp_cycle(self, frames: Mapping[str, Frame], enc: dict[str, float]) -> OperationResult | None:
        """One cycle of the ORU grasp: its phase decides the palm's twist (servo.grasp)."""
        spec, result = self._spec, self._result
        f_env = -(self.wrist_force(enc) - self._force0)  # the sensor reads the hand's pull on the wrist
        out = self._grasp.step(frames, enc, self.operator_twist, f_env, self.dt)
        st = self._grasp.state
        result.cycles += 1
        result.measured = st.summary()
        if np.isfinite(st.image_error_px):
            result.final_image_error_px = st.image_error_px
            result.error_history.append(st.image_error_px)
        if isinstance(out, tuple):
            return self._stop(*out)
        if self.site.time - self._t0 > spec.timeout_s:
            return self._stop("failed", f"timed out after {spec.timeout_s:.0f} s in the grasp's {st.phase} phase")
        kin = self.site.believed.kinematics
        q_arm = np.array([enc[j] for j in self.joints])
        J_arm = kin.jacobian(kin.q(enc), TWIST_FRAME, self.joints)
        qdot, _held = twist_to_joints(J_arm, out, q_arm, *self._limits)
        self.site.command_joint_velocity(qdot)
        return None

    def _insertion_axis(
        self, spec: OperationSpec, frames: Mapping[str, Frame], enc: dict[str, float], hand: np.ndarray
    ) -> InsertionAxis | str:
        """L, Q and Q2 tracked on the confirmed frames and triangulated with the believed rig."""
        rig = self._rig(spec, enc)
        self._drawn(frames, spec.rig)
        m = self._measure(spec, {c: frames[c].image for c in spec.rig}, True, enc, rig)
        if isinstance(m, str):
            return m
        return measured_axis(rig, m, spec.roles, hand)

    def _drawn(self, frames: Mapping[str, Frame], cameras: Sequence[str]) -> None:
        """Which of this cycle's frames were drawn only in regions."""
        self._completed.clear()
        self._partial = {c: frames[c].regions for c in cameras if frames[c].regions is not None}

    def _servo(
        self, e: np.ndarray, J: np.ndarray, operator: np.ndarray | None, enc: dict[str, float]
    ) -> OperationResult | None:
        """Checks, convergence, the PI law and the joint command: the same for every task."""
        result = self._result
        kin = self.site.believed.kinematics
        sigma = np.linalg.svd(J, compute_uv=False)
        if self._sigma0 is None:
            self._sigma0 = sigma[-1]
            if self._sigma0 < 1e-6 * sigma[0]:
                return self._stop(
                    "rejected", "the features constrain fewer directions than the task needs (J is singular)"
                )
            # Well-posed tasks here start at 1:100 or better; at 1:1000 the weakest direction is held
            # by a few hundredths of a pixel, so image noise and model error steer it.
            if self._sigma0 < MIN_CONDITIONING * sigma[0]:
                return self._stop(
                    "rejected",
                    f"the features hold one direction of the hand only weakly (1:{sigma[0] / self._sigma0:.0f} "
                    "against the strongest): pick features farther apart, or cameras farther apart",
                )
        elif sigma[-1] < 0.1 * self._sigma0:
            return self._stop(
                "failed",
                "stopped near a visual singularity: the task's weakest direction lost 90% of its image gain on the way",
            )
        push = float(np.linalg.norm(self.wrist_force(enc) - self._force0))
        if push > self.contact_limit_n:
            return self._stop(
                "failed",
                f"stopped: the hand met an obstacle (the wrist force rose by {push:.0f} N, over the "
                f"{self.contact_limit_n:.0f} N contact limit); the straight path to the goal is blocked - "
                "start from elsewhere",
            )
        result.cycles += 1
        result.final_image_error_px = float(np.max(np.abs(e)))
        result.error_history.append(result.final_image_error_px)
        if result.final_image_error_px < VIA_SWITCH_PX and not self.predicted:
            self._near_goal = True
        if self._via_m and result.final_image_error_px < VIA_SWITCH_PX and not self.predicted:
            self._via_m = 0.0  # at the via: the stand-offs go down to their own height from the next cycle
        # a cycle on predicted features never counts towards convergence
        status = self._monitor.update(e, self.site.time - self._t0, measured=not self.predicted)
        if status is not None:
            return self._stop("converged", "") if status == "converged" else self._stop("failed", status)
        twist = self.regulator(e, J, self.dt, operator, max_step_px=self._step_bound())
        q = kin.q(enc)
        q_arm = np.array([enc[j] for j in self.joints])
        J_arm = kin.jacobian(q, TWIST_FRAME, self.joints)
        qdot, _held = twist_to_joints(J_arm, twist, q_arm, *self._limits)
        self.site.command_joint_velocity(qdot)
        if self.record_joints:
            result.joint_history.append(q_arm.tolist())
        return None

    def wrist_force(self, enc: dict[str, float]) -> np.ndarray:
        """The wrist force in world axes: the sensor reads it in its own frame, which turns with the hand."""
        kin = self.site.believed.kinematics
        _, R = kin.frame_pose(kin.q(enc), WRIST_SENSOR)
        return R @ np.asarray(self.site.sensors().wrist_force, float)

    def _step_bound(self) -> float | None:
        """The image motion per cycle the running operation's trackers can follow: a fraction of the
        tightest search among them (targets 30 px, edges 10, corners 6, patterns about 10). The
        approach's edge windows are moved by its targets' motion before they search, so its targets
        alone bound it."""
        if self._approach is not None:
            trackers = self._approach.trackers
        else:
            # a scene feature seen by a fixed rig does not move in the images: its search bounds nothing
            rig_on_hand = self.site.believed.kinematics.carried_by(self._spec.rig[0], self.joints)
            hand = self._robot_names(self._spec)
            trackers = [t for (n, _), t in self._trackers.items() if rig_on_hand or n in hand]
        reach = []
        for t in trackers:
            if isinstance(t, Target):
                reach.append(t.search)
            elif isinstance(t, Corner | EdgeSegment):
                reach.append(float(t.geometry.search))
            elif isinstance(t, SSDPattern):
                reach.append(SSD_REACH_PX)
        return STEP_FRACTION * min(reach) if reach else None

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
