"""The page's wiring without a browser: clicks reach the session only from the lease's holder, features are
registered and used again from the panel, the scene menu resets both sites over the link, and the
screens map pixels to the 3-D view and back."""

import threading

import cv2
import numpy as np
from truth import remote_started, true_world
from waiting import until

from app.page.screens import PX_M, R_SCREEN, SIZE, Click, clip_segments, pixel_to_world, ray_to_pixel, to_screen
from app.serve import Workstation
from app.station import StationConfig
from tracking.targets import TargetDetector


def test_a_pixel_goes_to_the_screen_and_a_ray_through_it_comes_back_to_the_same_pixel():
    origin = np.array([0.1, 2.5, 0.3])
    uv = np.array([[0.0, 0.0], [639.0, 479.0], [321.37, 17.5]])
    world = pixel_to_world(origin, uv)
    eye = np.array([0.3, 1.2, 0.6])
    for p, want in zip(world, uv, strict=True):
        got = ray_to_pixel(origin, eye, (p - eye) / np.linalg.norm(p - eye))
        assert np.allclose(got, want, atol=1e-9)
    # and where a browser's camera shows it: the centre of its view is what it looks at
    assert np.allclose(to_screen(world[2], eye, world[2], np.radians(50), (1600, 1000)), (800, 500))
    assert ray_to_pixel(origin, eye, np.array([1.0, 0.0, 0.0])) is None  # along the screen: no pixel


def test_segments_are_cut_at_the_image_border_as_opencv_cuts_them():
    rng = np.random.default_rng(7)
    a = rng.uniform(-400, 1000, (500, 2))
    b = a + rng.uniform(-600, 600, (500, 2))
    a0, b0, kept = clip_segments(a, b)
    # OpenCV clips integer segments to a rectangle's pixels: scaled by 100 it is our border to 0.01 px
    scale, w, h = 100, *SIZE
    rect = (-50, -50, w * scale + 1, h * scale + 1)  # from -0.5 to w - 0.5, as our border
    n = 0
    for i in range(len(a)):
        inside, p1, p2 = cv2.clipLine(
            rect, tuple(int(x) for x in np.round(a[i] * scale)), tuple(int(x) for x in np.round(b[i] * scale))
        )
        assert inside == kept[i] or np.linalg.norm(a[i] - b[i]) * scale < 2, i
        if inside and kept[i]:
            got = sorted([tuple(a0[n]), tuple(b0[n])])
            want = sorted([tuple(np.array(p1) / scale), tuple(np.array(p2) / scale)])
            assert np.allclose(got, want, atol=0.05), (got, want)
        n += int(kept[i])
    assert 0 < kept.sum() < len(a)


def test_an_overlay_that_projects_past_its_image_is_drawn_on_the_image_only(free_port):
    import viser

    from app.page.screens import LIFT_M, Screens

    server = viser.ViserServer(host="127.0.0.1", port=free_port)
    try:
        screens = Screens(server, lambda c: None)
        m = (255, 60, 255)
        segs = [
            (np.array([-300.0, 100.0]), np.array([200.0, 100.0]), m),  # leaves on the left
            (np.array([700.0, -50.0]), np.array([900.0, 600.0]), m),  # wholly to the right
            (np.array([100.0, 100.0]), np.array([120.0, 140.0]), m),  # wholly inside
        ]
        screens.draw("ext_right", "model", segs, [(np.array([-80.0, 900.0]), "T7"), (np.array([50.0, 60.0]), "P")])
        lines, *labels = screens.layer("ext_right", "model")
        k = screens.index("ext_right")
        local = (np.asarray(lines.points, float).reshape(-1, 3) - screens.origins[k]) @ R_SCREEN
        uv = local[:, :2] / PX_M - 0.5
        assert len(uv) == 4  # the wholly outside one is gone
        assert uv[:, 0].min() >= -0.5 - 1e-3 and uv[:, 0].max() <= SIZE[0] - 0.5 + 1e-3
        assert uv[:, 1].min() >= -0.5 - 1e-3 and uv[:, 1].max() <= SIZE[1] - 0.5 + 1e-3
        assert np.isclose(uv[:, 0].min(), -0.5, atol=1e-3) and np.allclose(local[:, 2], -LIFT_M, atol=1e-6)
        for h in labels:
            p = (np.asarray(h.position, float) - screens.origins[k]) @ R_SCREEN / PX_M - 0.5
            assert 0 <= p[0] <= SIZE[0] - 1 and 0 <= p[1] <= SIZE[1] - 1
    finally:
        server.stop()


def test_a_redrawn_overlay_moves_its_lines_in_place_and_an_emptied_one_goes(free_port):
    """The predicted hand is redrawn up to 14 times a second: its lines are moved, not made anew, while
    their count holds; another count makes a new node (its geometry has another size)."""
    import viser

    from app.page.screens import LIFT_M, Screens

    server = viser.ViserServer(host="127.0.0.1", port=free_port)
    try:
        screens = Screens(server, lambda c: None)
        red = (255, 0, 0)

        def segs(*uvs):
            return [(np.array(a, float), np.array(b, float), red) for a, b in uvs]

        screens.draw("ext_left", "phantom", segs(((10, 20), (30, 40)), ((0, 0), (5, 5))))
        (lines,) = screens.layer("ext_left", "phantom")
        moved = segs(((11, 21), (31, 41)), ((1, 1), (6, 6)))
        screens.draw("ext_left", "phantom", moved, [(np.array([50.0, 60.0]), "P")])
        again, label = screens.layer("ext_left", "phantom")
        assert again is lines and isinstance(label, viser.LabelHandle)
        want = pixel_to_world(screens.origins[0], np.array([[a, b] for a, b, _ in moved]), LIFT_M)
        assert np.allclose(lines.points, want, atol=1e-6)
        screens.draw("ext_left", "phantom", [*moved, *segs(((7, 7), (9, 9)))])
        (other,) = screens.layer("ext_left", "phantom")
        assert other is not lines and other.points.shape == (3, 2, 3)
        screens.draw("ext_left", "phantom", [])
        assert screens.layer("ext_left", "phantom") == []
        assert "/overlays/left/phantom" not in server.scene._handle_from_node_name
    finally:
        server.stop()


def test_the_lease_registered_features_and_the_scene_menu(free_port):
    ws = Workstation("127.0.0.1", free_port, StationConfig(scene="fixture", delay_s=0.3))
    thread = threading.Thread(target=ws.run, daemon=True)
    thread.start()
    st = ws.station
    try:
        assert until(lambda: st.held_frames(("ext_left", "ext_right")) is not None, 60)
        ws.lease.connect(7)  # browser 7 came first: it holds the lease
        ws.lease.connect(8)
        ws.panel._begin()
        s = st.session
        assert until(lambda: s.operation is not None, 10)
        uv = next(d.centre for d in TargetDetector().detect(s.frames.images["ext_left"]) if d.target_id == 10)
        ws._clicked(Click("ext_left", s.frames.index, float(uv[0]), float(uv[1]), client_id=8))
        assert "browser #7 holds the control lease" in ws.panel.answer.content and s.pending is None
        ws._clicked(Click("ext_left", s.frames.index, float(uv[0]) + 2, float(uv[1]), client_id=7))
        assert until(lambda: s.pending is not None, 10)
        st.call(lambda: s.accept()).result(10)
        ws.panel.reg_feature.value = "P"
        ws.panel.reg_label.value = "plate.P"
        ws.panel._register()
        assert until(lambda: "plate.P" in s.registered and "plate.P" in ws.panel.registered.content, 10)
        ws.panel.kind.value = "alignment"
        ws.panel._begin()
        assert until(lambda: s.operation is not None and s.operation.kind == "alignment", 10)
        ws.panel.reg_use.value = "plate.P"
        ws.panel._use()
        assert until(lambda: "plate.P" in s.features, 10)
        # the scene menu: both sites to the floppy scene, the session's operation dropped
        st.scene("floppy")
        assert until(lambda: any("scene floppy: the site is reset to it" in t for _, t in st.link.notes), 30)
        assert s.operation is None and s.scene == "floppy"
    finally:
        ws.close()
        thread.join(timeout=10)


def test_the_guided_floppy_takes_the_clicks_while_it_asks_for_picks(free_port):
    from app.demo import floppy
    from app.session.truth import OperatorEye
    from sim.catalogue import load_catalogue

    ws = Workstation("127.0.0.1", free_port, StationConfig(scene="floppy", delay_s=0.3), guided=True)
    thread = threading.Thread(target=ws.run, daemon=True)
    thread.start()
    st = ws.station
    try:
        assert until(lambda: st.held_frames(("ext_left", "ext_right")) is not None and remote_started(st), 60)
        ws.lease.connect(7)
        assert not ws.guide.wants_clicks
        ws.guide._start()
        assert until(lambda: ws.guide.wants_clicks, 10)
        assert until(lambda: "step 1 of 8" in ws.guide.prompt.content, 5)
        s = st.session
        eye = OperatorEye(true_world(st), load_catalogue(), 0)  # a test may look at the truth
        sb = floppy.STEPS[0]
        ws._clicked(Click("ext_right", s.frames.index, *eye.click(sb.label, "ext_right"), client_id=7))
        assert until(lambda: "left image first" in ws.panel.answer.content, 10)
        ws._clicked(Click("ext_left", s.frames.index, *eye.click(sb.label, "ext_left"), client_id=7))
        assert until(lambda: s.pending is not None, 10)  # the guide's pick: named, as an edge
        assert s.pending_pick.type == "edge"
        # the prompt follows on the page's own thread, a moment after the pick (it lagged once under load)
        assert until(lambda: "now the same feature in the right image" in ws.guide.prompt.content, 5)
    finally:
        ws.close()
        thread.join(timeout=10)
