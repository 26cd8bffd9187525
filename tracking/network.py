"""Feature networks (paper section 2.3): composite features computed from tracked ones.

Everything here is homogeneous: image points are 3-vectors (u, v, w) and lines 3-vectors scaled so
(a, b) has unit norm (p . l is then a signed distance in pixels for w = 1). A construction never
divides: two parallel lines meet in a point at infinity (w = 0), which is a perfectly good
vanishing point, and every composite says whether it is well conditioned and, if not, why.

A composite's state comes up from its children (up-links), through ``construct``, in the order the
spec lists them, after the basic features have tracked, so a composite may use composites.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from tracking.edges import EdgeState

# Lines closer than this to parallel (sine of the angle between them) meet too far away for their
# intersection to locate anything: it is reported as ill conditioned (still returned, homogeneous).
MIN_SINE = np.sin(np.radians(2.0))
MIN_SEPARATION_PX = 5.0


# The constructions below run for every node in every frame, on 3-vectors: they work in plain
# floats (numpy's per-call cost on a 3-vector is many times its arithmetic).


def _f3(p) -> list[float]:
    return p.tolist() if isinstance(p, np.ndarray) else [float(x) for x in p]


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors: the join of two points or the meet of two lines (np.cross is 20x slower here)."""
    a0, a1, a2 = _f3(a)
    b0, b1, b2 = _f3(b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def normalise_line(l: np.ndarray) -> np.ndarray:
    """A homogeneous line (or an array of them, ..., 3) scaled so that (a, b) has unit norm, keeping its
    orientation: p . l is then the signed distance in pixels from p to l."""
    if np.ndim(l) > 1:
        l = np.asarray(l, float)
        return l / np.linalg.norm(l[..., :2], axis=-1, keepdims=True)
    a, b, c = _f3(l)
    n = math.hypot(a, b)
    if n < 1e-12:
        raise ValueError("not a line: (a, b) is zero (the points coincide or both lie at infinity)")
    return np.array([a / n, b / n, c / n])


def normalise_point(p: np.ndarray) -> np.ndarray:
    """Unit-norm homogeneous point with w >= 0: finite points and points at infinity alike."""
    u, v, w = _f3(p)
    n = math.hypot(u, v, w)
    if w < 0:
        n = -n
    return np.array([u / n, v / n, w / n])


def finite(p: np.ndarray) -> np.ndarray | None:
    """Pixel coordinates of a homogeneous point, or None when it lies at (or near) infinity."""
    u, v, w = _f3(p)
    if abs(w) < 1e-9 * math.hypot(u, v):
        return None
    return np.array([u / w, v / w])


def hom(p: np.ndarray) -> np.ndarray:
    p = np.asarray(p, float)
    return p if p.shape == (3,) else np.array([p[0], p[1], 1.0])


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    return math.hypot(float(a[0] - b[0]), float(a[1] - b[1]))


class Value(NamedTuple):
    """The state of a node: a homogeneous point or line, and whether it can be trusted (a tuple: one
    is made for every node in every frame)."""

    kind: str  # "point" or "line"
    h: np.ndarray
    ok: bool = True
    reason: str = ""

    @property
    def uv(self) -> np.ndarray | None:
        return finite(self.h) if self.kind == "point" else None


# -- constructions ------------------------------------------------------------------------------------
def line_through(p: Value, q: Value) -> Value:
    a, b = hom(p.h), hom(q.h)
    pa, pb = finite(a), finite(b)
    if pa is not None and pb is not None and _distance(pa, pb) < MIN_SEPARATION_PX:
        return Value(
            "line",
            np.array([0.0, 0.0, 1.0]),
            False,
            f"the two points are {_distance(pa, pb):.1f} px apart: the line through them is undefined",
        )
    l = cross3(a, b)
    if math.hypot(l[0], l[1]) < 1e-12:
        return Value("line", np.array([0.0, 0.0, 1.0]), False, "the points coincide: no line through them")
    return Value("line", normalise_line(l), p.ok and q.ok, p.reason or q.reason)


def intersection(l1: Value, l2: Value) -> Value:
    x = cross3(l1.h, l2.h)
    sine = abs(float(x[2]))  # both lines have unit (a, b): the meet's w is the sine between them
    if math.hypot(*x.tolist()) < 1e-12:
        return Value("point", np.array([0.0, 0.0, 1.0]), False, "the two lines are the same line: no single point")
    x = normalise_point(x)
    if sine < MIN_SINE:
        return Value(
            "point",
            x,
            False,
            f"the lines are {np.degrees(np.arcsin(min(sine, 1.0))):.1f} degrees from parallel: "
            "they meet too far away to locate a point",
        )
    return Value("point", x, l1.ok and l2.ok, l1.reason or l2.reason)


def vanishing_point(lines: list[Value]) -> Value:
    """The point where two or more images of parallel world lines meet (least squares for > 2).

    Parallel image lines give a point at infinity (w = 0): the right answer, not an error. It is
    ill conditioned only when the lines do not agree on one point.
    """
    if len(lines) < 2:
        raise ValueError("a vanishing point needs at least two lines")
    ok = all(l.ok for l in lines)
    reason = next((l.reason for l in lines if l.reason), "")
    if len(lines) == 2:
        x = cross3(lines[0].h, lines[1].h)  # the null vector of two lines, without an SVD
        if math.hypot(*x.tolist()) < 1e-12:
            return Value("point", np.array([0.0, 0.0, 1.0]), False, "the two lines are the same line: no single point")
        return Value("point", normalise_point(x), ok, reason)
    L = np.array([l.h for l in lines])
    _, s, vt = np.linalg.svd(L)
    v = normalise_point(vt[-1])
    if s[-1] > 0.02 * s[-2]:
        return Value("point", v, False, f"the lines do not meet in one point (residual ratio {s[-1] / s[-2]:.3f})")
    return Value("point", v, ok, reason)


def line_towards(p: Value, v: Value) -> Value:
    """Line through a point and a (possibly infinite) vanishing point: the paper's slot line L."""
    l = cross3(hom(p.h), v.h)
    if math.hypot(l[0], l[1]) < 1e-12:
        return Value("line", np.array([0.0, 0.0, 1.0]), False, "the point is the vanishing point itself")
    pp, vv = finite(hom(p.h)), finite(v.h)
    if pp is not None and vv is not None and _distance(pp, vv) < MIN_SEPARATION_PX:
        return Value("line", normalise_line(l), False, "the point is too close to the vanishing point")
    return Value("line", normalise_line(l), p.ok and v.ok, p.reason or v.reason)


def midpoint(p: Value, q: Value) -> Value:
    a, b = finite(hom(p.h)), finite(hom(q.h))
    if a is None or b is None:
        return Value("point", np.array([0.0, 0.0, 1.0]), False, "a point at infinity has no midpoint")
    m = (a + b) / 2
    return Value("point", np.array([m[0], m[1], 1.0]), p.ok and q.ok, p.reason or q.reason)


def parallel_line(l1: Value, l2: Value, p: Value) -> Value:
    """Through p, parallel in the world to the world lines imaged as l1 and l2 (paper 3.3)."""
    v = vanishing_point([l1, l2])
    out = line_towards(p, v)
    return Value("line", out.h, out.ok and v.ok, v.reason or out.reason)


# -- the one evaluator ---------------------------------------------------------------------------------
# The paper's constructions by the names the spec and the session give them. The remote's loop, the
# local model's and the operator's session all evaluate a construction through ``construct``, so a
# construction checked at the pick is the one the loop computes every frame.
CONSTRUCT: dict[str, Callable[..., Value]] = {
    "line-through": line_through,
    "intersection": intersection,
    "vanishing-point": lambda a, b: vanishing_point([a, b]),
    "towards": line_towards,
    "midpoint": midpoint,
    "parallel-line": parallel_line,
}


def construct(kind: str, inputs: Sequence[Value]) -> Value:
    """The construction ``kind`` (a key of ``CONSTRUCT``) on its inputs' values in one image."""
    return CONSTRUCT[kind](*inputs)


class RigidGroup:
    """Points that move together in the image (a marker's corners, a plate's targets): the down-link.

    Their positions at initialisation are the reference. Each frame, the members that tracked give a
    least-squares affine map from the reference (a planar group's small motions between frames are
    affine to first order); members that did not are predicted through it, so their trackers can be
    re-seeded where the group says they are. Fewer than three seen members, or seen members in a
    line, predict nothing.
    """

    def __init__(self, reference: dict[str, np.ndarray]) -> None:
        if len(reference) < 3:
            raise ValueError("a rigid group needs at least three members")
        self.reference = {k: np.asarray(v, float) for k, v in reference.items()}
        self.residual_px = float("nan")  # the seen members' worst miss of the last fitted map
        self.affine: np.ndarray | None = None  # that map, (3, 2): [u v 1] @ affine

    def predict(self, seen: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], str]:
        """Positions of every member, the unseen ones predicted; and a reason when it cannot."""
        names = [k for k in seen if k in self.reference]
        if len(names) < 3:
            return {}, f"only {len(names)} members seen: at least three are needed to predict the rest"
        X = np.array([[*self.reference[k], 1.0] for k in names])
        Y = np.array([seen[k] for k in names])
        if np.linalg.matrix_rank(X, tol=1e-6 * np.abs(X).max()) < 3:
            return {}, "the members seen lie on one line: the group's motion across it is unknown"
        A, *_ = np.linalg.lstsq(X, Y, rcond=None)
        self.affine = A
        self.residual_px = float(np.max(np.linalg.norm(X @ A - Y, axis=1)))
        out = {k: np.asarray(seen[k], float) for k in names}
        for k, ref in self.reference.items():
            if k not in out:
                out[k] = np.array([*ref, 1.0]) @ A
        return out, ""


class EdgeAnchor:
    """Down-link from a corner built as the meet of two edges picked apart (XVision's composite
    predicting its children): the edge's window keeps its place along the edge.

    An edge tracker measures motion across the edge only; left alone, its window stays put in the
    image while the edge slides along itself, and runs off the end of the object. The corners know
    where the edge is on the object, so they put the window back after every measurement: at the same
    fraction of the way between its two corners when it has two (which holds as the object's image
    grows or shrinks), else at the same distance from its one corner.
    """

    def __init__(self, centre: np.ndarray, corner: np.ndarray, other: np.ndarray | None = None) -> None:
        centre, corner = np.asarray(centre, float), np.asarray(corner, float)
        arm = centre - corner
        self.distance = float(np.linalg.norm(arm))
        self.arm = arm / max(self.distance, 1e-12)  # from the corner along the edge, towards the window
        self.fraction: float | None = None
        if other is not None:
            span = np.asarray(other, float) - corner
            self.fraction = float(arm @ span / (span @ span))

    def place(self, direction: np.ndarray, corner: np.ndarray, other: np.ndarray | None = None) -> np.ndarray:
        """Where the window goes now: ``direction`` is the edge's (it has no sign; the arm's is kept)."""
        corner = np.asarray(corner, float)
        if self.fraction is not None and other is not None:
            return corner + self.fraction * (np.asarray(other, float) - corner)
        d = np.asarray(direction, float)
        d = d / np.linalg.norm(d)
        self.arm = d if d @ self.arm >= 0 else -d
        return corner + self.distance * self.arm


def same_edge(a: EdgeState, b: EdgeState, off_px: float = 1.0, turn_deg: float = 3.0) -> bool:
    """Whether edge state ``b`` (a far window's) is on ``a``'s edge: within ``off_px`` of its line and
    ``turn_deg`` of its direction."""
    off = abs(float(a.line @ [*b.point, 1.0]))
    return off <= off_px and abs(math.sin(b.angle - a.angle)) <= math.sin(math.radians(turn_deg))


class FarWindow:
    """A second window on a hand edge that a corner is built on, or on a scene edge a fixed rig sees
    (XVision's composite line from two basic edges on one contour): the line through both windows'
    points on the edge.

    One window measures the edge's place across itself to a few hundredths of a pixel but its angle
    only to a few tenths of a degree (20 rows), and a corner is where the edge's line meets another:
    40-70 px along the edge from where it was clicked, it sits 0.3-0.5 px off (the floppy's S, at
    the far end of the disk's leading edge from its click and half a side from the other edge's).
    A second window near that corner gives the line from two places far apart, and the corner from
    a few pixels away.

    On a hand edge it stands clear of the corner by half its length and a gap, towards the clicked
    window, and is kept there by its own ``EdgeAnchor``; a scene edge's stays where it was put.
    """

    GAP_PX = 6.0
    # It is put on the line its edge's first window measured (and moved with the hand by the down-links),
    # so it searches only what they do not predict: the default 10 px reached the floppy's back lip 8 px
    # below the disk's leading edge in one image and refused the window as ambiguous there.
    SEARCH_PX = 4

    def __init__(self, segment, anchor: EdgeAnchor | None) -> None:
        self.segment = segment  # tracking.edges.EdgeSegment
        self.anchor = anchor  # None for a scene edge that a fixed rig sees standing still

    @classmethod
    def place(cls, centre: np.ndarray, corners: list[np.ndarray], length: float) -> np.ndarray | None:
        """Where the far window goes: beside the corner farthest from the clicked window's ``centre``,
        towards it; None when the two windows would not stand a window's length apart (the corner is
        near the click already)."""
        centre = np.asarray(centre, float)
        far = max((np.asarray(c, float) for c in corners), key=lambda c: float(np.linalg.norm(c - centre)))
        span = float(np.linalg.norm(centre - far))
        clear = length / 2 + cls.GAP_PX
        if span - clear < length:
            return None
        return far + clear * (centre - far) / span

    @staticmethod
    def line(near_point: np.ndarray, far_point: np.ndarray, like: np.ndarray) -> np.ndarray:
        """The line through the two windows' points, signed as ``like`` (the clicked window's line:
        the task's error keeps its sign)."""
        p, q = _f3(near_point), _f3(far_point)
        l = normalise_line(np.array([p[1] - q[1], q[0] - p[0], p[0] * q[1] - p[1] * q[0]]))
        return l if l[0] * like[0] + l[1] * like[1] >= 0 else -l
