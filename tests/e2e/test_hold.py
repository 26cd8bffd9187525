"""The hold-to-move handle in a real browser: the operator grabs the gizmo's z arrow under the screens with
the mouse and pulls it up; the hand rises while it is held and stops once it is let go."""

from __future__ import annotations

import time

import numpy as np
import pytest
from screen import serving, shots_dir
from truth import true_world
from waiting import wait

from app.page.browser import launch
from app.page.deadman import HELD_COMMAND_S, HOLD_S, SCALE_M
from app.page.screens import to_screen
from app.serve import Workstation
from app.station import StationConfig
from sim.remote_process import MAX_HOLD_S

playwright = pytest.importorskip("playwright.sync_api")

SIZE = (1600, 1000)
DELAY_S = 0.3


def _opened(browser, ws: Workstation, port: int):
    """The page open, drawn and taking input (its panel up), with the remote's telemetry coming."""
    page = browser.new_page(viewport={"width": SIZE[0], "height": SIZE[1]})
    page.goto(f"http://127.0.0.1:{port}/")
    wait(lambda: ws.station.link.telemetry is not None and ws.server.get_clients(), 60, "telemetry and the page")
    page.get_by_text("begin on the images now").wait_for(timeout=60000)
    return page


def test_the_hand_moves_while_the_handle_is_held_and_stops_when_it_is_let_go(free_port, tmp_path):
    ws = Workstation("127.0.0.1", free_port, StationConfig(scene="home", delay_s=DELAY_S))
    shots = shots_dir(tmp_path)
    with serving(ws), playwright.sync_playwright() as p:
        browser = launch(p)
        try:
            page = _opened(browser, ws, free_port)
            wait(lambda: ws._shown.get("ext_left", ("",))[0] == "live", 60, "the first images on the screens")
            world = true_world(ws.station)  # the true hand, to measure (the page never reads it)
            client = next(iter(ws.server.get_clients().values()))
            at = np.array(ws.hold.handle.position)
            page.screenshot(path=str(shots / "hold-1-handle.png"))
            z0 = world.body_pose("palm")[0][2]
            for _ in range(3):  # as an operator does, grab again if the first grab slipped
                # the z arrow's head (its thin shaft is easy to miss), where the view shows it now (a
                # grab that slipped turns the view)
                cam = client.camera
                grab = to_screen(at + [0.0, 0.0, 0.9 * SCALE_M], cam.position, cam.look_at, cam.fov, SIZE)
                page.mouse.move(float(grab[0]), float(grab[1]))
                # a hand rests on the arrow before it grabs: the page's software WebGL under load takes a
                # frame or more to see the pointer over it (the grab slipped in CI's full run without it)
                page.wait_for_timeout(400)
                page.mouse.down()
                for k in range(1, 11):  # pulled up 60 px on the screen, in steps as a hand does
                    page.mouse.move(float(grab[0]), float(grab[1]) - 6.0 * k)
                    page.wait_for_timeout(30)
                try:
                    wait(lambda: ws.hold.held, 8, "the grab to reach the workstation")
                    break
                except AssertionError:
                    page.mouse.up()
            assert ws.hold.held, "three grabs of the handle's z arrow, none reached the workstation"
            wait(lambda: world.body_pose("palm")[0][2] > z0 + 0.003, 10, "the hand to rise 3 mm while held")
            page.screenshot(path=str(shots / "hold-2-pulled.png"))
            page.mouse.up()
            wait(lambda: not ws.hold.held, 5, "the release to reach the workstation")
            # the stop flies up the link and the last command runs out: then nothing moves
            time.sleep(DELAY_S + HOLD_S + 0.5)
            z1 = world.body_pose("palm")[0][2]
            time.sleep(1.0)
            assert abs(world.body_pose("palm")[0][2] - z1) < 2e-4  # still, to 0.2 mm over a second
            assert z1 > z0 + 0.003
        finally:
            browser.close()


def test_the_hand_moves_while_a_move_button_is_held_down_and_stops_when_it_is_let_go(free_port):
    ws = Workstation("127.0.0.1", free_port, StationConfig(scene="home", delay_s=DELAY_S))
    with serving(ws), playwright.sync_playwright() as p:
        browser = launch(p)
        try:
            page = _opened(browser, ws, free_port)
            world = true_world(ws.station)  # the true hand, to measure (the page never reads it)
            z0 = world.body_pose("palm")[0][2]
            button = page.get_by_role("button", name="move +", exact=True)
            button.scroll_into_view_if_needed()
            button.hover()
            page.mouse.down()  # held, as a finger holds it: up along z at the panel's 10 mm/s
            wait(lambda: world.body_pose("palm")[0][2] > z0 + 0.003, 10, "the hand to rise 3 mm while held")
            time.sleep(1.0)
            page.mouse.up()
            risen = world.body_pose("palm")[0][2] - z0
            # the last tick's command lasts two ticks and flies the uplink's delay; the remote takes it up
            # at its next cycle and holds a cycle's command for the cycle (a loaded machine's cycle up to
            # MAX_HOLD_S): then nothing moves
            time.sleep(HELD_COMMAND_S + DELAY_S + 2 * MAX_HOLD_S)
            z1 = world.body_pose("palm")[0][2]
            time.sleep(1.0)
            assert abs(world.body_pose("palm")[0][2] - z1) < 2e-4, "still moving after the release"
            # it moved for as long as it was held: over a second at 10 mm/s more, not a 0.4 s pulse
            assert risen > 0.008, risen
        finally:
            browser.close()
