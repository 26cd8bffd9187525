"""Corners: two edges and their intersection, on synthetic and rendered images."""

import numpy as np
import pytest
from synthetic import convex_image

from sim.accuracy import rendered_corner_errors
from tracking.corners import Corner


def wedge(vertex, a1, a2, size=(160, 120)):
    """A bright wedge with its vertex at ``vertex`` between the directions a1 and a2 (a2 > a1)."""
    v = np.asarray(vertex, float)
    return convex_image([[(v, a1), (v, a2 + np.pi)]], size)


def test_synthetic_corner_is_the_intersection_to_hundredths_of_a_pixel(rng):
    errs = []
    for _ in range(30):
        v = np.array([80.0, 60.0]) + rng.uniform(-3, 3, 2)
        a1 = rng.uniform(0, 2 * np.pi)
        a2 = a1 + np.radians(rng.uniform(50, 130))
        c = Corner()
        verdict = c.initialise(wedge(v, a1, a2), v + rng.uniform(-3, 3, 2))
        assert verdict, verdict.reason
        errs.append(np.linalg.norm(c.track(wedge(v, a1, a2)).point - v))
    assert max(errs) <= 0.05


def test_corner_follows_motion_and_reseeds_its_edges():
    v = np.array([70.0, 55.0])
    c = Corner()
    assert c.initialise(wedge(v, 0.3, 1.8), v + 2.0)
    for step in ([3.0, 2.0], [-4.0, 1.5], [2.5, -3.5]):
        v = v + step
        s = c.track(wedge(v, 0.3, 1.8))
        assert not s.lost, s.reason
        assert np.linalg.norm(s.point - v) < 0.05
        # down-link: each edge window sits on its own arm, a fixed distance from the vertex
        for e, arm in zip(c.edges, s.arms, strict=True):
            d = np.array([np.cos(arm), np.sin(arm)])
            assert (e.window.centre - s.point) @ d == pytest.approx(c.gap + c.geometry.length / 2, abs=0.5)


def test_click_far_from_any_corner_is_rejected():
    v = Corner().initialise(wedge([20.0, 20.0], 0.3, 1.8), np.array([120.0, 90.0]))
    assert not v and "no corner within 12 px of the click" in v.reason


def test_click_on_a_straight_edge_is_not_a_corner():
    img = convex_image([[(np.array([0.0, 60.0]), 0.0)]])
    v = Corner().initialise(img, np.array([80.0, 60.0]))
    assert not v and ("no corner" in v.reason or "fewer than two edges" in v.reason)


def test_occluded_corner_is_lost():
    v = np.array([80.0, 60.0])
    c = Corner()
    img = wedge(v, 0.3, 1.8)
    assert c.initialise(img, v)
    img = img.copy()
    img[40:100, 60:110] = 60
    assert c.track(img).lost


# Box corners of the drive and the ORU, clicked within 1.5 px, on the 12 views of the three scenarios.
# Measured: 34 of 65 accepted (the rest rejected with a reason: a thin face seen edge-on, arms too
# short, a vertex's third edge close to an arm), median 0.07 px, RMS 0.08 px, worst 0.18-0.27 px
# depending on where the click falls. (Which corners are left out, and why: sim/accuracy.py.)
@pytest.fixture(scope="module")
def rendered_corners(world, renderer, catalogue):
    return rendered_corner_errors(world, renderer, catalogue)


def test_rendered_corners_lie_on_their_true_projection(rendered_corners):
    errs = np.array([r[3] for r in rendered_corners if not isinstance(r[3], str)])
    assert len(errs) >= 25 and len(errs) >= 0.4 * len(rendered_corners)
    assert np.median(errs) <= 0.1
    assert np.sqrt(np.mean(errs**2)) <= 0.15
    assert errs.max() <= 0.3


def test_every_rejected_corner_says_why(rendered_corners):
    for r in rendered_corners:
        if isinstance(r[3], str):
            assert r[3].startswith("corner") and len(r[3]) > 30, r
