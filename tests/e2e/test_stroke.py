"""A stroke drawn with the mouse along an edge on a camera screen, in headless Chromium: the drag's
start and end come back as a stroke, and the edge it ran along is picked (the view holds still)."""

from __future__ import annotations

import numpy as np
import pytest
from screen import counted_clicks, guided_floppy_started, screen_xy, serving, shots_dir
from truth import true_world
from waiting import wait

from app.demo import floppy
from app.demo.guide import LEFT
from app.demo.run import FLOPPY_WORLD_ERROR
from app.page.browser import launch
from app.serve import Workstation
from app.session.truth import OperatorEye
from app.station import StationConfig
from sim.catalogue import load_catalogue

playwright = pytest.importorskip("playwright.sync_api")

SIZE = (1600, 1000)
SEED = 3


def test_a_drag_along_an_edge_on_a_camera_screen_picks_that_edge(free_port, tmp_path):
    config = StationConfig(scene="floppy", seed=SEED, delay_s=0.5, world_error=FLOPPY_WORLD_ERROR)
    ws = Workstation("127.0.0.1", free_port, config, guided=True)
    shots, st, clicks = shots_dir(tmp_path), ws.station, counted_clicks(ws.guide)
    with serving(ws), playwright.sync_playwright() as p:
        browser = launch(p)
        try:
            page = guided_floppy_started(browser, ws, free_port, SIZE)
            s = st.session
            eye = OperatorEye(true_world(st), load_catalogue(), SEED, jitter_px=0.0)
            cam = next(iter(ws.server.get_clients().values())).camera
            before = (tuple(cam.position), tuple(cam.look_at))
            sb = floppy.STEPS[0]
            a = screen_xy(ws, cam, 0, eye.click(sb.label, LEFT, sb.along - 0.12), SIZE)
            b = screen_xy(ws, cam, 0, eye.click(sb.label, LEFT, sb.along + 0.12), SIZE)
            page.mouse.move(*a)
            page.wait_for_timeout(300)
            page.mouse.down()
            for t in np.linspace(0.0, 1.0, 15)[1:]:  # drawn along it as a hand does, in steps
                page.mouse.move(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
                page.wait_for_timeout(40)
            page.mouse.up()
            wait(lambda: clicks and clicks[-1].to is not None, 60, "the stroke to reach the session")
            wait(lambda: s.pending_pick is not None, 60, "the stroke's pick")
            page.screenshot(path=str(shots / "stroke-sb.png"))
            got = s.pending_pick
            assert got.type == "edge" and eye.sees(sb.label, LEFT, got), got.describe()
            c = clicks[-1]
            # the stroke came back as drawn: its ends on the edge to a few pixels, its length as dragged
            want = [np.array(eye.click(sb.label, LEFT, sb.along + d)) for d in (-0.12, 0.12)]
            assert np.linalg.norm(np.array([c.u, c.v]) - want[0]) < 6.0
            assert np.linalg.norm(np.array(c.to) - want[1]) < 6.0
            after = next(iter(ws.server.get_clients().values())).camera
            assert np.allclose(after.position, before[0], atol=1e-4) and np.allclose(
                after.look_at, before[1], atol=1e-4
            )
        finally:
            browser.close()
