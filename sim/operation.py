"""The operation spec: what crosses the link when the operator dispatches a servo operation.

Data only. Features are named; a feature is a target's centre (tracked in both images), or an
image construction on named features: the line through two points, the point where two lines meet.
The spec names which features are the manipulator's and which are the goal's; the roles decide the
task encoding (paper section 2.1.1).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

OperationKind = Literal["positioning", "alignment", "insertion"]

# Which goal features each kind needs, after the manipulator's points.
ROLES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "positioning": (("P",), ("Q",)),  # P onto the point Q
    "alignment": (("P", "R"), ("L",)),  # P and R on the line L; the rest to the operator
    "insertion": (("P", "R", "S"), ("L", "M")),  # eq. (4): P, R on L, S on M
}


@dataclass(frozen=True)
class TargetPoint:
    name: str
    target_id: int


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
class Midpoint:
    """The image midpoint of two points. Not projectively invariant: under perspective the image
    midpoint is not the image of the 3-D midpoint, so a task on it cannot be verified precisely by a
    weakly calibrated rig (Hespanha, Dodds, Hager, Morse 1999); the executor warns."""

    name: str
    a: str
    b: str


Feature = TargetPoint | LineThrough | Meet | Midpoint
PROJECTIVE = (TargetPoint, LineThrough, Meet)  # constructions a projective change of view preserves


@dataclass(frozen=True)
class OperationSpec:
    kind: OperationKind
    features: tuple[Feature, ...]
    roles: dict[str, str]  # role (P, R, S, Q, L, M) -> feature name
    rig: tuple[str, str] = ("ext_left", "ext_right")
    tolerance_px: float = 0.3
    settle_cycles: int = 10
    timeout_s: float = 40.0
    operator_twist: tuple[float, ...] | None = None  # shared control: a twist for the free DOF
    # shared control, steered: the operator drags the free DOF so P heads for this point feature
    operator_toward: str | None = None
    frame_id: int | None = None  # the frame the features were picked on (for catch-up)
    extra: dict = field(default_factory=dict)

    def problems(self) -> list[str]:
        """Everything wrong with the spec itself, as sentences (empty when it is well formed)."""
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
        if self.operator_toward is not None and self.operator_toward not in names:
            out.append(f"operator_toward names {self.operator_toward!r}, which is not among the features")
        defined: set[str] = set()
        for f in self.features:
            if isinstance(f, LineThrough | Meet | Midpoint):
                for x in (f.a, f.b):
                    if x not in defined:
                        out.append(f"{f.name} is built on {x!r}, which is not defined before it")
            defined.add(f.name)
        return out

    def invariance_warnings(self) -> list[str]:
        """Sentences for each feature whose construction is not projectively invariant."""
        return [
            f"{f.name} is a midpoint: not projectively invariant, so the rig cannot verify this task "
            "precisely whatever the servo does (use intersections and lines through points instead)"
            for f in self.features
            if not isinstance(f, PROJECTIVE)
        ]
