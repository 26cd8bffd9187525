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


def _slot_end_over_front_face(corner: np.ndarray, arm_px: float = 15.0) -> np.ndarray:
    """The floppy slot's left end as the left camera sees it: a dark slot under a bright top face, its lip
    at -12 degrees, its end edge at 61 degrees and only ``arm_px`` long before the slot's front edge, and
    the drive's grey front face below that."""
    lip, end = np.radians(-12.0), np.radians(61.0)
    front = corner + arm_px * np.array([np.cos(end), np.sin(end)])
    below = front + 1.5 * np.array([-np.sin(lip), np.cos(lip)])
    slot = [(corner, lip + np.pi), (corner, end), (front, lip)]
    return convex_image([[(below, lip + np.pi)], slot], size=(64, 64), values=[174.0, 10.0], background=240.0)


def test_a_short_arm_is_found_from_the_click_where_the_harris_point_overshoots_it():
    """Harris puts this corner's point 2 px inside it, and from there the short arm's window reaches past
    the arm's end into the front face: looked for from the click (the session's snap, on the corner), it
    is found to a tenth of a pixel."""
    c = np.array([30.0, 26.0])
    img = _slot_end_over_front_face(c)
    inside = Corner().initialise(img, c + [2.0, 1.0])  # a click where the Harris point is
    assert not inside and "runs" in inside.reason and "away from the direction given" in inside.reason
    corner = Corner(far_arms=True)
    v = corner.initialise(img, c)
    assert v, v.reason
    assert np.linalg.norm(corner.state.point - c) < 0.1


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
# Measured: 31-32 of 65 accepted (the rest rejected with a reason: a thin face seen edge-on, arms too
# short, a vertex's third edge close to an arm), median 0.054 px, RMS 0.064 px, worst 0.13 px over
# three seeds of the click. Before a vertex's third edge joined the fit, the worst was 0.27 px (two
# arms 45 degrees apart). (Which corners are left out, and why: sim/accuracy.py.)
@pytest.fixture(scope="module")
def rendered_corners(world, renderer, catalogue):
    return rendered_corner_errors(world, renderer, catalogue)


def test_rendered_corners_lie_on_their_true_projection(rendered_corners):
    errs = np.array([r[3] for r in rendered_corners if not isinstance(r[3], str)])
    # 16 of the drive's and the ORU's corners (the drive's back corners and one front one are left out,
    # sim/accuracy.py says why)
    assert len(errs) >= 15 and len(errs) >= 0.4 * len(rendered_corners)
    assert np.median(errs) <= 0.08
    assert np.sqrt(np.mean(errs**2)) <= 0.1  # issue 3: 0.15 px
    assert errs.max() <= 0.2  # issue 2: every corner within 0.25 px


def test_every_rejected_corner_says_why(rendered_corners):
    for r in rendered_corners:
        if isinstance(r[3], str):
            assert r[3].startswith("corner") and len(r[3]) > 30, r


def test_a_vertex_third_edge_joins_the_fit(world, renderer, catalogue):
    """The ORU's top back right vertex in the left palm camera (the hand held above the drive, the ORU in
    the palm camera's view): two arms 45 degrees apart alone put the
    corner 0.27 px off; with the third edge through the vertex it lies within 0.15 px."""
    from sim.meters import feature_world
    from sim.render import mujoco_camera

    world.reset("floppy")
    world.place_arm(np.array([-1.249045, -0.117653, 1.525906, 0.0, 1.733339, 0.112312]))  # the hand above the ORU
    cam = mujoco_camera(world.model, world.data, "palm_left")
    img = renderer.render(world.data, "palm_left")
    f = next(f for f in catalogue.of_kind("corner") if f.label == "oru.corner.top_back_right")
    p = cam.project(feature_world(world, f)[0])[0]
    c = Corner()
    assert c.initialise(img, p + [0.5, 0.5])
    assert c.third is not None and len(c.segments) == 3
    assert np.linalg.norm(c.track(img).point - p) <= 0.15


def test_rendered_corner_holds_its_lock_under_a_panning_head_and_is_lost_after_a_jump(world, renderer, catalogue):
    from sim.meters import feature_world
    from sim.render import mujoco_camera

    world.reset("home")
    f = next(f for f in catalogue.of_kind("corner") if f.label == "oru.corner.top_back_left")

    def truth():
        return mujoco_camera(world.model, world.data, "ext_left").project(feature_world(world, f)[0])[0]

    p0 = truth()
    c = Corner()
    v = c.initialise(renderer.render(world.data, "ext_left"), p0 + [1.0, 1.0])
    assert v, v.reason
    pan, errs = 0.0, []
    for _ in range(5):
        pan += np.radians(0.6)
        world.aim_head("left", pan, 0.0)
        world.step(150)
        s = c.track(renderer.render(world.data, "ext_left"))
        assert not s.lost, s.reason
        errs.append(np.linalg.norm(s.point - truth()))
    moved = np.linalg.norm(truth() - p0)
    assert moved > 20.0  # several search ranges in all, 4-5 px a frame (the search is 6 px)
    assert max(errs) <= 0.15, errs
    world.aim_head("left", pan + np.radians(4.0), 0.0)  # about 40 px in one frame: beyond the search
    world.step(300)
    s = c.track(renderer.render(world.data, "ext_left"))
    assert s.lost, f"locked {np.linalg.norm(s.point - truth()):.1f} px from the corner after a jump"
    world.reset("home")
