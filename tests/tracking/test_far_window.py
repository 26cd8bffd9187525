"""A corner at the far end of an edge from its click: a second window beside it (``FarWindow``)
gives the edge's line from two places, where one window's angle error, extrapolated, misses it."""

import numpy as np
from synthetic import convex_image

from tracking.edges import EdgeSegment
from tracking.network import EdgeAnchor, FarWindow, Value, intersection


def _plate(corner: np.ndarray, tilt: float) -> np.ndarray:
    """A bright plate 150 x 60 px on a dark ground, its top edge tilted by ``tilt``, its top-left
    corner at ``corner``."""
    d = np.array([np.cos(tilt), np.sin(tilt)])
    n = np.array([-d[1], d[0]])
    far = corner + 150 * d + 60 * n
    sides = [(corner, np.pi + tilt), (corner, np.pi / 2 + tilt), (far, tilt), (far, -np.pi / 2 + tilt)]
    return convex_image([[(np.asarray(p, float), a) for p, a in sides]], size=(240, 120))


def _corner_errors(with_far: bool, draws: int = 12) -> np.ndarray:
    rng = np.random.default_rng(4)
    corner, tilt = np.array([40.3, 30.6]), np.radians(4.0)
    clean = _plate(corner, tilt).astype(float)
    d = np.array([np.cos(tilt), np.sin(tilt)])
    out = []
    for _ in range(draws):
        img = np.clip(clean + rng.normal(0, 10, clean.shape), 0, 255).astype(np.uint8)
        top, left = EdgeSegment(name="top"), EdgeSegment(name="left")
        # the top edge clicked near its right end, 120 px from the corner; the left edge near it
        assert top.initialise(img, corner + 120 * d, tilt)
        assert left.initialise(img, corner + 30 * np.array([-d[1], d[0]]), tilt + np.pi / 2)
        line = top.state.line
        if with_far:
            meet = intersection(Value("line", line), Value("line", left.state.line)).h
            at = FarWindow.place(top.state.point, [meet[:2] / meet[2]], top.geometry.length)
            assert at is not None and np.linalg.norm(at - corner) < 20
            far = EdgeSegment(top.geometry, name="top (far)")
            assert far.initialise(img, at, tilt) and far.polarity == top.polarity
            line = FarWindow.line(top.state.point, far.state.point, top.state.line)
            assert line[:2] @ top.state.line[:2] > 0  # signed as the clicked window's line
        m = intersection(Value("line", line), Value("line", left.state.line)).h
        out.append(float(np.linalg.norm(m[:2] / m[2] - corner)))
    return np.array(out)


def test_a_far_window_puts_the_far_corner_where_one_window_misses_it():
    one, two = _corner_errors(False), _corner_errors(True)
    rms_one, rms_two = float(np.sqrt(np.mean(one**2))), float(np.sqrt(np.mean(two**2)))
    assert rms_two < 0.5 * rms_one, (rms_one, rms_two)
    assert rms_two < 0.3


def test_no_far_window_when_the_corner_is_near_the_click():
    # 30 px from the corner: the far window would overlap the clicked one's 20 rows
    assert FarWindow.place(np.array([70.0, 40.0]), [np.array([40.0, 40.0])], 20) is None
    # of two corners, the far window goes beside the farther one, towards the click
    at = FarWindow.place(np.array([70.0, 40.0]), [np.array([60.0, 40.0]), np.array([170.0, 40.0])], 20)
    assert at is not None and np.allclose(at, [154.0, 40.0])


def test_the_far_window_follows_its_corner_along_the_edge():
    """Kept by its own anchor, it stays beside the corner as the plate slides along its edge."""
    corner, tilt = np.array([40.3, 30.6]), 0.0
    img = _plate(corner, tilt)
    top = EdgeSegment(name="top")
    assert top.initialise(img, corner + [120.0, 0.0], tilt)
    at = FarWindow.place(top.state.point, [corner], top.geometry.length)
    far = EdgeSegment(top.geometry, name="top (far)")
    assert far.initialise(img, at, tilt)
    anchor = EdgeAnchor(far.window.centre, corner)
    for _ in range(10):
        corner = corner + [-2.0, 0.5]
        img = _plate(corner, tilt)
        s = far.track(img)
        assert not s.lost
        far.predict(anchor.place(s.direction, corner))
    assert abs(float(np.linalg.norm(far.window.centre - corner)) - anchor.distance) < 0.5
