"""The guided floppy insertion in headless Chromium: the page says what to click; the first feature is
picked with real mouse clicks on the camera screens, the rest by the same simulated operator as the
headless demo (through the guide, in the station's loop); the guide builds the constructions, phase 1
goes up a 1 s link a minute after the picks and converges at the mouth, the operator confirms on the
final images, and phase 2 seats the disk, in a world whose disk slipped in the gripper and whose drive
is off its model. Each stage leaves a screenshot (kept where TELESERVO_SHOTS points, for the README).
"""

from __future__ import annotations

import time

import pytest
from screen import click_screen, counted_clicks, guided_floppy_started, serving, shots_dir
from truth import true_world
from waiting import until, wait

from app.demo import floppy
from app.demo.guide import play_phase1
from app.demo.run import FLOPPY_WORLD_ERROR
from app.page.browser import launch
from app.serve import Workstation
from app.session.truth import OperatorEye, seat_error
from app.station import StationConfig
from sim.catalogue import load_catalogue

playwright = pytest.importorskip("playwright.sync_api")

SIZE = (1600, 1000)
SEED = 3


def test_a_new_operator_is_guided_through_the_floppy_insertion(free_port, tmp_path):
    config = StationConfig(scene="floppy", seed=SEED, delay_s=1.0, world_error=FLOPPY_WORLD_ERROR)
    ws = Workstation("127.0.0.1", free_port, config, guided=True)
    shots, st, clicks = shots_dir(tmp_path), ws.station, counted_clicks(ws.guide)
    with serving(ws), playwright.sync_playwright() as p:
        browser = launch(p)
        try:
            page = guided_floppy_started(browser, ws, free_port, SIZE)
            s = st.session
            world = true_world(st)  # where things truly are (the test knows; the page does not)
            cat = load_catalogue()
            eye = OperatorEye(world, cat, SEED)
            cam = next(iter(ws.server.get_clients().values())).camera

            # step 1 by mouse: the disk's side edge in the left image, its match proposed in the right
            sb = floppy.STEPS[0]
            click_screen(page, ws, cam, 0, eye.click(sb.label, "ext_left", sb.along), SIZE, clicks, shots)
            wait(lambda: s.pending is not None, 60, "the proposal")
            page.get_by_text("now the same feature in the right image").first.wait_for(timeout=60000)
            page.screenshot(path=str(shots / "floppy-1-step.png"))
            st.call(lambda: s.undo()).result(10)  # the simulated operator redoes it, looking as it goes
            n_clicks, why = st.call(lambda: play_phase1(ws.guide.guide, s, s.frames.index, eye)).result(120)
            assert not why, why
            assert len(clicks) == 1 and n_clicks <= 15
            st.call(lambda: (ws.guide.refresh(), ws.panel.refresh())).result(30)  # as a button's answer does
            page.get_by_text("phase 1: the disk goes to the slot's mouth").first.wait_for(timeout=60000)
            wait(lambda: "ready" in ws.panel.checks.content, 60, "the checks")
            page.screenshot(path=str(shots / "floppy-2-built.png"))
            # the operator reads the checks for a minute, several times the remote's ring of frames: the
            # frame the picks are on is kept there while the operation is built
            picked_on = s.frames.index
            wait(lambda: (st.link.telemetry or {}).get("held_frame") == picked_on, 60, "the remote to keep the frame")
            time.sleep(60.0)
            assert st.link.telemetry["held_frame"] == picked_on

            page.get_by_role("button", name="dispatch", exact=True).click()
            wait(lambda: any(d.result for d in st.link.operations.values()), 240, "phase 1's result")
            first = next(d.result for d in st.link.operations.values() if d.result)
            # the whole result on a failure: its cycles and error history say where it went wrong
            assert first["status"] == "converged", {k: v for k, v in first.items() if k != "joint_history"}
            time.sleep(1.5)  # the images of the disk at rest at the mouth come down
            page.screenshot(path=str(shots / "floppy-3-at-the-mouth.png"))
            page.get_by_role("button", name="confirm and insert", exact=True).click()
            set_up = until(lambda: ws.guide.guide.stage == "phase 2", 20)
            assert set_up, f"phase 2 not set up: {ws.panel.answer.content}"
            page.get_by_role("button", name="dispatch", exact=True).click()
            wait(lambda: sum(bool(d.result) for d in st.link.operations.values()) == 2, 240, "phase 2's result")
            second = [d.result for d in st.link.operations.values() if d.result][-1]
            assert second["kind"] == "guarded-insertion" and second["status"] == "converged", second
            seat = seat_error(world, cat)
            assert seat.seated, seat
            time.sleep(1.5)
            page.screenshot(path=str(shots / "floppy-4-seated.png"))
        finally:
            browser.close()
