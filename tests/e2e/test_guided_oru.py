"""The guided ORU grasp in headless Chromium: the hand sent above where the model has the ORU, the
grasp's first edge clicked with the mouse on the left palm screen, the rest by the headless demo's
simulated operator through the same guide, then dispatch and the approach button pressed as an operator
holds it, until the remote has touched down, closed and lifted the ORU, in a world whose ORU is 20 mm
and 5 degrees off its model. Each stage leaves a screenshot (kept where TELESERVO_SHOTS points)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from screen import click_screen, counted_clicks, serving, shots_dir
from truth import remote_started, true_world
from waiting import until, wait

from app.demo import oru
from app.page.browser import launch
from app.serve import Workstation
from app.session.truth import OperatorEye, oru_pose
from app.station import StationConfig
from servo.site import ARM_JOINTS
from sim.catalogue import load_catalogue

playwright = pytest.importorskip("playwright.sync_api")

SIZE = (1600, 1000)
SEED = 2


def test_a_new_operator_is_guided_through_the_oru_grasp(free_port, tmp_path):
    config = StationConfig(scene="oru", seed=SEED, delay_s=1.0, world_error=oru.ORU_WORLD_ERROR)
    ws = Workstation("127.0.0.1", free_port, config)
    shots, st, clicks = shots_dir(tmp_path), ws.station, counted_clicks(ws.oru_guide)
    with serving(ws), playwright.sync_playwright() as p:
        browser = launch(p)
        try:
            page = browser.new_page(viewport={"width": SIZE[0], "height": SIZE[1]})
            page.goto(f"http://127.0.0.1:{free_port}/")
            button = page.get_by_role("button", name="hand above the ORU (the model's)", exact=True)
            button.wait_for(timeout=60000)
            wait(lambda: st.link.telemetry is not None and remote_started(st), 60, "telemetry")
            wait(lambda: ws.server.get_clients(), 60, "the browser's connection")
            q = oru.start_joints(st.local, st.believed.kinematics, st.link.telemetry["joints"])
            button.click()

            def there() -> bool:
                t = st.link.telemetry
                return np.abs(np.array([t["joints"][j] for j in ARM_JOINTS]) - q).max() < 2e-4

            wait(there, 90, "the hand above the ORU")
            # its images at rest come down a link's delay and a frame later (later on a loaded machine,
            # whose remote draws fewer frames a second): an operator presses again on the refusal
            for _ in range(6):
                time.sleep(2.5)
                page.get_by_role("button", name="start the grasp", exact=True).click()
                if until(lambda: ws.oru_guide.wants_clicks, 10):
                    break
            assert ws.oru_guide.wants_clicks, "the guide did not start on six presses"
            page.get_by_text("step 1 of 4").first.wait_for(timeout=60000)
            s = st.session
            world = true_world(st)  # where things truly are (the test knows; the page does not)
            eye = OperatorEye(world, load_catalogue(), SEED, jitter_px=1.0)
            cam = next(iter(ws.server.get_clients().values())).camera
            _, label, _, places = oru.STEPS[0]
            click_screen(page, ws, cam, 0, eye.click(label, oru.CAMERA, places[0]), SIZE, clicks, shots)
            wait(lambda: "h" in s.features, 60, "the horizon picked")
            page.get_by_text("step 2 of 4").first.wait_for(timeout=60000)
            page.screenshot(path=str(shots / "oru-1-step.png"))

            def the_rest() -> str:
                g = ws.oru_guide.guide
                while (step := g.step(s)) is not None:
                    if not any(
                        g.click(s, oru.CAMERA, *eye.click(step[1], oru.CAMERA, t), s.frames.index).ok for t in step[3]
                    ):
                        return f"{step[0]} refused everywhere"
                return ""

            assert st.call(the_rest).result(60) == ""
            page.get_by_role("button", name="build P2 and P1", exact=True).click()
            wait(lambda: ws.oru_guide.guide.stage == "built", 60, "P2 and P1")
            page.get_by_text("vision holds l1 on H").first.wait_for(timeout=60000)
            page.screenshot(path=str(shots / "oru-2-built.png"))

            oru0 = oru_pose(world)
            page.get_by_role("button", name="dispatch the grasp", exact=True).click()
            wait(lambda: ws.oru_guide.guide.stage == "grasping", 60, "the grasp to go up")
            approach = page.get_by_role("button", name="approach (hold)", exact=True)
            approach.hover()
            page.mouse.down()  # an operator holding the approach input down until the grasp ends
            end, shot = time.monotonic() + 240, False
            while not any(d.result for d in st.link.operations.values()) and time.monotonic() < end:
                time.sleep(0.5)
                t = st.link.telemetry
                if not shot and min(v for v in t["ranges"].values() if v > 0) < 0.08:
                    page.screenshot(path=str(shots / "oru-3-approach.png"))
                    shot = True
            page.mouse.up()
            result = next(d.result for d in st.link.operations.values() if d.result)
            # the whole result on a failure: its phases, cycles and error history say where it went wrong
            assert result["kind"] == "grasp" and result["status"] == "converged", str(result)
            page.get_by_text("the grasp converged: the ORU is in the hand").first.wait_for(timeout=60000)
            time.sleep(1.0)
            lifted = 1000 * (oru_pose(world)[0][2] - oru0[0][2])
            assert lifted > 40.0, lifted  # the ORU itself came up with the hand, and stays up
            page.screenshot(path=str(shots / "oru-4-lifted.png"))
        finally:
            browser.close()
