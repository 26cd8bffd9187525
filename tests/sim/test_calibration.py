"""Believed calibration: reproducible from the seed, errors of exactly the stated size."""

import numpy as np
import pinocchio as pin
import pytest

from sim.calibration import LINKS, CalibrationError, CalibrationErrorMagnitudes, true_calibration
from sim.render import CAMERA_NAMES
from sim.world import ARM_JOINTS


@pytest.fixture(scope="module")
def truth(world):
    return true_calibration(world.model)


def joints(truth, rng):
    return {n: rng.uniform(-1, 1) * (0.02 if "finger" in n else 1.0) for n in truth.kinematics.joint_names}


def angle_between(Ra, Rb) -> float:
    return float(np.linalg.norm(pin.log3(Ra.T @ Rb)))


def test_same_seed_same_errors_other_seed_other_errors(truth, rng):
    q = joints(truth, rng)
    a = CalibrationError.sample(7).believed(truth)
    b = CalibrationError.sample(7).believed(truth)
    c = CalibrationError.sample(8).believed(truth)
    for name in CAMERA_NAMES:
        np.testing.assert_array_equal(a.camera(name, q).K, b.camera(name, q).K)
        np.testing.assert_array_equal(a.camera(name, q).c, b.camera(name, q).c)
        assert not np.allclose(a.camera(name, q).c, c.camera(name, q).c)


def test_camera_errors_have_the_stated_magnitudes(truth, rng):
    mag = CalibrationErrorMagnitudes(
        focal_pct=10, principal_px=10, camera_rot_deg=3, camera_trans_mm=30, joint_zero_deg=0
    )
    q = joints(truth, rng)
    for seed in range(5):
        bel = CalibrationError.sample(seed, mag).believed(truth)
        for name in CAMERA_NAMES:
            t, b = truth.camera(name, q), bel.camera(name, q)
            assert abs(abs(b.K[0, 0] / t.K[0, 0] - 1) - 0.10) < 1e-12
            assert abs(b.K[1, 1] / t.K[1, 1] - b.K[0, 0] / t.K[0, 0]) < 1e-12
            assert abs(np.hypot(b.K[0, 2] - t.K[0, 2], b.K[1, 2] - t.K[1, 2]) - 10.0) < 1e-9
            assert abs(np.degrees(angle_between(t.R, b.R)) - 3.0) < 1e-9
            assert abs(1000 * np.linalg.norm(b.c - t.c) - 30.0) < 1e-9


def test_rig_error_moves_both_cameras_as_one_body(truth, rng):
    mag = CalibrationErrorMagnitudes.zero()
    mag = CalibrationErrorMagnitudes(**{**mag.__dict__, "rig_rot_deg": 2.0, "rig_trans_mm": 20.0})
    q = joints(truth, rng)
    bel = CalibrationError.sample(3, mag).believed(truth)
    for a, b in (("ext_left", "ext_right"), ("palm_left", "palm_right")):
        ta, tb, ba, bb = truth.camera(a, q), truth.camera(b, q), bel.camera(a, q), bel.camera(b, q)
        # the pair's relative pose is unchanged...
        np.testing.assert_allclose(ta.R.T @ tb.R, ba.R.T @ bb.R, atol=1e-12)
        np.testing.assert_allclose(ta.R.T @ (tb.c - ta.c), ba.R.T @ (bb.c - ba.c), atol=1e-12)
        # ...and it turned by the stated angle
        assert abs(np.degrees(angle_between(ta.R, ba.R)) - 2.0) < 1e-9


def test_joint_zero_offsets_shift_the_believed_forward_kinematics(truth, rng):
    mag = CalibrationErrorMagnitudes(**{**CalibrationErrorMagnitudes.zero().__dict__, "joint_zero_deg": 1.0})
    err = CalibrationError.sample(11, mag)
    bel = err.believed(truth)
    assert set(err.joint_zero) == set(ARM_JOINTS)
    for _ in range(5):
        q = joints(truth, rng)
        shifted = {**q, **{j: q[j] + err.joint_zero[j] for j in ARM_JOINTS}}
        for frame in ("tool", "palm_left"):
            pb, Rb = bel.kinematics.frame_pose(bel.kinematics.q(q), frame)
            pt, Rt = truth.kinematics.frame_pose(truth.kinematics.q(shifted), frame)
            np.testing.assert_allclose(pb, pt, atol=1e-12)
            np.testing.assert_allclose(Rb, Rt, atol=1e-12)
        for j in ARM_JOINTS:
            assert abs(abs(np.degrees(err.joint_zero[j])) - 1.0) < 1e-12


def test_link_length_errors_change_each_link_by_the_stated_length(truth):
    mag = CalibrationErrorMagnitudes(**{**CalibrationErrorMagnitudes.zero().__dict__, "link_length_mm": 2.0})
    bel = CalibrationError.sample(5, mag).believed(truth)
    for j in LINKS:
        jt = truth.kinematics.model.getJointId(j)
        lt = np.linalg.norm(truth.kinematics.model.jointPlacements[jt].translation)
        lb = np.linalg.norm(bel.kinematics.model.jointPlacements[jt].translation)
        assert abs(abs(lb - lt) - 0.002) < 1e-12


def test_zero_magnitudes_believe_the_truth(truth, rng):
    bel = CalibrationError.sample(1, CalibrationErrorMagnitudes.zero()).believed(truth)
    q = joints(truth, rng)
    for name in CAMERA_NAMES:
        np.testing.assert_allclose(
            bel.camera(name, q).projection_matrix, truth.camera(name, q).projection_matrix, atol=1e-9
        )


def test_believing_leaves_the_truth_untouched(truth, rng):
    q = joints(truth, rng)
    before = {n: truth.camera(n, q).projection_matrix.copy() for n in CAMERA_NAMES}
    CalibrationError.sample(2).believed(truth)
    for n in CAMERA_NAMES:
        np.testing.assert_array_equal(truth.camera(n, q).projection_matrix, before[n])
