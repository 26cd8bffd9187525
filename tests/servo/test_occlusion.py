"""A scene marker hidden for a while (servo.occlusion): carried by the scene's other markers while they
agree with one affine map, counted as measured; held where it was last seen, as a prediction, for up to
``max_hidden_s`` on a fixed rig; refused on a rig the hand carries and once it has been hidden too long."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from servo.occlusion import MAX_GROUP_RESIDUAL_PX, Occlusion, point
from servo.operation import TargetPoint
from servo.tasks import Rig
from tracking.network import RigidGroup

CAM = "ext_left"
BLANK = np.zeros((480, 640), np.uint8)  # a whole-image search that finds no marker


class Clock:
    def __init__(self) -> None:
        self.time = 0.0


def _occlusion() -> tuple[Occlusion, Clock]:
    clock = Clock()
    return Occlusion(clock, {}, lambda _cam, image: image), clock


def _rig(on_hand: bool) -> Rig:
    cam = SimpleNamespace(projection_matrix=np.eye(3, 4))
    return Rig((cam, cam), (CAM, "ext_right"), on_hand)


REFERENCE = {
    "A": np.array([100.0, 100.0]),
    "B": np.array([300.0, 120.0]),
    "C": np.array([180.0, 320.0]),
    "E": np.array([420.0, 260.0]),
}
HIDDEN = TargetPoint("D", 3)
D_THEN = np.array([260.0, 280.0])


def _moved(affine: np.ndarray) -> dict[str, np.ndarray]:
    return {n: np.array([*uv, 1.0]) @ affine for n, uv in REFERENCE.items()}


def _seen_then(occ: Occlusion) -> dict[tuple[str, str], np.ndarray]:
    """Every marker seen once at its reference place, D included; what ``before`` holds next cycle."""
    for n, uv in {**REFERENCE, "D": D_THEN}.items():
        occ.seen((n, CAM), uv)
    return dict(occ.last)


def test_a_hidden_scene_marker_is_carried_by_the_others_affine_motion_and_counts_as_measured():
    occ, _ = _occlusion()
    before = _seen_then(occ)
    # the scene moved in the image (the heads settled, say): a small rotation, scale and shift
    c, s = np.cos(0.02), np.sin(0.02)
    affine = np.array([[1.01 * c, 1.01 * s], [-1.01 * s, 1.01 * c], [2.5, -1.5]])
    occ.new_cycle()
    seen = {n: point(uv) for n, uv in _moved(affine).items()}
    got = occ.scene(HIDDEN, CAM, BLANK, _rig(False), set(), seen, before)
    assert got is not None
    assert np.allclose(got.uv, np.array([*D_THEN, 1.0]) @ affine, atol=1e-9)
    assert not occ.predicted  # as good as the others' measurement
    assert (HIDDEN.name, CAM) in occ.hidden  # still searched for on the whole image


def test_others_that_disagree_leave_only_the_last_place_as_a_prediction_and_for_a_while():
    occ, clock = _occlusion()
    before = _seen_then(occ)
    occ.new_cycle()
    moved = _moved(np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]))
    moved["A"] = moved["A"] + 2.0  # one of four off the others' affine map, by more than the group allows
    group = RigidGroup(dict(REFERENCE))
    group.predict(moved)
    assert group.residual_px > MAX_GROUP_RESIDUAL_PX  # they do not agree
    seen = {n: point(uv) for n, uv in moved.items()}
    got = occ.scene(HIDDEN, CAM, BLANK, _rig(False), set(), seen, before)
    assert got is not None and np.allclose(got.uv, D_THEN)
    assert occ.predicted  # a cycle on it never counts towards convergence
    clock.time = occ.max_hidden_s + 0.1
    occ.new_cycle()
    assert occ.scene(HIDDEN, CAM, BLANK, _rig(False), set(), seen, before) is None  # hidden too long


def test_no_stand_in_on_a_rig_the_hand_carries_nor_for_a_hand_marker():
    occ, _ = _occlusion()
    before = _seen_then(occ)
    occ.new_cycle()
    seen = {n: point(uv) for n, uv in list(REFERENCE.items())[:2]}  # too few others to carry it
    assert occ.scene(HIDDEN, CAM, BLANK, _rig(True), set(), seen, before) is None  # the scene moves there
    assert occ.scene(HIDDEN, CAM, BLANK, _rig(False), {"D"}, seen, before) is None  # the hand's: not the scene's
    assert not occ.predicted
