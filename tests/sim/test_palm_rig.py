"""Stereo tasks on the rig the hand carries (the palm pair, 6 cm apart): the hand's features stand
still in the images and the scene's move. The hand's point is an image point, taught by putting the
hand at its goal once: where a target appears then is where the hand's point is."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from sim.calibration import CalibrationError, true_calibration
from sim.catalogue import load_catalogue
from sim.executor import Executor
from sim.experiment import solve_ik
from sim.meters import feature_world
from sim.operation import ImagePoint, LineThrough, OperationSpec, TargetPoint
from sim.render import Renderer
from sim.site import SiteIO
from sim.world import World
from tracking.targets import TargetDetector

RIG = ("palm_left", "palm_right")


@pytest.fixture(scope="module")
def cell():
    w = World()
    w.reset("oru")
    r = Renderer(w.model)
    truth = true_calibration(w.model)
    p0, R0 = w.body_pose("palm")
    goal = (p0 + 0.02 * R0[:, 2], R0)  # 2 cm nearer the ORU
    q_goal = solve_ik(truth.kinematics, w.arm_q, "palm", *goal)
    assert q_goal is not None
    w.place_arm(q_goal)
    seen = {c: {d.target_id: d.centre for d in TargetDetector().detect(r.render(w.data, c))} for c in RIG}
    yield w, r, truth, goal, q_goal, seen
    r.close()


def taught(seen: dict, name: str, tid: int) -> ImagePoint:
    return ImagePoint(name, tuple((c, *map(float, seen[c][tid])) for c in RIG))


def in_palm(w: World, tid: int) -> np.ndarray:
    p, R = w.body_pose("palm")
    return R.T @ (feature_world(w, load_catalogue().target(tid))[0][0] - p)


def place_start(w, truth, goal, q_goal, dx, dy, back, deg):
    gp, gR = goal
    start = gp + gR[:, 0] * dx + gR[:, 1] * dy - gR[:, 2] * back
    w.place_arm(
        solve_ik(truth.kinematics, q_goal, "palm", start, pin.exp3(np.radians(deg) * np.array([0.6, 0, 0.8])) @ gR)
    )


@pytest.mark.parametrize("offset", [(0.01, 0.0, 0.03, 3.0), (-0.01, 0.01, 0.04, 4.0)], ids=["right", "left-up"])
def test_positioning_with_the_cameras_on_the_hand_reaches_the_taught_point(cell, offset):
    w, r, truth, goal, q_goal, seen = cell
    w.place_arm(q_goal)
    at_goal = in_palm(w, 0)
    place_start(w, truth, goal, q_goal, *offset)
    before = 1000 * np.linalg.norm(in_palm(w, 0) - at_goal)
    spec = OperationSpec(
        "positioning",
        (TargetPoint("Q", 0), taught(seen, "P", 0)),
        {"P": "P", "Q": "Q"},
        rig=RIG,
        tolerance_px=0.12,
        settle_cycles=8,
    )
    # the default errors, which for this pair mean its 6 cm baseline known to about 40 mm
    believed = CalibrationError.sample(0).believed(truth)
    res = Executor(SiteIO(w, r, believed)).run(spec)
    assert res.status == "converged", res.reason
    assert before > 35.0
    # measured 0.027-0.031 mm (seed 1: 0.2-0.5 mm; 0.12 px of disparity is 0.3 mm of depth here)
    assert 1000 * np.linalg.norm(in_palm(w, 0) - at_goal) < 0.2


def test_a_weakly_held_6dof_task_on_the_palm_pair_is_refused_before_it_moves(cell):
    """Lines through targets 30 cm away seen 6 cm apart: the regulator's weakest direction has 1/4500
    of the strongest one's image gain. Run, it drifted 17 cm before the divergence check stopped it."""
    w, r, truth, goal, q_goal, seen = cell
    place_start(w, truth, goal, q_goal, -0.01, 0.0, 0.03, 3.0)
    q = w.arm_q
    feats = (
        TargetPoint("A", 0),
        TargetPoint("B", 1),
        TargetPoint("C", 2),
        taught(seen, "P", 0),
        taught(seen, "R", 1),
        taught(seen, "S", 2),
        LineThrough("L", "A", "B"),
        LineThrough("M", "B", "C"),
    )
    spec = OperationSpec("insertion", feats, {"P": "P", "R": "R", "S": "S", "L": "L", "M": "M"}, rig=RIG)
    res = Executor(SiteIO(w, r, CalibrationError.sample(0).believed(truth))).run(spec)
    assert res.status == "rejected" and "hold one direction of the hand only weakly" in res.reason
    assert np.abs(w.arm_q - q).max() < np.radians(0.1)


def test_an_image_point_cannot_be_the_hands_on_a_fixed_rig(cell):
    w, r, truth, *_ = cell
    ext = ("ext_left", "ext_right")
    P = ImagePoint("P", ((ext[0], 320.0, 240.0), (ext[1], 300.0, 240.0)))
    spec = OperationSpec("positioning", (P, TargetPoint("Q", 0)), {"P": "P", "Q": "Q"}, rig=ext)
    res = Executor(SiteIO(w, r, CalibrationError.sample(0).believed(truth))).run(spec)
    assert res.status == "rejected" and "P is an image point, which cannot be the hand's" in res.reason
