"""The eye-in-hand approach above the ORU: a palm camera brings three targets onto where they were in
a taught goal image; the hand ends at the taught pose whatever the palm camera's calibration."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from sim.calibration import CalibrationError, true_calibration
from sim.executor import Executor
from sim.experiment import solve_ik
from sim.operation import OperationSpec, TargetPoint
from sim.render import Renderer
from sim.site import SiteIO
from sim.world import World
from tracking.targets import TargetDetector

CAM = "palm_left"
IDS = (0, 1, 9)  # the targets around the ORU that the palm camera sees from above it


@pytest.fixture(scope="module")
def cell():
    w = World()
    w.reset("oru")
    r = Renderer(w.model)
    truth = true_calibration(w.model)
    p0, R0 = w.body_pose("palm")
    goal = (p0 + 0.02 * R0[:, 2], R0)  # 2 cm nearer the ORU along the approach axis
    q_goal = solve_ik(truth.kinematics, w.arm_q, "palm", *goal)
    assert q_goal is not None
    # the teach: the hand put at the goal once; where the targets are in its image is the goal image
    w.place_arm(q_goal)
    seen = {d.target_id: d.centre for d in TargetDetector().detect(r.render(w.data, CAM))}
    taught = {f"T{i}": seen[i].tolist() for i in IDS}
    yield w, r, truth, goal, q_goal, taught
    r.close()


def approach(taught: dict, ids=IDS) -> OperationSpec:
    feats = tuple(TargetPoint(f"T{i}", i) for i in ids)
    goal = {f"T{i}": taught[f"T{i}"] for i in ids if f"T{i}" in taught}
    return OperationSpec(
        "approach", feats, {}, rig=(CAM, "palm_right"), tolerance_px=0.2, settle_cycles=8, extra={"goal": goal}
    )


@pytest.mark.parametrize("offset", [(0.01, 0.0, 3.0), (-0.01, 0.01, 4.0)], ids=["right-3deg", "left-up-4deg"])
def test_the_hand_reaches_the_taught_pose_with_a_miscalibrated_palm_camera(cell, offset):
    w, r, truth, (goal_p, goal_R), q_goal, taught = cell
    dx, dy, deg = offset
    start = goal_p + goal_R[:, 0] * dx + goal_R[:, 1] * dy - goal_R[:, 2] * 0.03
    q0 = solve_ik(truth.kinematics, q_goal, "palm", start, pin.exp3(np.radians(deg) * np.array([0.6, 0, 0.8])) @ goal_R)
    w.place_arm(q0)
    # focal 10 %, principal point 10 px, the palm camera 3 degrees and 30 mm off, joint zeros 1 degree
    believed = CalibrationError.sample(0).believed(truth)
    res = Executor(SiteIO(w, r, believed)).run(approach(taught))
    assert res.status == "converged", res.reason
    p, R = w.body_pose("palm")
    assert 1000 * np.linalg.norm(p - goal_p) < 0.5  # measured 0.26-0.33 mm
    assert np.degrees(np.linalg.norm(pin.log3(R @ goal_R.T))) < 0.1  # measured 0.03-0.04 deg
    assert 1000 * np.linalg.norm(start - goal_p) > 30  # it really had somewhere to go


def test_an_approach_with_too_few_targets_or_an_unseen_one_is_refused(cell):
    w, r, truth, _, q_goal, taught = cell
    few = approach(taught, ids=(0, 1))
    assert any("three or more targets" in p for p in few.problems())
    w.place_arm(q_goal)
    hidden = approach({**taught, "T7": [300.0, 200.0]}, ids=(0, 1, 9, 7))
    res = Executor(SiteIO(w, r, truth)).run(hidden)
    assert res.status == "rejected" and "T7 (target 7) is not seen by palm_left" in res.reason
    assert np.all(w.arm_command == 0.0)


def test_the_remote_runs_a_dispatched_approach_on_its_own(cell):
    """Across a 1 s link: the remote renders its external pair each cycle, the approach its palm camera."""
    from sim.link.channel import LinkSettings
    from sim.linked import LinkedSites

    w, r, truth, (goal_p, goal_R), q_goal, taught = cell
    start = goal_p + goal_R[:, 0] * 0.01 - goal_R[:, 2] * 0.03
    w.place_arm(solve_ik(truth.kinematics, q_goal, "palm", start, goal_R))
    ls = LinkedSites(w, CalibrationError.sample(0).believed(truth), LinkSettings.symmetric(1.0), renderer=r)
    op = ls.ground.dispatch(approach(taught))
    assert ls.run_until(lambda: op in ls.remote.results, 30.0)
    at_end = 1000 * np.linalg.norm(w.body_pose("palm")[0] - goal_p)  # where the remote stopped
    assert ls.run_until(lambda: ls.ground.result(op) is not None, 5.0)
    assert ls.ground.result(op)["status"] == "converged", ls.ground.result(op)["reason"]
    assert at_end < 1.0  # measured 0.55 mm from this start (three points: rotation and sideways shift trade)
