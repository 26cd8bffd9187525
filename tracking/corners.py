"""Corners: two edge segments and their intersection, the simplest feature network.

The corner is a composite: its state comes up from its two edges (the intersection of their lines),
and it re-seeds them (down-link) so their windows slide along the edges with it, each starting a
few pixels from the vertex where the other edge would disturb the mask.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from tracking.edges import EdgeGeometry, EdgeSegment, EdgeState, track_edges
from tracking.feature import Verdict
from tracking.network import FarWindow, cross3, same_edge
from tracking.window import to_grey


@dataclass(frozen=True)
class CornerState:
    point: np.ndarray  # (2,) px
    arms: tuple[float, float]  # directions of the two edges away from the corner, radians
    quality: float  # the worse of the two edges' row agreement
    lost: bool = False
    reason: str = ""

    @property
    def opening_deg(self) -> float:
        d = abs(np.angle(np.exp(1j * (self.arms[1] - self.arms[0]))))
        return float(np.degrees(d))


def intersect(l1: np.ndarray, l2: np.ndarray) -> np.ndarray:
    """Homogeneous intersection of two homogeneous lines (never divides; at infinity for parallels)."""
    return cross3(l1, l2)


def _towards(angle: float, previous: float) -> float:
    """An edge's direction (defined up to a half turn) as the arm that points like the previous one."""
    if math.cos(angle - previous) < 0:
        angle += math.pi
    return math.atan2(math.sin(angle), math.cos(angle))


# How far an arm's edge may run from the direction the vertex's gradients voted for: the vote blurs over
# the arm's short length (14 px), and a neighbouring edge leans it by up to 12 degrees on the drive's slot.
ARM_TURN_DEG = 15.0
# A far arm (``far_arms``): a second window this far out along an arm (searching FarWindow.SEARCH_PX:
# it is put on the arm's line). An arm's one 14-row window gets its angle to a few tenths of a degree,
# and the corner, 11 px from its centre, sat -0.10 to +0.21 px across the floppy slot's lip from its
# true image (the drive's slot ends, five seeds, both cameras); through two windows 29 px apart on
# the lip, +0.02 to +0.07, the same in every image.
FAR_ARM_PX = 40.0
# The arms' windows (length, search across, gap from the vertex, px): the first is a corner's own; the
# others are tried in turn where a vertex's own are refused (``arm_pairs``): a narrower search keeps a
# parallel edge 4-6 px beside an arm (a bevel, a slot's lip) out of reach; a wider gap keeps the other arm
# out of a window's first rows where the corner response sits pixels inside the vertex (a wide opening);
# a shorter window fits an arm that ends, or goes behind something, before 18 px from the vertex.
ARM_WINDOWS = ((14, 6, 4), (14, 3, 4), (14, 6, 8), (14, 3, 8), (8, 6, 4), (8, 3, 4))
ARM_MASK_PX = 5
# the weakest corner response a pair of arms is looked for at, against the strongest within reach: a
# vertex of faces of near grey levels beside a target's strong corners
ARM_PAIR_QUALITY = 0.02


class Corner:
    """Where two contrast edges meet: found near a click, tracked through its two edges."""

    def __init__(
        self,
        geometry: EdgeGeometry | None = None,
        gap_px: float = 4.0,
        click_radius_px: float = 12.0,
        min_opening_deg: float = 20.0,
        vertex_tol_px: float = 1.0,
        name: str = "corner",
        far_arms: bool = False,
    ) -> None:
        self.vertex_tol = vertex_tol_px
        # Short, narrow windows: a corner's arms are often short, and the arm direction is known well
        # enough at the click that a wide search would only find the vertex's third edge.
        self.geometry = geometry or EdgeGeometry(*ARM_WINDOWS[0][:2], mask=ARM_MASK_PX)
        self.gap = gap_px
        self.radius = click_radius_px
        self.min_opening = min_opening_deg
        self.name = name
        self.edges: tuple[EdgeSegment, EdgeSegment] | None = None
        self.arms: list[float] = [0.0, 0.0]
        # A vertex's third edge, when it runs through the same point: it joins the corner's fit (the
        # point nearest all three lines), which steadies a corner whose two arms meet at a narrow or
        # a wide angle. Losing it later costs nothing but that help.
        self.third: EdgeSegment | None = None
        self.third_arm = 0.0
        # ``far_arms``: each arm that runs on long enough gets a second window FAR_ARM_PX out along it,
        # and the arm's line goes through both (XVision's composite line from two basic edges). For a
        # corner that stands still in the images (a scene corner of a fixed rig); on a moving one the
        # far window would have to be predicted as well as the near.
        self.far_arms = far_arms
        self.far: list[EdgeSegment | None] = [None, None]
        self.state: CornerState | None = None
        self._given: tuple[float, float] | None = None  # the arms the operator chose, if they chose

    # -- initialisation -------------------------------------------------------------------------------
    def initialise(self, image: np.ndarray, click: np.ndarray, arms: tuple[float, float] | None = None) -> Verdict:
        """Lock onto the corner nearest ``click``: its two strongest arms (and a third edge through the
        vertex), or with ``arms`` (two directions away from the vertex, radians) those two edges only,
        as the operator chose them where the vertex has more (``tracking.corners.arm_pairs``)."""
        grey = to_grey(image)
        self.far = [None, None]
        click = np.asarray(click, float)
        # with arms given, a weak response will do: those arms were found there (``arm_pairs``)
        candidate = self._snap(grey, click, 0.1 if arms is None else ARM_PAIR_QUALITY)
        if candidate is None:
            return Verdict.reject(f"{self.name}: no corner within {self.radius:.0f} px of the click")
        self._given = None if arms is None else (float(arms[0]), float(arms[1]))
        found = self._settle(grey, candidate)
        if isinstance(found, Verdict) and np.linalg.norm(candidate - click) >= 1.0:
            # The Harris point is whole-pixel and a little inside the corner; on an aliased image one
            # pixel can put an arm's window past a short arm's end (the floppy slot's 15 px end, whose
            # window then meets the front face's edge). A click the session has already snapped sits
            # on the corner itself: look from there before refusing.
            again = self._settle(grey, click)
            found = again if not isinstance(again, Verdict) else found
        if isinstance(found, Verdict):
            return found
        state = found
        miss = float(np.linalg.norm(state.point - click))
        if miss > self.radius:
            return Verdict.reject(f"{self.name}: the edges found meet {miss:.0f} px from the click, not at it")
        self._reseed(state)
        state = self._compose(track_edges(grey, self.segments))  # re-measure from the seeded windows
        if state.lost:
            return Verdict.reject(state.reason)
        self.state = state
        self.far = [self._far_arm(grey, k) for k in range(2)] if self.far_arms else [None, None]
        self._reseed(state)
        return Verdict.accept()

    def _settle(self, grey: np.ndarray, candidate: np.ndarray) -> CornerState | Verdict:
        """The corner's arms locked from ``candidate``: Harris points sit a little inside obtuse corners,
        so the arms are found, intersected, and looked for again from the intersection until it stands
        still."""
        for _ in range(3):
            found = self._lock_arms(grey, candidate)
            if isinstance(found, Verdict):
                return found
            moved = float(np.linalg.norm(found.point - candidate))
            candidate = found.point
            if self._given is not None:  # looked for again along the arms as they were found
                self._given = found.arms
            if moved < 0.5:
                return found
        return Verdict.reject(f"{self.name}: the edges near the click do not settle on one corner")

    def _far_arm(self, grey: np.ndarray, k: int) -> EdgeSegment | None:
        """A second window on arm ``k``, FAR_ARM_PX from the vertex, if the arm's edge runs on that far:
        the same polarity, within a pixel of the arm's line and 3 degrees of its direction."""
        arm, theta = self.edges[k], self.arms[k]
        g = self.geometry
        far = EdgeSegment(EdgeGeometry(g.length, FarWindow.SEARCH_PX, g.mask), name=f"{self.name} edge {k + 1} (far)")
        at = self.state.point + FAR_ARM_PX * np.array([np.cos(theta), np.sin(theta)])
        if not far.initialise(grey, at, theta) or far.polarity != arm.polarity:
            return None
        return far if same_edge(arm.state, far.state) else None

    def _lock_arms(self, grey: np.ndarray, candidate: np.ndarray) -> CornerState | Verdict:
        arms = self._given if self._given is not None else self.arm_directions(grey, candidate)
        if arms is None:
            return Verdict.reject(
                f"{self.name}: fewer than two edges with contrast meet near the click: pick a corner of the object"
            )
        edges = []
        for k, theta in enumerate(arms):
            e = EdgeSegment(self.geometry, name=f"{self.name} edge {k + 1}", max_turn_deg=ARM_TURN_DEG)
            d = np.array([np.cos(theta), np.sin(theta)])
            v = e.initialise(grey, candidate + (self.gap + self.geometry.length / 2) * d, theta)
            if not v and k < 2:
                return Verdict.reject(v.reason)
            if v:
                edges.append(e)
        self.edges = (edges[0], edges[1])
        self.third = None
        self.arms = [self._arm_of(e.state, candidate) for e in edges[:2]]
        state = self._compose([e.state for e in edges[:2]])
        if state.lost:
            return Verdict.reject(state.reason)
        # A vertex's third edge must run through the same point; if it does not, two different
        # corners (or an edge passing behind one) are too close together to tell apart.
        for e in edges[2:]:
            for other in edges[:2]:
                x = intersect(e.state.line, other.state.line)
                if abs(x[2]) > 1e-9 and np.linalg.norm(x[:2] / x[2] - state.point) > self.vertex_tol:
                    return Verdict.reject(
                        f"{self.name}: ambiguous: the edges meeting near the click do not meet in one point "
                        f"({np.linalg.norm(x[:2] / x[2] - state.point):.1f} px apart): pick a corner standing alone",
                        ambiguous=True,
                    )
        if len(edges) > 2:
            self.third = edges[2]
            self.third_arm = self._arm_of(edges[2].state, state.point)
            state = self._compose([e.state for e in self.segments])
        return state

    def _snap(self, grey: np.ndarray, click: np.ndarray, quality: float = 0.1) -> np.ndarray | None:
        near = self.responses(grey, click, quality)
        return near[0] if len(near) else None

    def responses(self, grey: np.ndarray, click: np.ndarray, quality: float = 0.1) -> np.ndarray:
        """The corner responses (Shi-Tomasi, at least ``quality`` of the strongest around) within the click
        radius, nearest the click first, (n, 2)."""
        r = int(np.ceil(self.radius)) + 4
        x0, y0 = int(np.rint(click[0])) - r, int(np.rint(click[1])) - r
        h, w = grey.shape
        if x0 < 0 or y0 < 0 or x0 + 2 * r + 1 > w or y0 + 2 * r + 1 > h:
            return np.empty((0, 2))
        patch = grey[y0 : y0 + 2 * r + 1, x0 : x0 + 2 * r + 1]
        pts = cv2.goodFeaturesToTrack(patch, maxCorners=8, qualityLevel=quality, minDistance=2.5, blockSize=5)
        if pts is None:
            return np.empty((0, 2))
        pts = pts.reshape(-1, 2) + np.array([x0, y0])
        dist = np.linalg.norm(pts - click, axis=1)
        return pts[np.argsort(dist)][np.sort(dist) <= self.radius]

    def arm_directions(self, grey: np.ndarray, centre: np.ndarray, count: int = 3) -> tuple[float, ...] | None:
        """Directions of the (up to ``count``) strongest edges radiating from a corner, strongest first.

        Every pixel of an annulus around the corner votes for its own direction from the corner with
        the part of its gradient perpendicular to that direction: pixels on an edge that runs out of
        the corner vote strongly for the edge's direction, everything else weakly.
        """
        r = int(self.gap + self.geometry.length)
        cx, cy = int(np.rint(centre[0])), int(np.rint(centre[1]))
        h, w = grey.shape
        if cx - r - 1 < 0 or cy - r - 1 < 0 or cx + r + 2 > w or cy + r + 2 > h:
            return None
        patch = grey[cy - r - 1 : cy + r + 2, cx - r - 1 : cx + r + 2]
        gx = cv2.Sobel(patch, cv2.CV_32F, 1, 0, ksize=3)[1:-1, 1:-1] / 8
        gy = cv2.Sobel(patch, cv2.CV_32F, 0, 1, ksize=3)[1:-1, 1:-1] / 8
        yy, xx = np.mgrid[-r : r + 1, -r : r + 1].astype(float)
        xx += cx - centre[0]
        yy += cy - centre[1]
        rho = np.hypot(xx, yy)
        ring = (rho >= self.gap) & (rho <= r)
        phi = np.arctan2(yy, xx)[ring]
        across = np.abs(gx[ring] * np.sin(phi) - gy[ring] * np.cos(phi))  # gradient across the ray
        along = np.abs(gx[ring] * np.cos(phi) + gy[ring] * np.sin(phi))
        vote = across * (across / (across + along + 1e-6)) ** 4
        bins = 180
        hist = np.bincount(((phi + np.pi) / (2 * np.pi) * bins).astype(int) % bins, vote, bins)
        k = np.exp(-0.5 * (np.arange(-4, 5) / 1.5) ** 2)
        hist = np.convolve(np.concatenate([hist[-4:], hist, hist[:4]]), k / k.sum(), mode="valid")  # circular
        peaks = [i for i in range(bins) if hist[i] >= hist[i - 1] and hist[i] > hist[(i + 1) % bins]]
        peaks.sort(key=lambda i: -hist[i])
        # an edge worth the name: about 6 grey levels of contrast over the arm's length
        peaks = [i for i in peaks if hist[i] >= 0.5 * 6.0 * self.geometry.length]
        if len(peaks) < 2:
            return None
        angle = (np.arange(bins) + 0.5) / bins * 2 * np.pi - np.pi
        chosen = [peaks[0]]
        for i in peaks[1:]:
            if all(np.degrees(abs(np.angle(np.exp(1j * (angle[i] - angle[j]))))) >= self.min_opening for j in chosen):
                chosen.append(i)
            if len(chosen) == count:
                break
        if len(chosen) < 2:
            return None
        return tuple(float(angle[i]) for i in chosen)

    @staticmethod
    def _arm_of(state: EdgeState, corner: np.ndarray) -> float:
        d = state.direction
        if (state.point - corner) @ d < 0:
            d = -d
        return float(np.arctan2(d[1], d[0]))

    @property
    def segments(self) -> list[EdgeSegment]:
        """The edges that meet at the corner: its two arms, and the vertex's third edge if it has one."""
        if self.edges is None:
            return []
        return [*self.edges, *([self.third] if self.third is not None else [])]

    def windows(self) -> list[EdgeSegment]:
        """Every edge window the corner tracks: its edges', and its far arms' (``far_arms``)."""
        return [*self.segments, *(f for f in self.far if f is not None)]

    # -- up-link and down-link ------------------------------------------------------------------------
    def _compose(self, states: list[EdgeState]) -> CornerState:
        # Plain floats throughout: this runs for every corner in every frame, on 3-vectors.
        lost = [s for s in states[:2] if s.lost]
        if lost:
            return CornerState(np.full(2, np.nan), tuple(self.arms), 0.0, True, lost[0].reason)
        (a0, b0, c0), (a1, b1, c1) = states[0].line.tolist(), states[1].line.tolist()
        w = a0 * b1 - a1 * b0
        x = [b0 * c1 - b1 * c0, c0 * a1 - c1 * a0, w]  # the meet of the two arms
        if len(states) > 2:
            if states[2].lost:
                self.third = None
            elif abs(w) > 1e-12:
                x = self._nearest_all(states, x[0] / w, x[1] / w)
        arms = [_towards(s.angle, prev) for s, prev in zip(states[:2], self.arms, strict=True)]
        quality = min(states[0].quality, states[1].quality)
        if abs(math.sin(arms[1] - arms[0])) < math.sin(math.radians(self.min_opening)):
            return CornerState(
                np.full(2, np.nan),
                (arms[0], arms[1]),
                quality,
                True,
                f"{self.name}: its edges are within {self.min_opening:.0f} degrees of parallel: "
                "the corner is ill-defined",
            )
        self.arms = arms
        return CornerState(np.array([x[0] / x[2], x[1] / x[2]]), (arms[0], arms[1]), quality)

    def _nearest_all(self, states: list[EdgeState], u: float, v: float) -> list[float]:
        """The point nearest all the lines (least squares), homogeneous; the two arms' meet if the
        third line no longer runs through it (a different edge has come into its window)."""
        lines = []
        for st in states:
            a, b, c = st.line.tolist()
            n = math.hypot(a, b)
            lines.append((a / n, b / n, c / n))
        a, b, c = lines[2]
        if abs(a * u + b * v + c) > self.vertex_tol:
            self.third = None
            return [u, v, 1.0]
        # normal equations of sum (a u + b v + c)^2, solved by hand (2 x 2)
        saa = sum(l[0] * l[0] for l in lines)
        sab = sum(l[0] * l[1] for l in lines)
        sbb = sum(l[1] * l[1] for l in lines)
        sac = sum(l[0] * l[2] for l in lines)
        sbc = sum(l[1] * l[2] for l in lines)
        det = saa * sbb - sab * sab
        self.third_arm = _towards(states[2].angle, self.third_arm)
        return [(-sac * sbb + sbc * sab) / det, (-sbc * saa + sac * sab) / det, 1.0]

    def _reseed(self, state: CornerState) -> None:
        arms = [*state.arms, *([self.third_arm] if self.third is not None else [])]
        r = self.gap + self.geometry.length / 2
        u, v = state.point.tolist()
        for e, theta in zip(self.segments, arms, strict=True):
            e.predict(np.array([u + r * math.cos(theta), v + r * math.sin(theta)]))
        for far, theta in zip(self.far, state.arms, strict=True):
            if far is not None:
                far.predict(np.array([u + FAR_ARM_PX * math.cos(theta), v + FAR_ARM_PX * math.sin(theta)]))

    def _through_far_arms(self, states: list[EdgeState]) -> list[EdgeState]:
        """Each arm with a far window as the line through both windows' points; a far window lost,
        or off its arm's line (something passed in front of it), is dropped and the arm goes on alone."""
        out = list(states)
        for k, far in enumerate(self.far):
            if far is None or states[k].lost:
                continue
            if far.state.lost or not same_edge(states[k], far.state, turn_deg=5.0):
                self.far[k] = None
                continue
            near = states[k]
            d = far.state.point - near.point
            line = FarWindow.line(near.point, far.state.point, near.line)
            out[k] = near._replace(line=line, angle=math.atan2(d[1], d[0]))
        return out

    # -- tracking -------------------------------------------------------------------------------------
    def footprint(self) -> np.ndarray | None:
        """(u0, v0, u1, v1): the box around its edges' windows, what its next track reads."""
        if self.edges is None:
            return None
        boxes = np.array([e.window.bounds() for e in self.windows()])
        return np.r_[boxes[:, :2].min(0), boxes[:, 2:].max(0)]

    def track(self, image: np.ndarray) -> CornerState:
        if self.edges is None:
            raise RuntimeError(f"{self.name} is not initialised")
        if self.state is not None and self.state.lost:
            return self.state
        track_edges(to_grey(image), self.windows())
        return self.edges_tracked()

    def edges_tracked(self) -> CornerState:
        """Up-link then down-link, once the edges have tracked (alone, or batched with a network's)."""
        if self.state is not None and self.state.lost:
            return self.state
        self.state = self._compose(self._through_far_arms([e.state for e in self.segments]))
        if not self.state.lost:
            self._reseed(self.state)
        return self.state


def arm_pairs(
    image: np.ndarray, click: np.ndarray, radius_px: float = 12.0, name: str = "corner", responses: int = 3
) -> list[Corner]:
    """Every corner a click fits as a pair of its vertex's arms, nearest the click first: at each corner
    response within reach (up to ``responses``), each pair of its up to four arm directions that opens between
    20 and 160 degrees, locked by a ``Corner`` given those arms, with the first of ARM_WINDOWS that locks
    any. A vertex with a third edge gives its three pairs (all on one point), two vertices close together
    give each its own; the same corner found twice (within 1.5 px, arms within 10 degrees) is kept once."""
    grey = to_grey(image)
    click = np.asarray(click, float)
    near = Corner(click_radius_px=radius_px).responses(grey, click, ARM_PAIR_QUALITY)[:responses]
    voted: dict[tuple[int, float], tuple[float, ...]] = {}  # the vote depends on the ring's reach only
    for length, search, gap in ARM_WINDOWS:
        geometry = EdgeGeometry(length=length, search=search, mask=ARM_MASK_PX)
        probe = Corner(geometry, gap_px=gap, click_radius_px=radius_px)
        found: list[Corner] = []
        for k, at in enumerate(near):
            key = (k, gap + length)
            if key not in voted:
                voted[key] = probe.arm_directions(grey, at, count=4) or ()
            dirs = voted[key]
            for i, a in enumerate(dirs):
                for b in dirs[i + 1 :]:
                    opening = float(np.degrees(abs(np.angle(np.exp(1j * (b - a))))))
                    if not probe.min_opening <= opening <= 180.0 - probe.min_opening:
                        continue
                    c = Corner(geometry, gap_px=gap, click_radius_px=radius_px, name=name)
                    if c.initialise(grey, at, arms=(a, b)) and np.linalg.norm(c.state.point - click) <= radius_px:
                        found.append(c)
        kept: list[Corner] = []
        for c in sorted(found, key=lambda c: float(np.linalg.norm(c.state.point - click))):
            if not any(_same_corner(c.state, k.state) for k in kept):
                kept.append(c)
        if kept:
            return kept
    return []


def _same_corner(a: CornerState, b: CornerState) -> bool:
    return float(np.linalg.norm(a.point - b.point)) <= 1.5 and _matched(a.arms, b.arms)


def _matched(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether the arms of two corners run the same ways (in either order), within 10 degrees."""

    def d(x: float, y: float) -> float:
        return float(np.degrees(abs(np.angle(np.exp(1j * (x - y))))))

    return max(d(a[0], b[0]), d(a[1], b[1])) <= 10.0 or max(d(a[0], b[1]), d(a[1], b[0])) <= 10.0
