"""A plate's outline: the camera that sees one of its sides sees the back face's edge there
(``servo.outline``), and the servo is given the front face's edge instead."""

import numpy as np
import pytest

from servo.camera import Intrinsics, PinholeCamera, look_at
from servo.operation import EdgeLine, Meet, OperationSpec
from servo.outline import Face, outline_shifts
from servo.tasks import Measurement, Rig

T = 0.003  # a 3 mm plate (a real 3.5 inch disk's thickness)
OUTLINE = ["sb", "sa", "ld"]  # the plate's edges that may show its back face (lb is a line on its face)
FACE = Face((("sb", "sa"), ("ld", "lb")), ("P", "S"), 0.09)


def _rig(believed: bool = False) -> Rig:
    """The true rig, or one believed with the default errors (10 % focal length, 3 degrees and 30 mm of
    each camera's pose), which reprojects the plate's corners tens of pixels off."""
    cams = []
    for x, sign in ((-0.2, 1.0), (0.2, -1.0)):
        fovy, c, target = 50.0, np.array([x, -0.8, 0.6]), np.array([0.0, 0.0, 0.2])
        if believed:
            fovy, c, target = (
                45.5,
                c + sign * np.array([0.02, 0.015, -0.015]),
                target + sign * np.array([0.0, 0.0, 0.05]),
            )
        cams.append(PinholeCamera(Intrinsics.from_fovy(fovy, 640, 480), look_at(c, target), c))
    return Rig(tuple(cams))  # type: ignore[arg-type]


def _line(cam: PinholeCamera, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    a, b = (np.array([*cam.project(X), 1.0]) for X in (A, B))
    l = np.cross(a, b)
    return l / np.hypot(l[0], l[1])


def _plate(turn_deg: float):
    """A 90 x 94 mm plate standing upright at the origin, its front face towards the cameras (-y),
    turned about the vertical: corners P (leading, right), R (on the right side, higher), S (leading,
    left); edges sb (right side), sa (left side), ld (leading edge), and lb on the face parallel to ld
    through R (the floppy's label's top edge)."""
    c, s = np.cos(np.radians(turn_deg)), np.sin(np.radians(turn_deg))
    along, normal = np.array([c, s, 0.0]), np.array([s, -c, 0.0])  # normal: the front face's, outwards
    up = np.array([0.0, 0.0, 1.0])
    at = lambda x, z, back=0.0: 0.045 * 0 + x * along + z * up + np.array([0, 0, 0.2]) - back * normal  # noqa: E731
    front = {"P": at(0.045, -0.047), "R": at(0.045, 0.005), "S": at(-0.045, -0.047)}
    edges = {
        "sb": ((0.045, -0.047), (0.045, 0.047)),
        "sa": ((-0.045, -0.047), (-0.045, 0.047)),
        "ld": ((-0.045, -0.047), (0.045, -0.047)),
        "lb": ((-0.02, 0.005), (0.02, 0.005)),
    }
    return front, edges, at


@pytest.mark.parametrize("believed", [False, True])
@pytest.mark.parametrize("turn_deg", [-25.0, 0.0, 25.0])
def test_each_outline_edge_is_moved_onto_the_front_face_edge(turn_deg: float, believed: bool):
    """Measured by the true cameras, shifted by what the true or a believed camera says from its own
    image of the plate (its vanishing line and width): onto the front face's edge to a few hundredths of
    a pixel with the true one; with a believed one (the default errors: 10 % of focal length, and the
    pose, which does not enter) 88-90 % of the outline's offset from it taken out over the six lines
    (3 mm: about a pixel where a side is seen), none left further off. The face triangulated with the
    believed rig took out 40-97 % line by line."""
    rig, measuring = _rig(believed), _rig()
    front, edges, at = _plate(turn_deg)
    m = Measurement()
    for n, X in front.items():
        m.points[n] = tuple(cam.project(X) for cam in measuring.cams)  # type: ignore[assignment]
    truth = {}
    centre = np.mean(list(front.values()), axis=0)
    for e, (p, q) in edges.items():
        seen = []
        for cam in measuring.cams:
            lf = _line(cam, at(*p), at(*q))
            lb = _line(cam, at(*p, back=T), at(*q, back=T))
            lb = lb if lb[:2] @ lf[:2] > 0 else -lb
            # the outline is whichever edge lies farther from the plate's middle in the image
            mid = np.array([*cam.project(centre), 1.0])
            seen.append(lb if abs(lb @ mid) > abs(lf @ mid) and e in OUTLINE else lf)
            truth[(e, len(seen) - 1)] = lf
        m.lines[e] = tuple(seen)  # type: ignore[assignment]
    shifts = outline_shifts(rig, m, OUTLINE, ["P", "R", "S"], T, FACE)
    moved, total_before, total_after = 0, 0.0, 0.0
    for (e, i), shift in shifts.items():
        l = m.lines[e][i] + [0.0, 0.0, shift]
        for X in (at(*edges[e][0]), at(*edges[e][1])):
            uv = [*measuring.cams[i].project(X), 1.0]
            before, after = abs(m.lines[e][i] @ uv), abs(l @ uv)
            total_before, total_after = total_before + before, total_after + after
            # the true rig puts it on the front edge; a believed one never leaves it further off (a
            # side seen at a grazing angle leads by little, and its lead is the least sure)
            assert after < (before + 0.05 if believed else 0.05), (e, i, before, after)
        moved += abs(shift) > 0.05
        assert abs(truth[(e, i)][:2] @ l[:2]) > 0.999
    assert len(shifts) == 6
    assert moved >= 1  # some camera sees some side from beyond it: its outline was the back edge
    if believed:  # the face's own image gives its plane: only the believed focal length's error enters
        assert total_after < 0.15 * total_before, (total_before, total_after)


def test_no_face_no_shift():
    rig = _rig()
    m = Measurement()
    m.points["P"] = (np.array([300.0, 200.0]), np.array([280.0, 200.0]))
    assert outline_shifts(rig, m, ["sb"], ["P"], T, FACE) == {}


def _insertion_spec(extra: dict) -> OperationSpec:
    """The floppy's phase 1 in outline: P, R, S meets of the disk's clicked edges, L and M lines."""
    at = (("ext_left", 300.0, 200.0, 0.0), ("ext_right", 280.0, 200.0, 0.0))
    edges = [EdgeLine(n, at) for n in ("sb", "ld", "lb", "sa", "l", "m")]
    meets = [Meet("P", "sb", "ld"), Meet("R", "sb", "lb"), Meet("S", "sa", "ld")]
    roles = {"P": "P", "R": "R", "S": "S", "L": "l", "M": "m"}
    return OperationSpec("insertion", (*edges, *meets), roles, frame_id=1, extra=extra)


GOOD_FACE = {"parallel": [["sb", "sa"], ["ld", "lb"]], "across": ["P", "S"], "across_mm": 90}


def test_a_plate_spec_names_its_thickness_and_its_outline_edges():
    good = _insertion_spec({"plate_mm": 0.5, "outline": ["sb", "ld", "sa"], "face": GOOD_FACE}).problems()
    assert not [p for p in good if "plate" in p or "outline" in p or "face" in p]
    for face, why in (
        (None, "face must be"),
        ({**GOOD_FACE, "parallel": [["sb", "sa"], ["ld", "L"]]}, "four different edges of the operation"),
        ({**GOOD_FACE, "parallel": [["sb", "sa"], ["sa", "ld"]]}, "four different edges of the operation"),
        ({**GOOD_FACE, "across": ["P", "sb"]}, "two points of the operation"),
        ({**GOOD_FACE, "across_mm": 0}, "across_mm must be over 0"),
    ):
        bad = _insertion_spec({"plate_mm": 0.5, "outline": ["sb", "ld", "sa"], "face": face}).problems()
        assert any(why in p for p in bad), (face, bad)
    bad = _insertion_spec({"plate_mm": 0.5, "outline": ["sb", "P"]}).problems()
    assert any("outline must list edges of the operation" in p and "'P'" in p for p in bad)
    thick = _insertion_spec({"plate_mm": 40, "outline": ["sb"]}).problems()
    assert any("plate_mm must be over 0 and at most 20 mm, not 40" in p for p in thick)
    alone = _insertion_spec({"plate_mm": 0.5}).problems()
    assert any("outline must list edges" in p for p in alone)
