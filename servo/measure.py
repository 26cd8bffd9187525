"""The stereo measurement: every feature a spec's roles need, tracked in both images of a rig, and its
constructions evaluated, each cycle (the paper's feature network, section 2.3).

Basic features own their windows (``tracking``); composites get their state from them (up-links,
``tracking.network.construct``) and keep them in place (down-links: the hand's motion moves its
edges' windows, a corner keeps its edges' windows along them, ``servo.far_windows``). A hidden marker
is stood in for (``servo.occlusion``). What comes out is a ``Measurement``: image points and lines by
name, in both images, for a task to take its error and Jacobian from.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from servo.far_windows import FarWindows
from servo.geometry import stand_off
from servo.occlusion import Occlusion, point
from servo.operation import (
    CONSTRUCTION_NAMES,
    CONSTRUCTIONS,
    ROLES,
    TRACKED_FROM_FRAME,
    CornerPoint,
    EdgeLine,
    FixedPoint,
    LineThrough,
    Meet,
    OperationSpec,
    PatternPoint,
    StandOff,
    TargetPoint,
    hand_features,
)
from servo.outline import Face, outline_shifts
from servo.regions import covered, regions_for
from servo.site import TWIST_FRAME, Frame, Region, Site
from servo.tasks import Measurement, Rig
from tracking.corners import ARM_MASK_PX, Corner
from tracking.edges import NARROW_SEARCH_PX, EdgeGeometry, EdgeSegment
from tracking.network import Value, construct, finite
from tracking.ssd import SSDPattern
from tracking.stereo import fundamental_from_targets
from tracking.targets import Target, TargetDetector

Tracker = Target | SSDPattern | Corner | EdgeSegment
SSD_REACH_PX = 10.0  # how far a two-level 20 px pattern converges from
# Each cycle's predicted image motion stays within this fraction of the tightest tracker's search.
STEP_FRACTION = 0.4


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


def step_bound(trackers: Sequence[Tracker]) -> float | None:
    """The image motion per cycle these trackers can follow: a fraction of the tightest search among
    them (targets 30 px, edges 10, corners 6, patterns about 10); None when there are none."""
    reach = []
    for t in trackers:
        if isinstance(t, Target):
            reach.append(t.search)
        elif isinstance(t, Corner | EdgeSegment):
            reach.append(float(t.geometry.search))
        elif isinstance(t, SSDPattern):
            reach.append(SSD_REACH_PX)
    return STEP_FRACTION * min(reach) if reach else None


def fixed_point_problem(site: Site, joints: Sequence[str], spec: OperationSpec) -> str:
    """A fixed point stands still in the images: it can only be the hand's on a rig the hand carries,
    and only the scene's on a fixed one."""
    carried = site.believed.kinematics.carried_by(spec.rig[0], joints)
    hand = hand_features(spec)
    for f in needed_features(spec):
        if isinstance(f, FixedPoint) and (f.name in hand) != carried:
            side, rig = ("the hand's", "fixed in the cell") if not carried else ("the scene's", "on the hand")
            return (
                f"{f.name} is a fixed point, which cannot be {side} with the cameras {rig}: "
                "it would never move in the images"
            )
    return ""


def initialise_picked(f, cam: str, image: np.ndarray, still: bool = False) -> tuple[Tracker, object]:
    """The tracker of a feature picked at a click, initialised there, and its verdict (``still``: a
    scene feature of a fixed rig, which never moves in the images)."""
    click = f.click(cam)
    name = f"{f.name} in {cam}"
    if isinstance(f, CornerPoint):
        arms = f.arms_in(cam)
        if arms is None:
            t = Corner(name=name, far_arms=still)
            return t, t.initialise(image, np.asarray(click[:2], float))
        a0, a1, length, search, gap = arms  # the two edges the operator chose, in the windows that held them
        t = Corner(EdgeGeometry(length, search, ARM_MASK_PX), gap_px=gap, name=name, far_arms=still)
        return t, t.initialise(image, np.asarray(click[:2], float), arms=(np.radians(a0), np.radians(a1)))
    if isinstance(f, EdgeLine):
        search = min(f.search_px or EdgeGeometry.search, NARROW_SEARCH_PX if still else EdgeGeometry.search)
        geometry = EdgeGeometry(search=search) if search != EdgeGeometry.search else None
        t = EdgeSegment(geometry, name=name)
        return t, t.initialise(image, np.asarray(click[:2], float), np.radians(click[2]))
    # two levels reach the few pixels a frame moves, and let a click sit 22 px from the border
    t = SSDPattern(levels=2, name=name)
    return t, t.initialise(image, np.asarray(click, float))


class StereoMeasure:
    """One spec's features in both images of its rig: ``begin`` on the spec's frames, then ``measure``
    once a cycle. ``raise_m`` lifts the stand-offs (a via, set by the operation); ``outline`` turns the
    plate's outline correction on (from near the goal)."""

    def __init__(self, site: Site, joints: Sequence[str]) -> None:
        self.site = site
        self.joints = tuple(joints)
        self.trackers: dict[tuple[str, str], Tracker] = {}
        self.occlusion = Occlusion(site, self.trackers, self._complete)
        self.far = FarWindows()
        self.edge_corners: dict[str, list[str]] = {}  # each hand edge: the meets (corners) it is in
        self.F: np.ndarray | None = None  # first camera to second, from the targets (stand-offs)
        self.raise_m = 0.0
        self.outline = False
        self._shifts: dict[tuple[str, str], float] = {}  # a plate's outline edges (servo.outline), per camera
        self._partial: dict[str, tuple[Region, ...]] = {}  # this cycle's frames drawn only in regions
        self._completed: dict[str, np.ndarray] = {}  # ... and their whole images, once something needed them
        self.redrawn = 0  # frames drawn whole again because a window left its region
        self.spec: OperationSpec | None = None

    # -- the start -----------------------------------------------------------------------------------
    def begin(self, spec: OperationSpec, history: Sequence[Mapping[str, Frame]]) -> str:
        """Trackers found on the spec's frame and caught up to now, F from the targets; or why not."""
        self.spec = spec
        self.trackers.clear()
        self.occlusion.clear()
        self.far.clear()
        self._shifts.clear()
        self._partial, self._completed = {}, {}
        self.raise_m, self.outline = 0.0, False
        self.hand = hand_features(spec)
        self.fixed_rig = not self.site.believed.kinematics.carried_by(spec.rig[0], self.joints)
        self.features = needed_features(spec)
        self.edge_corners = self._corners_of_edges()
        return self._epipolar_from_targets(history) or self._catch_up(history)

    def _corners_of_edges(self) -> dict[str, list[str]]:
        """The hand's edges that corners are built on, each with those corners (meets), in spec order."""
        out: dict[str, list[str]] = {}
        for f in self.features:
            if isinstance(f, Meet) and (f.a in self.hand or f.b in self.hand):
                for e in (f.a, f.b):
                    out.setdefault(e, []).append(f.name)
        return out

    def _epipolar_from_targets(self, history: Sequence[Mapping[str, Frame]]) -> str:
        """F from the targets both cameras of the rig see, for the stand-off points (weak calibration)."""
        self.F = None
        spec = self.spec
        if not any(isinstance(f, StandOff) for f in self.features):
            return ""
        frames = history[0] if history else self.site.capture(spec.rig)
        det = TargetDetector()
        try:
            self.F = fundamental_from_targets(*(det.detect(frames[c].image) for c in spec.rig))
        except ValueError as e:
            return f"a stand-off needs the epipolar geometry from the targets: {e}"
        return ""

    def _catch_up(self, history: Sequence[Mapping[str, Frame]]) -> str:
        """Features picked on an image (patterns, corners, edges) are found on the frame they were
        picked on and followed forward through the frames since, to the present."""
        spec = self.spec
        picked = [f for f in self.features if isinstance(f, TRACKED_FROM_FRAME)]
        if not picked:
            return ""
        if not history or history[0][spec.rig[0]].index != spec.frame_id:
            oldest = history[0][spec.rig[0]].index if history else None
            held = f"the oldest held is {oldest}" if oldest is not None else "none are held"
            return f"frame {spec.frame_id} the features were picked on is no longer held ({held}): pick them again"
        # a scene feature seen by a fixed rig does not move in its images: a narrow search does for it,
        # and keeps clear of a neighbouring edge that a wide one would call ambiguous
        for f in picked:
            for cam in spec.rig:
                still = self.fixed_rig and f.name not in self.hand
                tracker, ok = initialise_picked(f, cam, history[0][cam].image, still)
                if not ok:
                    return f"on frame {spec.frame_id}: {ok.reason}"
                self.trackers[(f.name, cam)] = tracker
        for frames in history[1:]:
            for f in picked:
                for cam in spec.rig:
                    s = self.trackers[(f.name, cam)].track(frames[cam].image)
                    if s.lost:
                        return f"while catching up to the present (frame {frames[cam].index}): {s.reason}"
        return ""

    # -- the regions a cycle reads ---------------------------------------------------------------------
    def regions(self, cameras: Sequence[str], first: bool) -> dict[str, list[Region]] | None:
        """Every tracker's window with its search, grown by ``servo.regions.MARGIN_PX``; an empty list
        for a camera not read. None when whole frames are needed: on the first cycle, while a marker
        is hidden (the whole image is searched for it) or while an edge's far window is still to be
        placed."""
        spec = self.spec
        if first or self.occlusion.hidden or self._far_to_place():
            return None
        size = {c: (i.width, i.height) for c, i in self.site.believed.intrinsics.items()}
        return {c: regions_for(self.footprints(c), size[c]) if c in spec.rig else [] for c in cameras}

    def footprints(self, cam: str) -> list[np.ndarray]:
        """What each tracker in ``cam`` reads (window and search), as boxes (u0, v0, u1, v1)."""
        trackers = [t for (_, c), t in self.trackers.items() if c == cam] + self.far.segments(cam)
        return [b for t in trackers if (b := t.footprint()) is not None]

    def _far_to_place(self) -> bool:
        """Whether an edge may still get its far window (placed on a whole image)."""
        for f in self.features:
            gets_one = isinstance(f, EdgeLine) and (
                f.name in self.edge_corners or (self.fixed_rig and f.name not in self.hand)
            )
            if gets_one and any(not self.far.tried((f.name, c)) for c in self.spec.rig):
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

    def _images(self, frames: Mapping[str, Frame]) -> dict[str, np.ndarray]:
        """The images to measure: this cycle's, or whole ones where a window has left what was drawn."""
        rig = self.spec.rig
        self._completed.clear()
        self._partial = {c: frames[c].regions for c in rig if frames[c].regions is not None}
        images = {c: frames[c].image for c in rig}
        for cam in list(self._partial):
            size = images[cam].shape[1::-1]
            if not all(covered(b, self._partial[cam], size) for b in self.footprints(cam)):
                images[cam] = self._complete(cam, images[cam])
        return images

    def step_trackers(self) -> list[Tracker]:
        """The trackers whose search bounds each cycle's image motion: a scene feature seen by a fixed
        rig does not move in the images, so its search bounds nothing."""
        return [t for (n, _), t in self.trackers.items() if not self.fixed_rig or n in self.hand]

    # -- one cycle -----------------------------------------------------------------------------------
    @property
    def predicted(self) -> bool:
        """Whether this cycle's measurement used a prediction for a hidden feature."""
        return self.occlusion.predicted

    def measure(self, frames: Mapping[str, Frame], enc: dict[str, float], rig: Rig, cycle: int) -> Measurement | str:
        """Track every feature in both images and evaluate the constructions; or say why not."""
        spec = self.spec
        first = cycle == 0
        self.occlusion.new_cycle()
        before = dict(self.occlusion.last)  # where each target was seen last, before this cycle's images
        if not first and not rig.on_hand:
            self.follow_hand(enc, rig)
        images = self._images(frames)
        values: dict[tuple[str, str], Value] = {}
        for cam in spec.rig:
            why = self._basics(cam, images[cam], first, enc, rig, values, before, cycle)
            if why:
                return why
        why = self._constructions(values, rig)
        if why:
            return why
        whole = lambda cam: self._complete(cam, images[cam])  # noqa: E731
        self.far.down_link(self.edge_corners, spec.rig, self.trackers, values, whole, cycle)
        if self.fixed_rig:
            scene_edges = [
                f.name
                for f in self.features
                if isinstance(f, EdgeLine) and f.name not in self.hand and f.name not in self.edge_corners
            ]
            self.far.scene(scene_edges, spec.rig, self.trackers, whole, cycle)
        m = self._measurement(values)
        if isinstance(m, str):
            return m
        self._correct_outline(m, rig)
        self._remember_hand(m, enc, rig)
        return m

    def _basics(self, cam, image, first, enc, rig, values, before, cycle) -> str:
        """The basic features in one image, into ``values``; hidden markers stood in for; or why not."""
        hidden: list[tuple[TargetPoint, str]] = []
        for f in self.features:
            key = (f.name, cam)
            if isinstance(f, FixedPoint):
                values[key] = point(f.click(cam))
                continue
            if isinstance(f, CONSTRUCTIONS):
                continue
            if isinstance(f, TargetPoint) and first and self.occlusion.redetect(key, f, image) is None:
                return f"{f.name} (target {f.target_id}) is not seen by {cam}"
            s = self.trackers[key].track(image)
            if isinstance(f, TargetPoint):
                if s.lost:
                    hidden.append((f, s.reason))  # once the rest of this image is measured
                else:
                    self.occlusion.seen(key, s.centre)
                    values[key] = point(s.centre)
            elif s.lost:
                if isinstance(f, PatternPoint):
                    return f"{f.name}: {s.reason}"
                named = f"{f.name} in {cam}"  # the tracker's own name (initialise_picked) heads its reason
                return s.reason if s.reason.startswith(named) else f"{named}: {s.reason}"
            elif isinstance(f, EdgeLine):
                line = self.far.line(key, s, image, cycle)
                values[key] = Value("line", line + [0.0, 0.0, self._shifts.get(key, 0.0)])
            else:
                values[key] = point(s.point if isinstance(f, CornerPoint) else s.centre)
        seen_here = {n: v for (n, c), v in values.items() if c == cam}
        for f, reason in hidden:
            held = self.occlusion.scene(f, cam, image, rig, self.hand, seen_here, before)
            if held is None:
                held = self.occlusion.hand(f, cam, image, enc, rig, self.hand)
            if held is None:
                return f"{f.name}: {reason} in {cam}"
            values[(f.name, cam)] = held
        return ""

    def _constructions(self, values: dict[tuple[str, str], Value], rig: Rig) -> str:
        """The constructions, in the spec's order, in both images (a stand-off needs both at once)."""
        for f in self.features:
            if isinstance(f, StandOff):
                got = self._stand_off(f, values, rig)
                if isinstance(got, str):
                    return f"{f.name}: {got}"
                for cam, uv in zip(self.spec.rig, got, strict=True):
                    values[(f.name, cam)] = point(uv)
                continue
            if not isinstance(f, CONSTRUCTIONS):
                continue
            for cam in self.spec.rig:
                v = construct(CONSTRUCTION_NAMES[type(f)], [values[(f.a, cam)], values[(f.b, cam)]])
                values[(f.name, cam)] = v
                if not v.ok:
                    return f"{f.name} in {cam}: {v.reason}"
        return ""

    def _stand_off(self, f: StandOff, values: dict[tuple[str, str], Value], rig: Rig) -> tuple | str:
        if self.F is None:
            return "no epipolar geometry from the targets to place it by"
        a, b = self.spec.rig
        x = [finite(values[(f.b, c)].h) for c in (a, b)]
        if any(p is None for p in x):
            return f"{f.b} lies at infinity"
        height = f.height_m + self.raise_m
        return stand_off(*rig.cams, self.F, (values[(f.a, a)].h, values[(f.a, b)].h), (x[0], x[1]), height)

    def _measurement(self, values: Mapping[tuple[str, str], Value]) -> Measurement | str:
        m = Measurement()
        role_names = set(self.spec.roles.values())
        for f in self.features:
            a, b = values[(f.name, self.spec.rig[0])], values[(f.name, self.spec.rig[1])]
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
        return m

    def _correct_outline(self, m: Measurement, rig: Rig) -> None:
        """A plate's outline (servo.outline), once ``outline`` is on: its shifts are a fraction of a pixel
        that matters at the goal; on the way in, the same shifts moved one seed's start enough that its
        leading edge, at the end of a narrow search beside a parallel edge, was lost in the sixth cycle."""
        spec = self.spec
        if "plate_mm" not in spec.extra or not self.outline:
            return
        corners = list(dict.fromkeys(c for cs in self.edge_corners.values() for c in cs))
        face = Face.from_extra(spec.extra["face"])
        shifts = outline_shifts(rig, m, spec.extra["outline"], corners, spec.extra["plate_mm"] / 1000, face)
        self._shifts = {(e, spec.rig[i]): v for (e, i), v in shifts.items()}

    def _remember_hand(self, m: Measurement, enc: dict[str, float], rig: Rig) -> None:
        """Where the hand's points are on the hand, for the down-link when one is hidden."""
        kin = self.site.believed.kinematics
        p0, R0 = kin.frame_pose(kin.q(enc), TWIST_FRAME)
        hand_corners = {c for cs in self.edge_corners.values() for c in cs}
        hidden = self.occlusion.hidden
        for f in self.features:
            on_hand = isinstance(f, TargetPoint | PatternPoint | CornerPoint) and f.name in self.hand
            seen = all((f.name, c) not in hidden for c in self.spec.rig)
            if (on_hand or f.name in hand_corners) and f.name in m.points and seen:
                X = rig.point(m, f.name)
                self.occlusion.on_hand[f.name] = (R0.T @ (X - p0), dict(enc), m.points[f.name])

    def follow_hand(self, enc: dict[str, float], rig: Rig) -> None:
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
        on_hand = self.occlusion.on_hand
        p_now, R_now = kin.frame_pose(kin.q(enc), TWIST_FRAME)
        for e, meets in self.edge_corners.items():
            if not meets or meets[0] not in on_hand:
                continue
            local, enc_then, _ = on_hand[meets[0]]
            p_then, R_then = kin.frame_pose(kin.q(enc_then), TWIST_FRAME)
            ends = np.array([p_then + R_then @ local, p_now + R_now @ local])
            for i, cam in enumerate(rig.names):
                t = self.trackers.get((e, cam))
                if not isinstance(t, EdgeSegment) or t.window is None or (t.state is not None and t.state.lost):
                    continue
                then, now = rig.cams[i].project(ends)
                moved = now - then
                t.predict(t.window.centre + moved)
                self.far.move((e, cam), moved)
