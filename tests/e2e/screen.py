"""What the browser tests share: waiting for the station, and where a camera pixel shows on the page."""

from __future__ import annotations

import time

import numpy as np

from app.page.screens import pixel_to_world, to_screen


def wait(cond, timeout_s: float, what: str) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def screen_xy(ws, camera, k: int, uv, size: tuple[int, int]) -> tuple[float, float]:
    """Where pixel ``uv`` of camera screen ``k`` shows in a browser whose 3-D camera is ``camera``."""
    world = pixel_to_world(ws.screens.origins[k], np.asarray(uv, float)[None])[0]
    xy = to_screen(world, camera.position, camera.look_at, camera.fov, size)
    return float(xy[0]), float(xy[1])
