"""The features an operation spec names: basic ones, found in the images by a tracker, and the
constructions on them (paper section 2.2), with what each takes and gives. Data only."""

from __future__ import annotations

from dataclasses import dataclass


class _Picked:
    """A feature picked at image positions, one entry (camera, u, v, ...) per camera."""

    at: tuple[tuple, ...]

    def click(self, camera: str) -> tuple[float, ...] | None:
        """The pick in ``camera`` without the camera's name: (u, v, ...), or None if it has none."""
        for c, *rest in self.at:
            if c == camera:
                return tuple(rest)
        return None


@dataclass(frozen=True)
class TargetPoint:
    name: str
    target_id: int


@dataclass(frozen=True)
class PatternPoint(_Picked):
    """A textured spot clicked at (u, v) in each camera of the rig, on the spec's frame.

    It has no identity to search for, so the remote must find it on that very frame and follow it
    forward to the present (catch-up) before it can servo on it.
    """

    name: str
    at: tuple[tuple[str, float, float], ...]  # (camera, u, v)


@dataclass(frozen=True)
class FixedPoint(_Picked):
    """A point fixed at (u, v) in each camera of the rig: nothing is tracked, it stays put.

    On a rig the hand carries, that is a point of the hand: where the grasp point appears, or where
    a scene point must appear when the hand is at its goal (taught by putting the hand there once).
    On a fixed rig it is a point of the scene picked in both images, in free space if need be.
    """

    name: str
    at: tuple[tuple[str, float, float], ...]  # (camera, u, v)


@dataclass(frozen=True)
class EdgeLine(_Picked):
    """A contrast edge picked in the approach's camera by a drag along it: at (u, v), running at
    ``angle_deg`` in the image. Tracked as an edge segment, its state is the image line; the
    approach's goal gives the line (a, b, c), a u + b v + c = 0 in pixels, that it must lie on when
    the hand is there (the ORU's markings, the paper's fig. 5)."""

    name: str
    at: tuple[tuple[str, float, float, float], ...]  # (camera, u, v, angle_deg)
    # the tracker's search across the edge, px (None: its default): narrower for a scene edge with a
    # second edge close beside it; a fixed rig never sees a scene edge move
    search_px: int | None = None


@dataclass(frozen=True)
class CornerPoint(_Picked):
    """Where two contrast edges meet, clicked at (u, v) in each camera of the rig on the spec's frame:
    tracked as a corner (its two edges and their intersection), found on that frame and followed to
    the present like a pattern point."""

    name: str
    at: tuple[tuple[str, float, float], ...]  # (camera, u, v)
    # (camera, arm_deg, arm_deg, length_px, search_px, gap_px): in a camera where the pick said which two
    # edges meet there (a vertex with a third edge, an arm beside a parallel edge), their directions away
    # from the vertex and their windows; a camera not named here finds the corner's own two arms
    arms: tuple[tuple[str, float, float, int, int, float], ...] = ()

    def arms_in(self, camera: str) -> tuple[float, float, int, int, float] | None:
        for c, *rest in self.arms:
            if c == camera:
                return tuple(rest)
        return None


@dataclass(frozen=True)
class LineThrough:
    name: str
    a: str
    b: str


@dataclass(frozen=True)
class Meet:
    name: str
    a: str
    b: str


@dataclass(frozen=True)
class Vanishing:
    """The vanishing point of two image lines of parallel world lines (possibly at infinity)."""

    name: str
    a: str
    b: str


@dataclass(frozen=True)
class Towards:
    """The line through the point ``a`` and the (vanishing) point ``b``: with b the vanishing point of
    two parallel world lines, the line through a parallel to them in the world (the floppy's L)."""

    name: str
    a: str
    b: str


@dataclass(frozen=True)
class StandOff:
    """The point on the line ``a`` a height ``height_m`` up from its point ``b`` (the floppy's stand-off).

    It lies exactly on the line in both images, and its two images are of one point in space: the second
    is where the first's epipolar line (F from the targets both cameras see) crosses the line. Only its
    height comes from the believed calibration, so the height is as good as that (a tenth off at the
    default errors) while the task stays exactly on the line: a servo onto it is as calibration-free as
    one onto the line itself."""

    name: str
    a: str
    b: str
    height_m: float = 0.006


@dataclass(frozen=True)
class Midpoint:
    """The image midpoint of two points. Not projectively invariant: under perspective the image
    midpoint is not the image of the 3-D midpoint, so a task on it cannot be verified precisely by a
    weakly calibrated rig (Hespanha, Dodds, Hager, Morse 1999); the executor warns."""

    name: str
    a: str
    b: str


Feature = (
    TargetPoint
    | PatternPoint
    | CornerPoint
    | FixedPoint
    | EdgeLine
    | LineThrough
    | Meet
    | Vanishing
    | Towards
    | StandOff
    | Midpoint
)
BASIC = (TargetPoint, PatternPoint, CornerPoint, FixedPoint, EdgeLine)
CONSTRUCTIONS = (LineThrough, Meet, Vanishing, Towards, StandOff, Midpoint)
# each construction by the name the session and ``tracking.network.construct`` give it
CONSTRUCTION_NAMES: dict[type, str] = {
    LineThrough: "line-through",
    Meet: "intersection",
    Vanishing: "vanishing-point",
    Towards: "towards",
    StandOff: "stand-off",
    Midpoint: "midpoint",
}
# what each construction takes and gives: (kind of a, kind of b) -> kind
CONSTRUCTION_KINDS: dict[type, tuple[tuple[str, str], str]] = {
    LineThrough: (("point", "point"), "line"),
    Meet: (("line", "line"), "point"),
    Vanishing: (("line", "line"), "point"),
    Towards: (("point", "point"), "line"),
    StandOff: (("line", "point"), "point"),
    Midpoint: (("point", "point"), "point"),
}
# what a projective change of view preserves
PROJECTIVE = (
    TargetPoint,
    PatternPoint,
    CornerPoint,
    FixedPoint,
    EdgeLine,
    LineThrough,
    Meet,
    Vanishing,
    Towards,
    StandOff,
)
_FEATURE_TYPES = {c.__name__: c for c in (*BASIC, *CONSTRUCTIONS)}
# picked on an image: found on the spec's frame and followed to the present before the servo starts
TRACKED_FROM_FRAME = (PatternPoint, CornerPoint, EdgeLine)


def feature_kind(f: Feature) -> str:
    """Whether a feature's image state is a point or a line."""
    if isinstance(f, EdgeLine):
        return "line"
    if isinstance(f, CONSTRUCTIONS):
        return CONSTRUCTION_KINDS[type(f)][1]
    return "point"


def basics_under(name: str, by_name: dict[str, Feature]) -> set[str]:
    """The basic features a feature is built on (itself, when it is one)."""
    f = by_name.get(name)
    if f is None:
        return set()
    if isinstance(f, CONSTRUCTIONS):
        return basics_under(f.a, by_name) | basics_under(f.b, by_name)
    return {name}
