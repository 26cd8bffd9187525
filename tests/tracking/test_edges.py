"""Edge segments on synthetic and rendered images: accuracy, lock, loss, and the reasons for a reject."""

import numpy as np
import pytest
from synthetic import convex_image, half_plane

from sim.accuracy import line_error, rendered_edge_errors
from tracking.edges import EdgeGeometry, EdgeSegment, track_edges
from tracking.window import to_grey


def test_synthetic_edges_are_located_to_hundredths_of_a_pixel(rng):
    errs = []
    for _ in range(60):
        p = np.array([80.0, 60.0]) + rng.uniform(-5, 5, 2)
        a = rng.uniform(0, 2 * np.pi)
        d = np.array([np.cos(a), np.sin(a)])
        n = np.array([-d[1], d[0]])
        e = EdgeSegment()
        img = half_plane(p, a)
        v = e.initialise(img, p + rng.uniform(-4, 4) * n + rng.uniform(-3, 3) * d, a + np.radians(rng.uniform(-5, 5)))
        assert v, v.reason
        errs.append(line_error(e.track(img), p, d))
    pos, ang = np.array(errs).T
    # the images themselves are exact to 1/32 px (16 x 16 area samples, 8-bit grey)
    assert pos.max() <= 0.03
    assert np.sqrt(np.mean(ang**2)) <= 0.05 and ang.max() <= 0.2


def test_polarity_is_kept_and_an_opposite_edge_does_not_capture():
    # a bright bar 12 px wide: its two sides have opposite polarity
    img = convex_image([[(np.array([0, 54.0]), np.pi), (np.array([0, 66.0]), 0.0)]])
    e = EdgeSegment()
    assert e.initialise(img, np.array([80.0, 55.0]), 0.0)
    top = e.polarity
    img2 = convex_image([[(np.array([0, 58.0]), np.pi), (np.array([0, 70.0]), 0.0)]])
    s = e.track(img2)
    assert not s.lost and abs(s.point[1] - 58.0) < 0.03 and e.polarity == top


def test_lock_is_held_up_to_the_search_range_and_lost_beyond_it():
    e = EdgeSegment(EdgeGeometry(search=10))
    p = np.array([80.0, 60.0])
    a = np.radians(80.0)
    d = np.array([np.cos(a), np.sin(a)])
    n = np.array([-d[1], d[0]])
    assert e.initialise(half_plane(p, a), p, a)
    for step in (3.0, -6.5, 8.7, -8.9):
        p = p + step * n
        s = e.track(half_plane(p, a))
        assert not s.lost, s.reason
        assert line_error(s, p, d)[0] < 0.03
    s = e.track(half_plane(p + 14.0 * n, a))
    assert s.lost and "lost" in s.reason


def test_occlusion_is_reported_as_loss_not_a_wrong_lock():
    p = np.array([80.0, 60.0])
    e = EdgeSegment()
    img = half_plane(p, 0.3)
    assert e.initialise(img, p, 0.3)
    img = img.copy()
    img[40:80, 60:100] = 130  # a grey occluder over the whole window
    s = e.track(img)
    assert s.lost and "contrast fell" in s.reason


def test_an_edge_brightening_over_a_darkening_background_is_held():
    # the disk's lead edge passing over the slot: the same edge, its contrast doubling over frames
    # (112 to 224 in 12 frames on a held-out floppy seed, where the old check called it another edge)
    e = EdgeSegment()
    v = 60.0
    img = convex_image([[(np.array([0, v]), 0.0)]], values=[230], background=120)
    assert e.initialise(img, np.array([80.0, v]), 0.0)
    first = e.reference_contrast
    for bg in np.linspace(112, 0, 15):
        v += 0.5
        s = e.track(convex_image([[(np.array([0, v]), 0.0)]], values=[230], background=float(bg)))
        assert not s.lost, s.reason
        assert abs(s.point[1] - v) < 0.05
    assert abs(s.contrast) > 2.0 * first


def test_a_stronger_edge_taking_the_rows_in_one_frame_is_a_capture():
    e = EdgeSegment()
    assert e.initialise(convex_image([[(np.array([0, 60.0]), 0.0)]], values=[120]), np.array([80.0, 60.0]), 0.0)
    # a step of 130 grey levels appears 4 px beside the tracked one of 60, same polarity
    img = convex_image([[(np.array([0, 60.0]), 0.0)], [(np.array([0, 56.0]), 0.0)]], values=[120, 250])
    s = e.track(img)
    assert s.lost and "contrast jumped from 60 to" in s.reason and "in one frame" in s.reason


def test_an_edge_seen_along_part_of_its_window_is_held_and_the_window_slides_to_it():
    # the disk's side edge over the drive's face of its own grey: only some rows still see it
    def image(v: float, seen_from_u: float) -> np.ndarray:
        img = half_plane(np.array([0.0, v]), 0.0).copy()
        img[: int(v) + 1, : int(seen_from_u)] = 60  # the bright side as dark as the background there
        return img

    e = EdgeSegment()
    v = 60.0
    assert e.initialise(half_plane(np.array([0.0, v]), 0.0), np.array([80.0, v]), 0.0)
    u0 = e.window.centre[0]
    for _ in range(4):  # the window's 20 rows run along u from 70 to 89: 8 of them see the edge
        v += 1.0
        s = e.track(image(v, 82))
        assert not s.lost, s.reason
        assert abs(s.point[1] - v) < 0.05 and abs(np.sin(s.angle)) < 0.01
    assert e.window.centre[0] > u0 + 5  # moved onto the part seen
    assert s.quality >= 0.7  # where 14 of its rows see the edge, and there it stays
    e2 = EdgeSegment()
    assert e2.initialise(half_plane(np.array([0.0, 60.0]), 0.0), np.array([80.0, 60.0]), 0.0)
    s = e2.track(image(60.0, 86))  # 5 rows of 20
    assert s.lost and "only 25% of rows see the edge" in s.reason


def test_a_broken_edge_still_tracks():
    p = np.array([80.0, 60.0])
    a = np.radians(95.0)
    img = half_plane(p, a).copy()
    img[55:61, :] = 130  # a gap across 6 of the window's 20 rows
    e = EdgeSegment()
    assert e.initialise(img, p + np.array([2.0, 0.0]), a)
    s = e.track(img)
    assert not s.lost and s.quality < 0.8
    assert line_error(s, p, np.array([np.cos(a), np.sin(a)]))[0] < 0.05


def test_click_on_a_flat_region_is_rejected_with_the_contrast_found():
    v = EdgeSegment().initialise(half_plane(np.array([80.0, 10.0]), 0.0), np.array([80.0, 80.0]), 0.0)
    assert not v and "no edge with contrast above 12 grey levels within 10 px" in v.reason


def test_a_second_parallel_edge_close_by_is_rejected_as_ambiguous():
    # two steps 5 px apart: 60 -> 130 -> 200
    img = convex_image([[(np.array([0, 62.5]), 0.0)], [(np.array([0, 57.5]), 0.0)]], values=[130, 200])
    v = EdgeSegment().initialise(img, np.array([80.0, 60.0]), 0.0)
    assert not v and "a second parallel edge 5 px away" in v.reason


def test_batched_tracking_equals_one_at_a_time(rng):
    # a bright wedge: below a line at 0.2 rad and left of one at 1.9 rad
    img = convex_image([[(np.array([40.0, 30.0]), 0.2 + np.pi), (np.array([120.0, 40.0]), 1.9 + np.pi)]])
    a = [EdgeSegment() for _ in range(2)]
    b = [EdgeSegment() for _ in range(2)]
    for es in (a, b):
        assert es[0].initialise(img, np.array([70.0, 37.0]), 0.2)
        assert es[1].initialise(img, np.array([110.0, 70.0]), 1.9)
    batched = track_edges(to_grey(img), a)
    for s, e in zip(batched, b, strict=True):
        one = e.track(img)
        assert np.allclose(s.point, one.point) and s.angle == pytest.approx(one.angle)


# Measured on the three scenarios' 12 views, 40-row windows (mask 7, search 10) placed wholly on the
# visible part of the drive's and the ORU's edges, clicks 3 px and 3 degrees off (59 windows): position
# RMS 0.023 px, angle RMS 0.042 degrees. The renders are not antialiased (see sim/render.py), so a
# 20-row window sees one or two pixel steps of a near-vertical edge: its angle is good to ~0.3 deg.
@pytest.fixture(scope="module")
def rendered_edges(world, renderer, catalogue):
    return rendered_edge_errors(world, renderer, catalogue, EdgeGeometry(length=40))


def test_rendered_edges_lie_on_their_true_projection(rendered_edges):
    accepted = [r for r in rendered_edges if not isinstance(r[4], str)]
    # the drive's busiest edges are left out (sim/accuracy.py says why)
    assert len(accepted) >= 25 and len(accepted) >= 0.45 * len(rendered_edges)
    pos, ang = np.array([r[4] for r in accepted]).T
    assert np.sqrt(np.mean(pos**2)) <= 0.1
    assert np.sqrt(np.mean(ang**2)) <= 0.1
    worst = max(accepted, key=lambda r: r[4][0])
    assert worst[4][0] <= 0.25, worst


def test_a_click_snaps_to_the_nearest_edge_in_any_direction(rng):
    for _ in range(20):
        p = np.array([80.0, 60.0]) + rng.uniform(-4, 4, 2)
        a = rng.uniform(0, 2 * np.pi)
        d = np.array([np.cos(a), np.sin(a)])
        img = half_plane(p, a)
        e = EdgeSegment()
        v = e.at_click(img, p + rng.uniform(-8, 8) * np.array([-d[1], d[0]]))
        assert v, v.reason
        assert line_error(e.track(img), p, d)[0] < 0.03


def test_a_click_far_from_any_edge_gets_the_radius_in_its_reason():
    v = EdgeSegment().at_click(half_plane(np.array([80.0, 10.0]), 0.0), np.array([80.0, 60.0]))
    assert not v and "no edge with contrast above 12 grey levels within 12 px of the click" in v.reason


def test_a_rendered_edge_is_held_while_the_camera_pans_and_lost_when_it_jumps(world, renderer, catalogue):
    from sim.meters import feature_world
    from sim.render import mujoco_camera

    world.reset("home")
    f = catalogue["drive.edge.side_back_right"]

    def truth():
        cam = mujoco_camera(world.model, world.data, "ext_right")
        P, _ = feature_world(world, f)
        uv = cam.project(P)
        return uv[0] + 0.5 * (uv[1] - uv[0]), (uv[1] - uv[0]) / np.linalg.norm(uv[1] - uv[0])

    p, d = truth()
    e = EdgeSegment(EdgeGeometry(length=40))
    assert e.initialise(renderer.render(world.data, "ext_right"), p, np.arctan2(d[1], d[0]))
    moved = 0.0
    for k in range(1, 5):
        world.aim_head("right", -np.radians(0.6 * k), 0.0)
        world.step(150)
        p1, d = truth()
        moved = max(moved, abs((p1 - p) @ np.array([-d[1], d[0]])))
        s = e.track(renderer.render(world.data, "ext_right"))
        assert not s.lost, s.reason
        assert line_error(s, p1, d)[0] < 0.1
    assert moved > 10.0  # it moved across itself by more than the search range in all
    world.aim_head("right", -np.radians(6.0), 0.0)  # a jump of ~30 px in one frame
    world.step(600)
    s = e.track(renderer.render(world.data, "ext_right"))
    p2, d = truth()
    assert line_error(e.state, p2, d)[0] > 20.0  # it really jumped beyond the +-10 px search...
    assert s.lost and "lost" in s.reason  # ...and the tracker says so instead of locking elsewhere
    world.reset("floppy")


def test_windows_of_two_geometries_in_two_images_fit_together_as_they_would_apart():
    """track_edges_in fits every geometry's lines in one go, rows padded to the longest window."""
    from tracking.edges import track_edges_in

    img = convex_image([[(np.array([40.0, 30.0]), 0.2 + np.pi), (np.array([120.0, 40.0]), 1.9 + np.pi)]])
    other = np.ascontiguousarray(np.roll(img, (3, -2), axis=(0, 1)))
    short = EdgeGeometry(length=14, search=6, mask=5)

    def segments():
        out = []
        for im in (img, other):
            es = [EdgeSegment(), EdgeSegment(short)]
            assert es[0].initialise(im, np.array([70.0, 37.0]), 0.2)
            assert es[1].initialise(im, np.array([110.0, 70.0]), 1.9)
            out.append(es)
        return out

    together, apart = segments(), segments()
    states = track_edges_in([(to_grey(img), together[0]), (to_grey(other), together[1])])
    for im, es, got in zip((img, other), apart, states, strict=True):
        for e, s in zip(es, got, strict=True):
            one = e.track(im)
            assert not s.lost and np.allclose(s.point, one.point, atol=1e-9)
            assert s.angle == pytest.approx(one.angle, abs=1e-12)
