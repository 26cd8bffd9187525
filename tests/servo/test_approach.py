"""The eye-in-hand approach above the ORU: a palm camera brings three targets onto where they were in
a taught goal image; the hand ends at the taught pose whatever the palm camera's calibration."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from servo.operation import EdgeLine, OperationSpec
from sim.calibration import CalibrationError
from sim.hand_experiment import HandExperiment


@pytest.fixture(scope="module")
def hx():
    h = HandExperiment()
    yield h
    h.close()


@pytest.mark.parametrize("offset", [(0.01, 0.0, 3.0), (-0.01, 0.01, 4.0)], ids=["right-3deg", "left-up-4deg"])
def test_the_hand_reaches_the_taught_pose_with_a_miscalibrated_palm_camera(hx, offset):
    dx, dy, deg = offset
    hx.place(dx, dy, 0.03, deg)
    start_mm, _ = hx.pose_error()
    # focal 10 %, principal point 10 px, the palm camera 3 degrees and 30 mm off, joint zeros 1 degree
    res = hx.run(hx.approach_spec(), CalibrationError.sample(0).believed(hx.truth))
    assert res.status == "converged", res.reason
    mm, deg_off = hx.pose_error()
    assert mm < 0.5  # measured 0.26-0.33 mm
    assert deg_off < 0.1  # measured 0.03-0.04 deg
    assert start_mm > 30  # it really had somewhere to go


def test_an_approach_with_too_few_targets_or_an_unseen_one_is_refused(hx):
    few = hx.approach_spec(ids=(0, 1))
    assert any("three or more targets" in p for p in few.problems())
    hx.world.place_arm(hx.q_goal)
    spec = hx.approach_spec(ids=(0, 1, 9, 7))
    hidden = dataclasses.replace(spec, extra={"goal": {**spec.extra["goal"], "T7": [300.0, 200.0]}})
    res = hx.run(hidden, CalibrationError.sample(0).believed(hx.truth))
    assert res.status == "rejected" and "T7 (target 7) is not seen by palm_left" in res.reason
    assert np.all(hx.world.arm_command == 0.0)


def test_the_remote_runs_a_dispatched_approach_on_its_own(hx):
    """Across a 1 s link: the remote renders its external pair each cycle, the approach its palm camera."""
    from sim.link.channel import LinkSettings
    from sim.linked import LinkedSites

    hx.place(0.01, 0.0, 0.03, 0.0)
    ls = LinkedSites(
        hx.world, CalibrationError.sample(0).believed(hx.truth), LinkSettings.symmetric(1.0), renderer=hx.renderer
    )
    op = ls.ground.dispatch(hx.approach_spec())
    assert ls.run_until(lambda: op in ls.remote.results, 30.0)
    at_end = hx.pose_error()[0]  # where the remote stopped
    assert ls.run_until(lambda: ls.ground.result(op) is not None, 5.0)
    assert ls.ground.result(op)["status"] == "converged", ls.ground.result(op)["reason"]
    assert at_end < 1.0  # measured 0.55 mm from this start (three points: rotation and sideways shift trade)


@pytest.mark.parametrize("offset", [(0.01, 0.0, 3.0), (-0.01, 0.01, 4.0)], ids=["right-3deg", "left-up-4deg"])
def test_the_approach_on_the_orus_markings_too_reaches_the_taught_pose(hx, offset):
    """The paper's fig. 5: the markings l1, l2 as image lines (rho, theta) beside the three targets;
    their edge windows move with the targets' image motion before they search."""
    dx, dy, deg = offset
    hx.place(dx, dy, 0.03, deg)
    spec = hx.marking_spec()
    assert sum(isinstance(f, EdgeLine) for f in spec.features) == 2
    res = hx.run(spec, CalibrationError.sample(0).believed(hx.truth))
    assert res.status == "converged", res.reason
    mm, deg_off = hx.pose_error()
    assert mm < 0.5 and deg_off < 0.1  # measured 0.24-0.31 mm, 0.03-0.04 deg


def test_edge_lines_without_a_goal_off_any_edge_or_in_one_camera_of_a_stereo_task_are_refused(hx):
    hx.place(0.0, 0.0, 0.03, 0.0)
    spec = hx.marking_spec()
    assert OperationSpec.from_message(spec.to_message()) == spec  # it crosses the link whole
    no_goal = dataclasses.replace(spec, extra={"goal": {k: v for k, v in spec.extra["goal"].items() if k != "m1"}})
    assert any("the goal of m1 must be one image line" in p for p in no_goal.problems())
    # a stereo task tracks an edge in both cameras of its rig: one clicked in one camera is refused
    stereo = OperationSpec("positioning", spec.features, {"P": "T0", "Q": "T1"}, rig=spec.rig, frame_id=1)
    assert any("m1 has no click in palm_right" in p for p in stereo.problems())
    off = tuple(
        EdgeLine(f.name, ((f.at[0][0], 600.0, 30.0, f.at[0][3]),)) if isinstance(f, EdgeLine) else f
        for f in spec.features
    )
    res = hx.run(dataclasses.replace(spec, features=off), CalibrationError.sample(0).believed(hx.truth))
    assert res.status == "rejected" and "no edge with contrast" in res.reason
