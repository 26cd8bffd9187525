"""An operator at the page, in headless Chromium (WebGL in software), with real mouse clicks on the camera
screens: begin a positioning, click the hand's P near its target, accept the proposed match, click the
goal Q as a fixed point in both images, a click off any feature refused with its reason, preview,
dispatch over a 1 s link, and read that it converged. Each step leaves a screenshot in the test's
directory (kept where TELESERVO_SHOTS points, for the README).
"""

from __future__ import annotations

import threading

import numpy as np
import pytest
from screen import click_screen, counted_clicks, screen_xy, shots_dir
from truth import true_world
from waiting import wait

from app.page.browser import launch
from app.serve import Workstation
from app.station import StationConfig
from sim.experiment import goal_lines
from sim.render import mujoco_camera

playwright = pytest.importorskip("playwright.sync_api")

SIZE = (1600, 1000)


@pytest.fixture(scope="module")
def station(free_port_module):
    ws = Workstation("127.0.0.1", free_port_module, StationConfig(scene="fixture", delay_s=1.0))
    thread = threading.Thread(target=ws.run, daemon=True)
    thread.start()
    yield ws
    ws.close()
    thread.join(timeout=10)


@pytest.fixture(scope="module")
def free_port_module():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_operator_builds_and_dispatches_a_positioning_with_mouse_clicks(station, free_port_module, tmp_path):
    ws = station
    clicks, shots = counted_clicks(ws.panel), shots_dir(tmp_path)
    with playwright.sync_playwright() as p:
        browser = launch(p)
        try:
            page = browser.new_page(viewport={"width": SIZE[0], "height": SIZE[1]})
            page.goto(f"http://127.0.0.1:{free_port_module}/")
            page.get_by_text("begin on the images now").wait_for(timeout=60000)
            wait(lambda: ws.station.held_frames(("ext_left", "ext_right")) is not None, 60, "the first images")
            wait(lambda: ws.server.get_clients(), 60, "the browser's connection")
            page.get_by_text("begin on the images now").click()
            s = ws.station.session
            wait(lambda: s.operation is not None, 60, "the operation to begin")
            client = next(iter(ws.server.get_clients().values()))
            cam = client.camera

            def click(k: int, uv: np.ndarray) -> None:
                click_screen(page, ws, cam, k, uv, SIZE, clicks, shots)
                # the click's ray meets the screen at the pixel aimed at
                got = np.array([clicks[-1].u, clicks[-1].v])
                assert np.linalg.norm(got - uv) < 1.0, (got, uv)
                assert clicks[-1].frame == s.frames.index

            # where things truly are in the held images (the test knows; the page does not)
            world = true_world(ws.station)
            true = {c: mujoco_camera(world.model, world.data, c) for c in ("ext_left", "ext_right")}
            from sim.catalogue import load_catalogue
            from sim.meters import feature_world

            cat = load_catalogue()
            P = feature_world(world, cat["target.10"])[0][0]
            _, _, Q = goal_lines(world, cat)
            page.screenshot(path=str(shots / "1-begun.png"))

            # P: near (not on) the plate's target; its match proposed in the right image
            click(0, true["ext_left"].project(P[None])[0] + [3.0, -2.0])
            wait(lambda: s.pending is not None, 60, "the proposal")
            page.screenshot(path=str(shots / "2-proposal.png"))
            page.get_by_text("accept the candidate").click()
            wait(lambda: "P" in s.roles, 60, "P to be picked")

            # a click off every feature: refused with the reason, nothing lost
            blank = np.array([600.0, 40.0])
            click(0, blank)
            wait(lambda: "refused" in ws.panel.answer.content, 60, "the refusal")
            assert "no target within 12 px" in ws.panel.answer.content and list(s.roles) == ["P"]
            page.get_by_text("no target within 12 px").first.wait_for(timeout=60000)
            page.screenshot(path=str(shots / "3-refused.png"))

            # Q: a fixed point in free space (where the fixture's lines cross), clicked in both images
            page.get_by_label("pick as").click()
            page.get_by_role("option", name="fixed", exact=True).click()
            wait(lambda: ws.panel.pick_as.value == "fixed", 60, "pick as fixed")
            click(0, true["ext_left"].project(Q[None])[0])
            wait(lambda: s.pending is not None, 60, "Q awaiting its match")
            click(1, true["ext_right"].project(Q[None])[0])
            wait(lambda: "Q" in s.roles, 60, "Q to be picked")
            wait(lambda: "ready" in ws.panel.checks.content, 60, "the checks")

            page.get_by_text("preview on the local model").click()
            wait(lambda: ws.panel.answer.content.startswith("preview:"), 120, "the preview")
            assert "converged" in ws.panel.answer.content, ws.panel.answer.content
            page.get_by_text("dispatch to the remote").click()
            wait(lambda: any(d.result for d in ws.station.link.operations.values()), 120, "the remote's result")
            result = next(d.result for d in ws.station.link.operations.values() if d.result)
            assert result["status"] == "converged", result
            wait(lambda: "converged" in ws.operation_md.content, 60, "the result on the page")
            page.get_by_text("converged").first.wait_for(timeout=60000)
            page.screenshot(path=str(shots / "4-converged.png"))
            # and the true world agrees: P within a few millimetres of the clicked point in space
            P_now = feature_world(world, cat["target.10"])[0][0]
            assert np.linalg.norm(P_now - Q) < 0.005

            _a_second_browser_watches(p, ws, free_port_module, shots)
        finally:
            browser.close()


def _a_second_browser_watches(p, ws, port: int, shots) -> None:
    """A second browser sees who holds the lease, and its clicks command nothing."""
    # a browser of its own, as a second operator's would be: a second page in the first one's browser
    # shares its one software-GL process, and was once not drawn at all within 60 s beside the first
    other_browser = launch(p)
    try:
        _watch(other_browser.new_page(viewport={"width": SIZE[0], "height": SIZE[1]}), ws, port, shots)
    finally:
        other_browser.close()


def _watch(other, ws, port: int, shots) -> None:
    s = ws.station.session
    holder = ws.lease.holder
    other.goto(f"http://127.0.0.1:{port}/")
    wait(lambda: len(ws.server.get_clients()) == 2, 60, "the second browser")
    said = f"browser #{holder} holds the lease"
    assert said in ws.lease_md.content, ws.lease_md.content
    try:
        # its own browser draws the page in 3-4 s here (9-23 s as a second page of the first browser);
        # a test does not bound wall time, only how long to wait for what must come
        other.get_by_text(said).wait_for(timeout=180000)
    except Exception as e:
        shown = other.inner_text("body", timeout=30000)[:800]  # the page's words, even where it draws nothing
        other.screenshot(path=str(shots / "5-watching-not-drawn.png"), timeout=60000)
        raise AssertionError(f"the second page never showed {said!r}; it shows: {shown!r}") from e
    second = next(c for c in ws.server.get_clients().values() if c.client_id != holder)
    n = len(s.features)
    other.mouse.click(*screen_xy(ws, second.camera, 0, (320.0, 240.0), SIZE))
    wait(lambda: "holds the control lease" in ws.panel.answer.content, 60, "the refusal of the watcher")
    assert len(s.features) == n and ws.lease.holder == holder
    other.screenshot(path=str(shots / "5-watching.png"))
