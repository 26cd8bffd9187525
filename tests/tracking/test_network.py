"""Constructions in homogeneous coordinates (property tests) and a feature network on tracked edges."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from synthetic import convex_image

from tracking.edges import EdgeSegment
from tracking.network import (
    Value,
    construct,
    finite,
    intersection,
    line_through,
    line_towards,
    midpoint,
    parallel_line,
    vanishing_point,
)

coord = st.floats(-2000, 2000, allow_nan=False)
pixel = st.tuples(coord, coord).map(np.array)
angle = st.floats(0, np.pi, allow_nan=False)


def P(p):
    return Value("point", np.array([p[0], p[1], 1.0]))


def L(p, a):
    d = np.array([np.cos(a), np.sin(a)])
    return line_through(P(p), P(p + 50 * d))


@given(pixel, pixel)
def test_line_through_two_points_passes_through_both(p, q):
    l = line_through(P(p), P(q))
    if np.linalg.norm(p - q) < 5:
        assert not l.ok and "px apart" in l.reason
        return
    assert (l.ok and np.hypot(*l.h[:2]) == np.float64(1.0)) or abs(np.hypot(*l.h[:2]) - 1) < 1e-12
    for x in (p, q):
        assert abs(l.h @ [x[0], x[1], 1.0]) < 1e-9 * (1 + np.abs(x).max())


@given(pixel, angle, angle)
def test_two_lines_meet_on_both_and_near_parallel_lines_meet_at_infinity(p, a1, a2):
    x = intersection(L(p, a1), L(p, a2))
    if a1 == a2:
        assert not x.ok and "same line" in x.reason
        return
    assert np.all(np.isfinite(x.h)) and abs(np.linalg.norm(x.h) - 1) < 1e-9
    sine = abs(np.sin(a1 - a2))
    if sine < np.sin(np.radians(2.0)):
        assert not x.ok and ("from parallel" in x.reason or "same line" in x.reason)
    else:
        assert x.ok
        uv = finite(x.h)
        assert np.linalg.norm(uv - p) < 1e-6 * (1 + np.abs(p).max()) / sine


@given(pixel, st.lists(angle, min_size=2, max_size=5, unique=True), st.floats(0.5, 100))
def test_vanishing_point_of_concurrent_lines_is_their_common_point(v, angles, r):
    lines = [line_through(P(v + r * np.array([np.cos(a), np.sin(a)])), P(v)) for a in angles]
    lines = [l for l in lines if l.ok]
    if len(lines) < 2 or max(abs(np.sin(a - angles[0])) for a in angles) < 0.05:
        return
    vp = vanishing_point(lines)
    assert np.linalg.norm(finite(vp.h) - v) < 1e-5 * (1 + np.abs(v).max())


@settings(max_examples=50)
@given(st.floats(0, 2 * np.pi), st.floats(5, 100))
def test_parallel_image_lines_vanish_at_infinity_in_their_direction(a, gap):
    d = np.array([np.cos(a), np.sin(a)])
    n = np.array([-d[1], d[0]])
    vp = vanishing_point([L(np.zeros(2), a), L(gap * n, a)])
    assert np.all(np.isfinite(vp.h)) and abs(vp.h[2]) < 1e-9
    assert abs(abs(vp.h[:2] @ d) - 1) < 1e-9
    # and the line from any point towards it is parallel to both
    l = line_towards(P(np.array([3.0, 4.0])), vp)
    assert abs(l.h[:2] @ d) < 1e-9


def test_three_lines_that_do_not_share_a_point_are_reported():
    lines = [L(np.array([0.0, 0.0]), 0.3), L(np.array([0.0, 50.0]), 0.5), L(np.array([90.0, 0.0]), 1.7)]
    vp = vanishing_point(lines)
    assert not vp.ok and "do not meet in one point" in vp.reason


def test_midpoint_and_the_parallel_line_construction():
    m = midpoint(P(np.array([10.0, 20.0])), P(np.array([30.0, -4.0])))
    assert np.allclose(m.uv, [20.0, 8.0])
    # two image lines converging at (500, 100); the parallel through (0, 0) heads there too
    l1 = line_through(P(np.array([0.0, 50.0])), P(np.array([500.0, 100.0])))
    l2 = line_through(P(np.array([0.0, 150.0])), P(np.array([500.0, 100.0])))
    l = parallel_line(l1, l2, P(np.zeros(2)))
    assert l.ok and abs(l.h @ [500.0, 100.0, 1.0]) < 1e-9 and abs(l.h[2]) < 1e-12


def test_network_builds_the_slot_line_from_tracked_edges():
    # a trapezoid: its two sides converge; the slot line runs through a point towards their meeting
    img = convex_image([[(np.array([40.0, 30.0]), 0.15 + np.pi), (np.array([40.0, 90.0]), -0.15)]])
    e1, e2 = EdgeSegment(name="upper side"), EdgeSegment(name="lower side")
    assert e1.initialise(img, np.array([60.0, 33.0]), 0.15)
    assert e2.initialise(img, np.array([60.0, 87.0]), -0.15)
    values = {"upper": Value("line", e1.state.line), "lower": Value("line", e2.state.line)}
    values["V1"] = construct("vanishing-point", [values["upper"], values["lower"]])
    values["L"] = construct("towards", [P(np.array([40.0, 60.0])), values["V1"]])
    # the one evaluator gives what the constructions themselves give
    assert np.allclose(values["V1"].h, vanishing_point([values["upper"], values["lower"]]).h)
    assert np.allclose(values["L"].h, line_towards(P(np.array([40.0, 60.0])), values["V1"]).h)
    # the sides meet on the axis of symmetry v = 60, at u = 40 + 30 / tan(0.15), 200 px beyond the
    # edge windows: 0.05 degrees of edge angle is 0.2 px there
    assert np.allclose(values["V1"].uv, [40 + 30 / np.tan(0.15), 60.0], atol=0.5)
    assert abs(values["L"].h @ [200.0, 60.0, 1.0]) < 0.05


def test_a_rigid_group_predicts_a_hidden_member_from_the_others(rng):
    from tracking.network import RigidGroup

    ref = {k: rng.uniform(100, 300, 2) for k in "abcde"}
    g = RigidGroup(ref)
    a, s, t = np.radians(7.0), 1.03, np.array([4.2, -3.1])
    R = s * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    now = {k: R @ v + t for k, v in ref.items()}
    seen = {k: v for k, v in now.items() if k != "c"}
    pred, why = g.predict(seen)
    assert not why and np.linalg.norm(pred["c"] - now["c"]) < 1e-9
    _, why = g.predict({k: now[k] for k in "ab"})
    assert "at least three" in why
    line = RigidGroup(
        {"a": np.array([0.0, 0.0]), "b": np.array([1.0, 1.0]), "c": np.array([2.0, 2.0]), "d": np.array([0.0, 5.0])}
    )
    _, why = line.predict({k: np.array([float(i), float(i)]) for i, k in enumerate("abc")})
    assert "on one line" in why
