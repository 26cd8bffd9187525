"""The pinhole camera against OpenCV, and eq. (3) against points on the line."""

import cv2
import numpy as np
import pinocchio as pin
from hypothesis import given, settings
from hypothesis import strategies as st

from servo.camera import Intrinsics, PinholeCamera
from sim.calibration import true_calibration
from sim.render import CAMERA_NAMES, mujoco_camera


def random_camera(rng) -> PinholeCamera:
    f = rng.uniform(300, 900)
    intr = Intrinsics(f, f * rng.uniform(0.95, 1.05), rng.uniform(280, 360), rng.uniform(200, 280), 640, 480)
    return PinholeCamera(intr, pin.exp3(rng.normal(size=3)), rng.normal(size=3))


def points_in_front(cam: PinholeCamera, rng, n=50) -> np.ndarray:
    local = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(0.3, 3.0, n)])
    return local @ cam.R.T + cam.c


def test_projection_equals_opencv(rng):
    for _ in range(20):
        cam = random_camera(rng)
        P = points_in_front(cam, rng)
        rvec, _ = cv2.Rodrigues(cam.Sigma)
        tvec = -cam.Sigma @ cam.c
        ref, _ = cv2.projectPoints(P, rvec, tvec, cam.K, None)
        np.testing.assert_allclose(cam.project(P), ref.reshape(-1, 2), atol=1e-9, rtol=0)


def test_projection_matrix_agrees_with_project(rng):
    cam = random_camera(rng)
    P = points_in_front(cam, rng)
    h = np.c_[P, np.ones(len(P))] @ cam.projection_matrix.T
    np.testing.assert_allclose(h[:, :2] / h[:, 2:], cam.project(P), atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), t=st.lists(st.floats(-5, 5), min_size=5, max_size=5))
def test_points_on_a_3d_line_lie_on_its_projection(seed, t):
    rng = np.random.default_rng(seed)
    cam = random_camera(rng)
    Ld = cam.c + cam.R @ np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(1.5, 3.0)])
    Lv = rng.normal(size=3)
    Lv /= np.linalg.norm(Lv)
    l = cam.project_line(Ld, Lv)
    assert abs(np.hypot(l[0], l[1]) - 1.0) < 1e-12
    P = Ld + np.outer(np.asarray(t) * 0.2, Lv)
    P = P[cam.depth(P) > 0.05]
    residual = cam.project_h(P) @ l  # signed pixel distance to the line
    np.testing.assert_allclose(residual, 0.0, atol=1e-9)


def test_line_distance_is_in_pixels(rng):
    cam = random_camera(rng)
    Ld = cam.c + cam.R @ np.array([0.0, 0.0, 2.0])
    Lv = cam.R @ np.array([1.0, 0.0, 0.0])  # a horizontal image line through the principal point's row
    l = cam.project_line(Ld, Lv)
    p = cam.project(Ld)
    for dv in (-7.0, 3.5):
        assert abs(abs(np.array([p[0], p[1] + dv, 1.0]) @ l) - abs(dv)) < 1e-9


def test_backprojected_rays_reproject_to_their_pixels(rng):
    cam = random_camera(rng)
    uv = np.column_stack([rng.uniform(0, 640, 30), rng.uniform(0, 480, 30)])
    rays = cam.backproject(uv)
    np.testing.assert_allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(cam.project(cam.c + 1.7 * rays), uv, atol=1e-9)


def test_mujoco_cameras_follow_design_conventions(world):
    world.reset("floppy")
    truth = true_calibration(world.model)
    joints = dict(zip(truth.kinematics.joint_names, world.joint_positions(truth.kinematics.joint_names), strict=True))
    for name in CAMERA_NAMES:
        mj = mujoco_camera(world.model, world.data, name)
        K = mj.K
        assert K[0, 2] == 319.5 and K[1, 2] == 239.5
        fovy = world.model.camera(name).fovy[0]
        assert abs(K[1, 1] - 240.0 / np.tan(np.radians(fovy) / 2)) < 1e-9
        # OpenCV axes: the optical axis is MuJoCo's -z, image down is MuJoCo's -y.
        xmat = world.data.camera(name).xmat.reshape(3, 3)
        np.testing.assert_allclose(mj.R[:, 2], -xmat[:, 2], atol=1e-12)
        np.testing.assert_allclose(mj.R[:, 1], -xmat[:, 1], atol=1e-12)
        pc = truth.camera(name, joints)
        np.testing.assert_allclose(pc.c, mj.c, atol=1e-9)
        np.testing.assert_allclose(pc.R, mj.R, atol=1e-9)
