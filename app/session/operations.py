"""The operations an operator can build (paper section 3), and what each asks him to pick.

An operation is a kind of servo task and its slots: for each role, whether it is the hand's or the
scene's, a point or a line, the pick types that can fill it, and a prompt a person can read. The
session walks the slots in order; a script fills them by name.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.session.picking import LINE_TYPES, POINT_TYPES

RIGS: dict[str, tuple[str, str]] = {"external": ("ext_left", "ext_right"), "palm": ("palm_left", "palm_right")}
CONSTRUCTION_NAMES: tuple[str, ...] = (
    "line-through",
    "intersection",
    "vanishing-point",
    "towards",
    "parallel-line",
    "midpoint",
)


@dataclass(frozen=True)
class Slot:
    role: str  # P, R, S (the hand's points), Q (a goal point), L, M (goal lines), or T for approach targets
    kind: str  # "point" or "line"
    side: str  # "hand" or "scene"
    what: str  # what it is, in words

    @property
    def types(self) -> tuple[str, ...]:
        return LINE_TYPES if self.kind == "line" else POINT_TYPES

    def prompt(self, camera: str) -> str:
        how = (
            "click an edge, or build it (line-through, towards, parallel-line)"
            if self.kind == "line"
            else "click a target, a corner or a textured spot, or build it (intersection, vanishing-point)"
        )
        return f"pick {self.what} ({self.role}) in the {camera.replace('_', ' ')} image: {how}"


@dataclass(frozen=True)
class Operation:
    kind: str
    rig: str  # "external" or "palm"
    slots: tuple[Slot, ...]
    summary: str
    spec_kind: str  # the OperationSpec kind it becomes
    one_camera: bool = False  # picked in the rig's first camera only, no match in the other (the grasp)

    @property
    def cameras(self) -> tuple[str, str]:
        return RIGS[self.rig]


_P = Slot("P", "point", "hand", "the hand's point")
_R = Slot("R", "point", "hand", "the hand's second point")
_S = Slot("S", "point", "hand", "the hand's third point, off the line through P and R")

OPERATIONS: dict[str, Operation] = {
    "positioning": Operation(
        "positioning",
        "external",
        (_P, Slot("Q", "point", "scene", "the goal point")),
        "bring the hand's point P onto the goal point Q (3 DOF)",
        "positioning",
    ),
    "alignment": Operation(
        "alignment",
        "external",
        (_P, _R, Slot("L", "line", "scene", "the goal line")),
        "put the hand's points P and R on the goal line L (4 DOF); rotation about L and travel along it "
        "are the operator's",
        "alignment",
    ),
    "insertion": Operation(
        "insertion",
        "external",
        (_P, _R, _S, Slot("L", "line", "scene", "the insertion axis"), Slot("M", "line", "scene", "the slot's line")),
        "eq. 4: P and R on L, S on M (6 DOF)",
        "insertion",
    ),
    "approach": Operation(
        "approach",
        "palm",
        (),
        "the palm camera brings the targets it sees onto where they were in the taught goal image",
        "approach",
    ),
    "manipulator-aligned approach": Operation(
        "manipulator-aligned approach",
        "external",
        (_P, _R, Slot("L", "line", "scene", "the line to approach along")),
        "the hand's axis (its P and R, from the model) onto the goal line L; the operator drives the approach "
        "along it (paper 3.2: the operator picks only the goal)",
        "alignment",
    ),
    "guarded insertion": Operation(
        "guarded insertion",
        "external",
        (
            Slot("L", "line", "scene", "the insertion axis"),
            Slot("Q", "point", "scene", "the slot's end on the axis"),
            Slot("Q2", "point", "scene", "the slot's other end"),
        ),
        "once an insertion has left the held object at the slot's mouth and the final images show it so: "
        "centre it between the slot's ends Q and Q2, then along L into the slot under force control until seated",
        "guarded-insertion",
    ),
    "grasp": Operation(
        "grasp",
        "palm",
        (
            Slot("H", "line", "hand", "the fingertips' horizon: the left fingertip's front edge"),
            Slot("P", "point", "hand", "the gap's edge P2: where H meets the left finger's inner edge"),
            Slot("L", "line", "scene", "the marking l1's edge, which goes onto H"),
            Slot("Q", "point", "scene", "P1: where l1's edge meets l2's, which goes onto P2"),
        ),
        "the ORU grasp (paper fig. 5), in the left palm image: l1 onto the horizon and P1 onto P2 by "
        "vision, the approach and attitude the operator's (the attitude the rangefinders' near the "
        "surface), then touchdown, close and a 5 cm lift",
        "grasp",
        one_camera=True,
    ),
}
# The manipulator-aligned approach's hand features, from the model: the tool plate's targets P and R,
# 70 mm apart along the hand's axis. Tracked in the images like any pick, so the task stays
# independent of the calibration.
HAND_AXIS_LABELS = {"P": "target.10", "R": "target.12"}
