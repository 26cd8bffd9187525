"""Stereo geometry of the believed rig, against finite differences and OpenCV."""

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from servo.camera import Intrinsics, PinholeCamera, look_at
from servo.geometry import E_matrix, dg_dP, g, h, point_velocity_map, triangulate, triangulate_line


def make_rig():
    K = Intrinsics.from_fovy(50.0, 640, 480)
    c1, c2 = np.array([-0.2, -0.42, 0.5]), np.array([0.2, -0.42, 0.5])
    aim = np.array([0.0, 0.0, 0.15])
    return PinholeCamera(K, look_at(c1, aim), c1), PinholeCamera(K, look_at(c2, aim), c2)


RIG = make_rig()


@pytest.fixture
def rig():
    return RIG


points = st.tuples(st.floats(-0.2, 0.2), st.floats(-0.15, 0.2), st.floats(0.0, 0.3)).map(np.array)


@settings(max_examples=50)
@given(points)
def test_point_jacobian_matches_finite_differences(P):
    for cam in RIG:
        J = dg_dP(cam, P)
        num = np.column_stack([(g(cam, P + d) - g(cam, P - d)) / 2e-6 for d in np.eye(3) * 1e-6])
        assert np.allclose(J, num, rtol=1e-5, atol=1e-3)


def test_triangulation_equals_opencv(rig, rng):
    X = rng.uniform([-0.2, -0.15, 0.0], [0.2, 0.2, 0.3], (20, 3))
    c1, c2 = rig
    x1, x2 = c1.project(X), c2.project(X)
    Xcv = cv2.triangulatePoints(c1.projection_matrix, c2.projection_matrix, x1.T, x2.T)
    Xcv = (Xcv[:3] / Xcv[3]).T
    ours = np.array([triangulate(c1, c2, a, b) for a, b in zip(x1, x2, strict=True)])
    assert np.abs(ours - Xcv).max() < 1e-9
    assert np.abs(ours - X).max() < 1e-9


def test_line_triangulation_recovers_the_world_line(rig):
    c1, c2 = rig
    Lp, Lv = np.array([0.02, 0.05, 0.2]), np.array([0.3, 0.5, 0.8])
    Lv /= np.linalg.norm(Lv)
    p, d = triangulate_line(c1, c2, h(c1, Lp, Lv), h(c2, Lp, Lv))
    assert abs(abs(d @ Lv) - 1) < 1e-12
    r = p - Lp
    assert np.linalg.norm(r - (r @ Lv) * Lv) < 1e-9


def test_a_line_along_the_baseline_cannot_be_triangulated(rig):
    c1, c2 = rig
    Lp, Lv = np.array([0.0, 0.0, 0.2]), c2.c - c1.c
    with pytest.raises(ValueError, match="along the baseline"):
        triangulate_line(c1, c2, h(c1, Lp, Lv), h(c2, Lp, Lv))


def test_E_keeps_three_independent_observations(rig, rng):
    c1, c2 = rig
    P = np.array([0.01, 0.02, 0.2])
    E = E_matrix(c1, c2, P)
    assert E.shape == (3, 4) and np.allclose(E @ E.T, np.eye(3), atol=1e-12)
    J4 = np.vstack([dg_dP(c1, P), dg_dP(c2, P)])
    for _ in range(5):
        d = J4 @ rng.normal(size=3)  # any image motion a point can make
        assert np.linalg.norm(E @ d) == pytest.approx(np.linalg.norm(d), rel=1e-12)
    # what it drops is the epipolar direction: a violation of x2' F x1 = 0 no point can cause
    drop = np.linalg.svd(J4)[0][:, 3]
    assert np.linalg.norm(E @ drop) < 1e-12


@settings(max_examples=30)
@given(points, st.tuples(*[st.floats(-1, 1)] * 6).map(np.array))
def test_point_velocity_map_is_rigid_body_motion(P, twist):
    o = np.array([0.0, -0.1, 0.25])
    v, w = twist[:3], twist[3:]
    assert np.allclose(point_velocity_map(P, o) @ twist, v + np.cross(w, P - o))
