"""The alignment fixture's operations (the paper's experiment, and the page's fixture scene).

The tool plate carries the manipulator's targets P, R, S (ids 10-12); the fixture's targets A-D (13-16)
give the goal lines L through A and B and M through C and D, and Q where they cross in free space.
"""

from __future__ import annotations

from collections.abc import Callable

from servo.operation import LineThrough, Meet, OperationSpec, TargetPoint

RIG = ("ext_left", "ext_right")
FEATURES = (
    TargetPoint("P", 10),
    TargetPoint("R", 12),
    TargetPoint("S", 11),
    TargetPoint("A", 13),
    TargetPoint("B", 14),
    TargetPoint("C", 15),
    TargetPoint("D", 16),
    LineThrough("L", "A", "B"),
    LineThrough("M", "C", "D"),
    Meet("Q", "L", "M"),
)
ROLES = {"P": "P", "R": "R", "S": "S", "Q": "Q", "L": "L", "M": "M"}
PLATE = {"P": 10, "R": 12, "S": 11}  # R 70 mm up the plate from P, S 70 mm across


# The roles swapped: the hand holds the line H through P and R; the fixture's A and B go onto it.
# Its goal is the alignment's (line PR on line AB), so it is measured the same way.
HAND_LINE_FEATURES = (
    TargetPoint("P", 10),
    TargetPoint("R", 12),
    TargetPoint("A", 13),
    TargetPoint("B", 14),
    LineThrough("H", "P", "R"),
)


def spec(kind: str, hand: str = "points", **kw) -> OperationSpec:
    """The fixture's ``kind`` (positioning, alignment, insertion); ``hand="lines"``: the alignment with
    the roles swapped."""
    kw.setdefault("tolerance_px", 0.12)
    kw.setdefault("settle_cycles", 8)
    if hand == "lines":
        if kind != "alignment":
            raise ValueError("the experiment swaps roles for the alignment only")
        return OperationSpec(kind, HAND_LINE_FEATURES, {"P": "A", "R": "B", "L": "H"}, rig=RIG, hand="lines", **kw)
    if kind == "alignment":
        kw.setdefault("operator_toward", "Q")  # the operator keeps the plate near Q along L
    return OperationSpec(kind, FEATURES, dict(ROLES), rig=RIG, **kw)


# The fixture scene's operations, by the name the page lists them under.
FIXTURE_OPERATIONS: dict[str, Callable[[], OperationSpec]] = {
    "positioning": lambda: spec("positioning"),
    "alignment": lambda: spec("alignment"),
    "alignment, the hand holding the line": lambda: spec("alignment", hand="lines"),
    "insertion": lambda: spec("insertion"),
}
