"""Interaction matrices of eye-in-hand points and lines, against finite differences of the projection."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from servo.eye_in_hand import ImageLine, ImagePoint, depth_from_rangefinders, line_from_points

twists = st.tuples(*[st.floats(-1, 1)] * 6).map(np.array)
cam_points = st.tuples(st.floats(-0.2, 0.2), st.floats(-0.2, 0.2), st.floats(0.2, 1.0)).map(np.array)


def after(X, twist, dt):
    """A static point seen from a camera moving with twist (v, omega) in its own frame, after dt."""
    v, w = twist[:3], twist[3:]
    # exact for small dt to second order: dX/dt = -v - w x X
    k1 = -v - np.cross(w, X)
    k2 = -v - np.cross(w, X + dt * k1)
    return X + dt * (k1 + k2) / 2


@settings(max_examples=60)
@given(cam_points, twists)
def test_point_interaction_matrix_is_the_derivative_of_the_projection(X, twist):
    dt = 1e-6
    s = lambda P: P[:2] / P[2]  # noqa: E731
    num = (s(after(X, twist, dt)) - s(after(X, twist, -dt))) / (2 * dt)
    L = ImagePoint(*s(X), X[2]).interaction()
    assert np.allclose(L @ twist, num, atol=1e-5, rtol=1e-4)


@settings(max_examples=60)
@given(cam_points, st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-0.3, 0.3)).map(np.array), twists)
def test_line_interaction_matrix_is_the_derivative_of_the_projection(X, d, twist):
    if np.linalg.norm(d[:2]) < 0.2:
        return  # nearly along the optical axis: its image is a point
    d = d / np.linalg.norm(d)
    X2 = X + 0.1 * d
    if X2[2] < 0.1:
        return
    # any plane through the line that misses the optical centre
    n = np.cross(d, np.array([0.3, -0.7, 0.2]))
    n /= np.linalg.norm(n)
    D = -n @ X
    if abs(D) < 0.05:
        return
    img = lambda A, B: line_from_points(A[:2] / A[2], B[:2] / B[2])  # noqa: E731
    rho, th = img(X, X2)
    if rho < 1e-3:
        return  # through the principal point: theta flips there
    dt = 1e-6
    (r1, t1), (r0, t0) = (
        img(after(X, twist, dt), after(X2, twist, dt)),
        img(after(X, twist, -dt), after(X2, twist, -dt)),
    )
    num = np.array([(r1 - r0) / (2 * dt), np.angle(np.exp(1j * (t1 - t0))) / (2 * dt)])
    L = ImageLine(rho, th, (*n, D)).interaction()
    assert np.allclose(L @ twist, num, atol=1e-4, rtol=1e-3)


def test_bad_depths_are_refused():
    with pytest.raises(ValueError, match="positive depth"):
        ImagePoint(0.1, 0.1, 0.0).interaction()
    with pytest.raises(ValueError, match="optical centre"):
        ImageLine(0.1, 0.2, (0.0, 0.0, 1.0, 0.0)).interaction()


def test_depth_from_rangefinders_ignores_the_ones_that_see_nothing():
    assert depth_from_rangefinders({"a": 0.12, "b": 0.125, "c": -1.0, "d": 0.118}) == pytest.approx(0.12)
    assert depth_from_rangefinders({"a": -1.0}) is None


def test_a_frame_twist_becomes_the_twist_of_a_camera_on_it():
    from servo.eye_in_hand import camera_to_frame_twist

    rng = np.random.default_rng(0)
    R_c, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R_c *= np.sign(np.linalg.det(R_c))
    c, p = rng.normal(size=3), rng.normal(size=3)
    v_p, w = rng.normal(size=3), rng.normal(size=3)
    u = camera_to_frame_twist(R_c, c, p) @ np.r_[v_p, w]
    assert np.allclose(u[:3], R_c.T @ (v_p + np.cross(w, c - p)))  # the centre's velocity, camera axes
    assert np.allclose(u[3:], R_c.T @ w)
