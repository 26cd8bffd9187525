"""An overlay moved in place moves in the browser: the predicted hand's lines keep their node and get
new points each redraw, and headless Chromium draws them where the new points are."""

from __future__ import annotations

import time

import numpy as np
import pytest
import viser

from app.page.browser import launch
from app.page.screens import Screens, pixel_to_world, to_screen

playwright = pytest.importorskip("playwright.sync_api")

SIZE = (1600, 1000)


def _red_rows(page) -> np.ndarray:
    import cv2

    im = cv2.imdecode(np.frombuffer(page.screenshot(), np.uint8), cv2.IMREAD_COLOR)
    red = (im[:, :, 2] > 200) & (im[:, :, 1] < 80) & (im[:, :, 0] < 80)
    red[:, :400] = False  # the world axes' red arrow sits in the bottom-left corner
    return np.nonzero(red)[0]


def test_lines_moved_in_place_are_drawn_where_they_now_are(free_port):
    server = viser.ViserServer(host="127.0.0.1", port=free_port)
    screens = Screens(server, lambda c: None)
    server.on_client_connect(screens.view)

    def lines(v: float) -> list:
        return [(np.array([300.0, v + dv]), np.array([600.0, v + dv]), (255, 0, 0)) for dv in (0.0, 8.0)]

    try:
        screens.draw("ext_left", "phantom", lines(100.0))
        node = screens._layers[(0, "phantom")][0]
        with playwright.sync_playwright() as p:
            browser = launch(p)
            try:
                page = browser.new_page(viewport={"width": SIZE[0], "height": SIZE[1]})
                page.goto(f"http://127.0.0.1:{free_port}/")
                end = time.monotonic() + 60
                while not len(rows := _red_rows(page)) and time.monotonic() < end:
                    time.sleep(0.5)
                cam = next(iter(server.get_clients().values())).camera
                where = lambda v: to_screen(  # noqa: E731
                    pixel_to_world(screens.origins[0], np.array([[450.0, v]]))[0],
                    cam.position,
                    cam.look_at,
                    cam.fov,
                    SIZE,
                )[1]
                assert abs(np.median(rows) - where(104.0)) < 4, (np.median(rows), where(104.0))
                screens.draw("ext_left", "phantom", lines(300.0))
                assert screens._layers[(0, "phantom")][0] is node  # the same node, new points
                end = time.monotonic() + 30
                while abs(np.median(rows) - where(304.0)) >= 4 and time.monotonic() < end:
                    time.sleep(0.5)
                    rows = _red_rows(page)
                assert abs(np.median(rows) - where(304.0)) < 4, (np.median(rows), where(304.0))
            finally:
                browser.close()
    finally:
        server.stop()
