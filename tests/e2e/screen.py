"""What the browser tests share: the workstation running beside them, waiting for it, and where a camera
pixel shows on the page."""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
from waiting import wait

from app.page.screens import pixel_to_world, to_screen


@contextmanager
def serving(ws) -> Iterator[None]:
    """The workstation's server running in a thread of its own for the test, closed after it."""
    thread = threading.Thread(target=ws.run, daemon=True)
    thread.start()
    try:
        yield
    finally:
        ws.close()
        thread.join(timeout=10)


def shots_dir(tmp_path: Path) -> Path:
    """Where a test's screenshots go: TELESERVO_SHOTS (for the README), else the test's own folder."""
    shots = Path(os.environ.get("TELESERVO_SHOTS", tmp_path))
    shots.mkdir(parents=True, exist_ok=True)
    return shots


def guided_floppy_started(browser, ws, port: int, size: tuple[int, int]):
    """The guided floppy page open in ``browser``, its images in, the guide started at step 1: the page."""
    from truth import remote_started

    st = ws.station
    page = browser.new_page(viewport={"width": size[0], "height": size[1]})
    page.goto(f"http://127.0.0.1:{port}/")
    page.get_by_role("button", name="start", exact=True).wait_for(timeout=60000)
    wait(lambda: st.held_frames(("ext_left", "ext_right")) is not None and remote_started(st), 60, "images")
    wait(lambda: ws.server.get_clients(), 60, "the browser's connection")
    page.get_by_role("button", name="start", exact=True).click()
    wait(lambda: ws.guide.wants_clicks, 60, "the guide to start")
    # the page draws the prompt once its images and panel are in: on a loaded machine (the suite's own
    # servers winding down) that took over 10 s today; a test does not bound wall-clock time
    page.get_by_text("step 1 of 8").first.wait_for(timeout=60000)
    return page


def counted_clicks(guide) -> list:
    """Every click that reaches ``guide`` from the page, in a list, as the guide still gets it."""
    clicks: list = []
    click = guide.click
    guide.click = lambda c: (clicks.append(c), click(c))
    return clicks


def click_screen(page, ws, camera, k: int, uv, size: tuple[int, int], clicks: list, shots: Path) -> None:
    """A real mouse click on pixel ``uv`` of camera screen ``k``, waited for until it reaches the session
    (``clicks``, as ``counted_clicks`` keeps them). A click that never arrives fails with what the page
    looked like and where its camera was, so a lost click says whether it missed the screen, was refused
    or was slow."""
    n = len(clicks)
    xy = screen_xy(ws, camera, k, uv, size)
    page.mouse.click(*xy)
    try:
        wait(lambda: len(clicks) > n, 60, "the click to reach the session")
    except AssertionError as e:
        page.screenshot(path=str(shots / "click-lost.png"))
        raise AssertionError(
            f"{e}: pixel {tuple(np.round(uv, 1))} of screen {k} clicked at {tuple(np.round(xy, 1))} on the page; "
            f"its 3-D camera at {tuple(np.round(camera.position, 3))} looking at {tuple(np.round(camera.look_at, 3))} "
            f"(fov {camera.fov:.3f}); {ws.lease.describe()}; the panel says {ws.panel.answer.content!r}; "
            f"the page as it was: {shots / 'click-lost.png'}"
        ) from None


def screen_xy(ws, camera, k: int, uv, size: tuple[int, int]) -> tuple[float, float]:
    """Where pixel ``uv`` of camera screen ``k`` shows in a browser whose 3-D camera is ``camera``."""
    world = pixel_to_world(ws.screens.origins[k], np.asarray(uv, float)[None])[0]
    xy = to_screen(world, camera.position, camera.look_at, camera.fov, size)
    return float(xy[0]), float(xy[1])
