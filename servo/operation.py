"""The operation spec: what crosses the link when the operator dispatches a servo operation.

Data only. Features are named; a feature is a target's centre (found by its identity in both
images), a pattern point (a textured spot the operator clicked in each image, on the frame the spec
names), a corner (two contrast edges meeting, clicked in each image), an edge (a contrast edge picked
in each image, whose state is its image line), a fixed point (given coordinates in each image, never
tracked), or an image construction on named features: the line through two points, the point where two
lines meet, the vanishing point of lines parallel in the world, the line through a point towards a
vanishing point (the parallel-line construction when the vanishing point is of two edges), a midpoint.
The spec names which features are the manipulator's and which are the goal's; the roles decide the
task encoding (paper section 2.1.1).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from typing import Any, Literal

from servo.features import (  # noqa: F401  (the spec's features, named with it where a caller takes both)
    _FEATURE_TYPES,
    BASIC,
    CONSTRUCTION_KINDS,
    CONSTRUCTION_NAMES,
    CONSTRUCTIONS,
    PROJECTIVE,
    TRACKED_FROM_FRAME,
    CornerPoint,
    EdgeLine,
    Feature,
    FixedPoint,
    LineThrough,
    Meet,
    Midpoint,
    PatternPoint,
    StandOff,
    TargetPoint,
    Towards,
    Vanishing,
    basics_under,
    feature_kind,
)
from servo.grasp import GraspPlan
from servo.guarded import InsertionPlan
from servo.outline import Face

OperationKind = Literal["positioning", "alignment", "insertion", "approach", "guarded-insertion", "grasp"]

# Which goal features each kind needs, after the manipulator's points.
ROLES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "positioning": (("P",), ("Q",)),  # P onto the point Q
    "alignment": (("P", "R"), ("L",)),  # P and R on the line L; the rest to the operator
    "insertion": (("P", "R", "S"), ("L", "M")),  # eq. (4): P, R on L, S on M
    # eye-in-hand (paper fig. 5): targets seen by a hand camera brought onto their goal image
    # positions; its features are those that have a goal (in extra["goal"]), no roles
    "approach": ((), ()),
    # after an insertion left the held object at the mouth: along the axis L into the slot between its
    # ends Q (on L) and Q2, under position and force control (servo.guarded); the hand has no features
    "guarded-insertion": ((), ("L", "Q", "Q2")),
    # the ORU grasp (paper fig. 5, servo.grasp): one palm camera; the fingertips' horizon H and the gap's
    # edge P on it (the hand's, standing still in the image), onto the marking l1 (L) and the point P1 (Q)
    "grasp": (("H", "P"), ("L", "Q")),
}
# the kinds whose edges are clicked in the rig's first camera only, on the image the arm rests in
ONE_CAMERA = ("approach", "grasp")


def goal_on_hand(role: str, name: str, body: str) -> str:
    """Why a goal on a body that moves with the hand is refused (the session's word and the remote's)."""
    return (
        f"the goal {role} ({name}) is on the {body}, which moves with the hand: "
        "the hand can never move relative to it - pick the goal on the scene"
    )


def hand_features(spec: OperationSpec) -> set[str]:
    """Names of the features that move with the manipulator: its points, or the points its lines run through."""
    robot, goal = ROLES[spec.kind]
    by_name = {f.name: f for f in spec.features}
    if spec.hand == "lines":
        return {x for r in goal if r in ("L", "M") for x in (by_name[spec.roles[r]].a, by_name[spec.roles[r]].b)}
    return {x for r in robot for x in basics_under(spec.roles[r], by_name)}


@dataclass(frozen=True)
class OperationSpec:
    kind: OperationKind
    features: tuple[Feature, ...]
    roles: dict[str, str]  # role (P, R, S, Q, L, M) -> feature name
    rig: tuple[str, str] = ("ext_left", "ext_right")
    tolerance_px: float = 0.3
    settle_cycles: int = 10
    # converged only when the mean error over the settle window is under this too (jittery features)
    settle_mean_px: float | None = None
    timeout_s: float = 40.0
    operator_twist: tuple[float, ...] | None = None  # shared control: a twist for the free DOF
    # shared control, steered: the operator drags the free DOF so P heads for this point feature
    operator_toward: str | None = None
    frame_id: int | None = None  # the frame the features were picked on (for catch-up)
    extra: dict = field(default_factory=dict)
    # Which side the manipulator holds: "points" (P, R, S on the hand, the lines in the scene: the
    # paper's assignment) or "lines" (L, M through the hand's points, P, R, S in the scene).
    hand: Literal["points", "lines"] = "points"

    def problems(self, carried: Mapping[int, str] | None = None) -> list[str]:
        """Everything wrong with the spec itself, as sentences (empty when it is well formed).
        ``carried``: the targets the hand carries, by body (``Site.carried_targets``)."""
        out = []
        if self.kind not in ROLES:
            return [f"unknown operation kind {self.kind!r}; known: {', '.join(ROLES)}"]
        names = [f.name for f in self.features]
        dupes = {n for n in names if names.count(n) > 1}
        if dupes:
            out.append(f"feature names used twice: {', '.join(sorted(dupes))}")
        robot, goal = ROLES[self.kind]
        for role in robot + goal:
            if role not in self.roles:
                out.append(f"a {self.kind} needs a feature for {role}")
            elif self.roles[role] not in names:
                out.append(f"{role} names {self.roles[role]!r}, which is not among the features")
        for f in self.features:
            if isinstance(f, PatternPoint | FixedPoint | CornerPoint) or (
                isinstance(f, EdgeLine) and self.kind not in ONE_CAMERA
            ):
                missing = [c for c in self.rig if f.click(c) is None]
                if missing:
                    out.append(f"{f.name} has no click in {', '.join(missing)}")
            if isinstance(f, TRACKED_FROM_FRAME) and self.frame_id is None and self.kind not in ONE_CAMERA:
                out.append(f"{f.name} was clicked on an image, but the spec names no frame it was picked on")
        if self.kind == "approach":
            out += self._approach_problems()
        elif self.kind == "grasp" and not out:
            out += self._grasp_problems()
        elif self.kind == "guarded-insertion" and not out:
            plan = InsertionPlan.from_extra(self.extra)
            out += [plan] if isinstance(plan, str) else []
            out += self._kind_problems()
        elif not out:
            out += self._kind_problems() + self._goal_on_hand_problems(carried or {})
        if self.hand not in ("points", "lines"):
            out.append(f"hand must be 'points' or 'lines', not {self.hand!r}")
        elif self.hand == "lines" and not out:
            out += self._hand_line_problems()
        if self.operator_toward is not None and self.operator_toward not in names:
            out.append(f"operator_toward names {self.operator_toward!r}, which is not among the features")
        out += self._via_problems() + self._outline_problems()
        for f in self.features:
            if isinstance(f, StandOff) and not 0.001 <= f.height_m <= 0.05:
                out.append(f"{f.name}: a stand-off is 1 to 50 mm up its line, not {1000 * f.height_m:.1f} mm")
        defined: set[str] = set()
        for f in self.features:
            if isinstance(f, CONSTRUCTIONS):
                for x in (f.a, f.b):
                    if x not in defined:
                        out.append(f"{f.name} is built on {x!r}, which is not defined before it")
            defined.add(f.name)
        return out

    def _via_problems(self) -> list[str]:
        """``via_mm`` (extra): the stand-offs first that much higher, then down to their own height."""
        if self.kind in ("approach", "guarded-insertion", "grasp") or "via_mm" not in self.extra:
            return []
        via = self.extra["via_mm"]
        if not isinstance(via, int | float) or not 0 <= via <= 50:
            return [f"via_mm must be 0 to 50 mm, not {via!r}"]
        if via and not any(isinstance(f, StandOff) for f in self.features):
            return ["via_mm raises the stand-offs on the way in, and this operation has none"]
        return []

    def _outline_problems(self) -> list[str]:
        """``plate_mm``, ``outline`` and ``face`` (extra): the hand is a plate that thick, these of its
        edges are its outline (``servo.outline``: each camera may see its back face's edge), and its
        face is known by two pairs of parallel edges and two points a width apart."""
        if not {"plate_mm", "outline", "face"} & set(self.extra):
            return []
        t, edges = self.extra.get("plate_mm"), self.extra.get("outline")
        if not isinstance(t, int | float) or not 0 < t <= 20:
            return [f"plate_mm must be over 0 and at most 20 mm, not {t!r}"]
        lines = {f.name for f in self.features if isinstance(f, EdgeLine)}
        if not isinstance(edges, list) or not edges or any(e not in lines for e in edges):
            return [f"outline must list edges of the operation (clicked edge features), not {edges!r}"]
        face = self.extra.get("face")
        try:
            parsed = Face.from_extra(face)
        except (TypeError, KeyError, ValueError):
            return [
                'face must be {"parallel": [[edge, edge], [edge, edge]], "across": [point, point], '
                f'"across_mm": width}}, not {face!r}'
            ]
        parallel, across = parsed.names()
        points = {f.name for f in self.features if feature_kind(f) == "point"}
        if not parallel <= lines or len(parallel) < 4:
            return [f"face's parallel edges must be four different edges of the operation, not {face['parallel']!r}"]
        if len(across) < 2 or not across <= points:
            return [f"face's across must be two points of the operation, not {face['across']!r}"]
        if not 0 < parsed.width_m <= 1:
            return [f"face's across_mm must be over 0 and at most 1000 mm, not {face['across_mm']!r}"]
        return []

    def invariance_warnings(self) -> list[str]:
        """Sentences for each feature whose construction is not projectively invariant."""
        return [
            f"{f.name} is a midpoint: not projectively invariant, so the rig cannot verify this task "
            "precisely whatever the servo does (use intersections and lines through points instead)"
            for f in self.features
            if not isinstance(f, PROJECTIVE)
        ]

    def _kind_problems(self) -> list[str]:
        """Each role gets the kind it needs (a point for P, R, S, Q; a line for L, M), each
        construction the kinds it is built on."""
        by_name = {f.name: f for f in self.features}
        out = []
        for f in self.features:
            if isinstance(f, CONSTRUCTIONS):
                want, _ = CONSTRUCTION_KINDS[type(f)]
                for x, k in zip((f.a, f.b), want, strict=True):
                    if x in by_name and feature_kind(by_name[x]) != k:
                        out.append(f"{f.name} ({type(f).__name__}) is built on {x}, which is not a {k}")
        if out:
            return out
        for role, name in self.roles.items():
            if name not in by_name:
                continue
            want = "line" if role in ("L", "M") else "point"
            if feature_kind(by_name[name]) != want:
                out.append(f"{role} must be a {want}, and {name} is not")
        return out

    def _goal_on_hand_problems(self, carried: Mapping[int, str]) -> list[str]:
        """A goal built on the hand's own features moves with the hand: the error would never change
        (positioning P onto P 'converges' at once; onto a point of the hand it never does). So does a
        goal on a target the hand carries (``carried``: id -> body, the robot's own build)."""
        if self.hand != "points":
            return []
        by_name = {f.name: f for f in self.features}
        goal = ROLES[self.kind][1]
        hand = hand_features(self)
        hand_ids = {by_name[n].target_id for n in hand if isinstance(by_name.get(n), TargetPoint)}
        out = []
        for role in goal:
            name = self.roles.get(role)
            if name is None:
                continue
            under = basics_under(name, by_name)
            shared = sorted(under & hand)
            if not shared:
                shared = sorted(
                    n for n in under if isinstance(by_name[n], TargetPoint) and by_name[n].target_id in hand_ids
                )
            if shared:
                out.append(
                    f"the goal {role} ({name}) is built on {', '.join(shared)}, which moves with the hand: "
                    "the hand can never move relative to it - pick the goal on the scene"
                )
                continue
            out += [
                goal_on_hand(role, n, carried[by_name[n].target_id])
                for n in sorted(under)
                if isinstance(by_name[n], TargetPoint) and by_name[n].target_id in carried
            ]
        return out

    def _hand_line_problems(self) -> list[str]:
        if self.kind not in ("alignment", "insertion"):
            return [f"a {self.kind} has no line for the hand to hold: hand='lines' is for alignment and insertion"]
        by_name = {f.name: f for f in self.features}
        out = []
        lines = [r for r in ("L", "M") if r in ROLES[self.kind][1]]
        for role in lines:
            f = by_name[self.roles[role]]
            if not isinstance(f, LineThrough) or not all(
                isinstance(by_name.get(x), TargetPoint | PatternPoint | CornerPoint | FixedPoint) for x in (f.a, f.b)
            ):
                out.append(
                    f"{role} ({f.name}) must be the line through two of the hand's points when the hand holds the lines"
                )
        on_hand = hand_features(self) if not out else set()
        for role in ROLES[self.kind][0]:
            if self.roles[role] in on_hand:
                out.append(
                    f"{role} ({self.roles[role]}) is one of the hand's points: "
                    "with the lines on the hand, it must be the scene's"
                )
        if self.operator_toward is not None:
            out.append(
                "operator_toward steers the hand's point P, which is the scene's when the hand holds the lines: "
                "give operator_twist"
            )
        return out

    def _grasp_problems(self) -> list[str]:
        """Edges clicked in the first camera and their meets only; H and L edges, P and Q the meets of
        each with a second edge; the plan's settings in range."""
        by_name = {f.name: f for f in self.features}
        out = []
        for f in self.features:
            if not isinstance(f, EdgeLine | Meet):
                out.append(f"{f.name}: a grasp is built of clicked edges and their meets only")
            elif isinstance(f, EdgeLine) and f.click(self.rig[0]) is None:
                out.append(f"{f.name} has no click in {self.rig[0]}")
        for line, point in (("H", "P"), ("L", "Q")):
            ln, p = self.roles[line], by_name.get(self.roles[point])
            if not isinstance(by_name.get(ln), EdgeLine):
                out.append(f"{line} must be a clicked edge, not {ln!r}")
            if not isinstance(p, Meet) or ln not in (p.a, p.b):
                out.append(f"{point} must be where {line} meets a second edge")
            elif not all(isinstance(by_name.get(x), EdgeLine) for x in (p.a, p.b)):
                out.append(f"{point} must be the meet of two clicked edges")
        plan = GraspPlan.from_extra(self.extra)
        return out + ([plan] if isinstance(plan, str) else [])

    def _approach_problems(self) -> list[str]:
        goal = self.extra.get("goal", {})
        points = [f for f in self.features if isinstance(f, TargetPoint) and f.name in goal]
        out = [f"the goal of {f.name} must be one image position (u, v)" for f in points if len(goal[f.name]) != 2]
        for f in self.features:
            if isinstance(f, EdgeLine):
                if f.click(self.rig[0]) is None:
                    out.append(f"{f.name} has no click in {self.rig[0]}")
                g = goal.get(f.name)
                if g is None or len(g) != 3 or abs(g[0]) + abs(g[1]) == 0:
                    out.append(f"the goal of {f.name} must be one image line (a, b, c), a u + b v + c = 0")
        if len(points) < 3:
            out.append(
                "the approach needs three or more targets with goal image positions (u, v): "
                "fewer leave directions of the hand unconstrained"
            )
        return out

    # -- the wire form ------------------------------------------------------------------------------
    def to_message(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "features"}
        d["rig"] = list(self.rig)
        d["features"] = [{"type": type(f).__name__, **asdict(f)} for f in self.features]
        return d

    @classmethod
    def from_message(cls, d: dict[str, Any]) -> OperationSpec:
        """The spec a message describes; ValueError with the reason when it describes none."""
        if not isinstance(d, dict):
            raise ValueError("an operation spec must be a table of fields")
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown fields in the operation spec: {', '.join(sorted(unknown))}")
        try:
            feats = []
            for e in d.get("features", ()):
                e = dict(e)
                kind = _FEATURE_TYPES.get(e.pop("type", None))
                if kind is None:
                    raise ValueError(f"unknown feature type in {e}; known: {', '.join(_FEATURE_TYPES)}")
                if kind in (PatternPoint, FixedPoint, CornerPoint):
                    e["at"] = tuple((str(c), float(u), float(v)) for c, u, v in e.get("at", ()))
                if kind is CornerPoint:
                    e["arms"] = tuple(
                        (str(c), float(a0), float(a1), int(n), int(w), float(g))
                        for c, a0, a1, n, w, g in e.get("arms", ())
                    )
                if kind is EdgeLine:
                    e["at"] = tuple((str(c), float(u), float(v), float(a)) for c, u, v, a in e.get("at", ()))
                    if e.get("search_px") is not None:
                        e["search_px"] = int(e["search_px"])
                if kind is StandOff:
                    e["height_m"] = float(e.get("height_m", 0.006))
                feats.append(kind(**e))
            kw = {k: v for k, v in d.items() if k != "features"}
            kw["rig"] = tuple(kw.get("rig", ("ext_left", "ext_right")))
            if kw.get("operator_twist") is not None:
                kw["operator_twist"] = tuple(float(x) for x in kw["operator_twist"])
            return cls(features=tuple(feats), **kw)
        except TypeError as e:
            raise ValueError(f"malformed operation spec: {e}") from None
