"""Stereo tasks on the rig the hand carries (the palm pair, 6 cm apart): the hand's features stand
still in the images and the scene's move. The hand's point is an image point, taught by putting the
hand at its goal once: where a target appears then is where the hand's point is."""

from __future__ import annotations

import numpy as np
import pytest

from servo.operation import FixedPoint, LineThrough, OperationSpec, TargetPoint
from sim.calibration import CalibrationError
from sim.hand_experiment import HandExperiment


@pytest.fixture(scope="module")
def hx():
    h = HandExperiment()
    yield h
    h.close()


@pytest.mark.parametrize("offset", [(0.01, 0.0, 0.03, 3.0), (-0.01, 0.01, 0.04, 4.0)], ids=["right", "left-up"])
def test_positioning_with_the_cameras_on_the_hand_reaches_the_taught_point(hx, offset):
    hx.place(*offset)
    before = hx.point_error()
    # the default errors, which for this pair mean its 6 cm baseline known to about 40 mm
    res = hx.run(hx.positioning_spec(), CalibrationError.sample(0).believed(hx.truth))
    assert res.status == "converged", res.reason
    assert before > 35.0
    assert hx.point_error() < 0.2  # measured 0.02-0.04 mm; over seeds 0-5, 0.02-0.26 mm


def test_a_weakly_held_6dof_task_on_the_palm_pair_is_refused_before_it_moves(hx):
    """Lines through targets 30 cm away seen 6 cm apart: the regulator's weakest direction has 1/4500
    of the strongest one's image gain. Run, it drifted 17 cm before the divergence check stopped it."""
    hx.place(-0.01, -0.01, 0.03, 3.0)  # where the left fingertip does not hide target 2 from palm_left
    q = hx.world.arm_q
    feats = (
        TargetPoint("A", 0),
        TargetPoint("B", 1),
        TargetPoint("C", 2),
        hx.taught_point("P", 0),
        hx.taught_point("R", 1),
        hx.taught_point("S", 2),
        LineThrough("L", "A", "B"),
        LineThrough("M", "B", "C"),
    )
    spec = OperationSpec(
        "insertion", feats, {"P": "P", "R": "R", "S": "S", "L": "L", "M": "M"}, rig=hx.positioning_spec().rig
    )
    res = hx.run(spec, CalibrationError.sample(0).believed(hx.truth))
    assert res.status == "rejected" and "hold one direction of the hand only weakly" in res.reason
    assert np.abs(hx.world.arm_q - q).max() < np.radians(0.1)


def test_an_image_point_cannot_be_the_hands_on_a_fixed_rig(hx):
    ext = ("ext_left", "ext_right")
    P = FixedPoint("P", ((ext[0], 320.0, 240.0), (ext[1], 300.0, 240.0)))
    spec = OperationSpec("positioning", (P, TargetPoint("Q", 0)), {"P": "P", "Q": "Q"}, rig=ext)
    res = hx.run(spec, CalibrationError.sample(0).believed(hx.truth))
    assert res.status == "rejected" and "P is a fixed point, which cannot be the hand's" in res.reason
