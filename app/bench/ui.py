"""`teleservo bench ui`: the page through a real browser (headless Chromium, WebGL in software).

The workstation runs the fixture behind a 1 s link, its remote a child process as `teleservo serve` runs
it; Playwright clicks
the left screen a few pixels off each of the fixture's targets, with real mouse events. Measured:
- ``click_to_feature_ms``: from the mouse click to the snapped feature and its proposal drawn (the
  overlay update sent to the page), median; and its parts: the click reaching the page's server
  (the browser's), the session's answer (the station's), the overlays drawn and sent (the page's);
- ``overlay_ms``: computing and sending every overlay of both screens for one new image, median;
- ``image_latency_ms``: from an image's arrival at the ground station to its screen's update, median;
- ``ui_predicted_hz``: how often the predicted hand (the local model's) is redrawn over the images
  while the model moves (a positioning dispatched), per camera.
The benchmark knows where the targets are (a report may); the page does not.
"""

from __future__ import annotations

import socket
import statistics
import threading
import time

import numpy as np

from app.bench.timing import until
from app.page.browser import launch
from app.page.screens import pixel_to_world, to_screen
from app.remote_child import start_remote_child
from app.serve import Workstation
from app.station import StationConfig
from sim.priority import station_priority
from tracking.targets import TargetDetector

SIZE = (1600, 1000)


# Counts the frames the page's 3-D view draws: each clears the default framebuffer once (shadow maps
# and other passes clear their own).
_FRAME_COUNTER = """
window.__frames = 0;
for (const P of [WebGLRenderingContext.prototype, WebGL2RenderingContext.prototype]) {
  const clear = P.clear;
  P.clear = function (...a) {
    if (this.getParameter(this.FRAMEBUFFER_BINDING) === null) window.__frames++;
    return clear.apply(this, a);
  };
}
"""


def _first_after(times, t: float) -> float | None:
    """The first of a deque of instants (another thread appends to it) after ``t``."""
    while True:
        try:
            return next((x for x in list(times) if x > t), None)
        except RuntimeError:  # appended to while copied
            continue


def _answered(timings: dict, t: float, got: list) -> bool:
    """Whether a click made at ``t`` has reached the page's server, been answered and its overlays drawn
    after the answer (a redraw for an image in between is not the click's); the three instants go to
    ``got``."""
    came = _first_after(timings["clicks_in"], t)
    done = None if came is None else _first_after(timings["picks_done"], came)
    drawn = None if done is None else _first_after(timings["overlays_drawn"], done)
    if drawn is None:
        return False
    got.append((came, done, drawn))
    return True


def bench_ui() -> tuple[dict, list[tuple[str, str, str]]]:
    with station_priority():
        out = _run(raised=True)
    with station_priority(raised=False):
        peer = _run(raised=False)
    out.update({f"{k}_nice0": v for k, v in peer.items()})
    rows = [
        (
            "click to snapped feature drawn",
            f"{out['click_to_feature_ms']:.0f} ms",
            f"median of {out['click_to_feature_clicks']} real mouse clicks; goal 150 ms "
            f"(both sites at nice 0: {out['click_to_feature_ms_nice0']:.0f} ms)",
        ),
        (
            "  of which: browser to page, pick answered, drawn",
            f"{out['click_in_ms']:.0f}, {out['click_answered_ms']:.0f}, {out['click_drawn_ms']:.0f} ms",
            "medians of each part",
        ),
        (
            "overlays for one new image",
            f"{out['overlay_ms']:.1f} ms",
            f"both screens, every layer; goal 30 ms (nice 0: {out['overlay_ms_nice0']:.1f} ms)",
        ),
        (
            "delayed image to its screen",
            f"{out['image_latency_ms']:.0f} ms",
            f"after its arrival; goal 100 ms (nice 0: {out['image_latency_ms_nice0']:.0f} ms)",
        ),
        (
            "predicted hand over the images",
            f"{out['ui_predicted_hz']:.1f} Hz",
            f"per camera, while it moves; goal 10 Hz (nice 0: {out['ui_predicted_hz_nice0']:.1f} Hz)",
        ),
        (
            "  frames the browser drew meanwhile",
            f"{out['browser_frames_per_s']:.1f} /s",
            f"the 3-D view in software WebGL (nice 0: {out['browser_frames_per_s_nice0']:.1f} /s)",
        ),
    ]
    return out, rows


def _run(raised: bool) -> dict:
    """One pass of the page's figures; ``raised``: the remote at its priority, as `teleservo serve`
    runs it, else at nice 0 (the peer; the station's is its caller's)."""
    from playwright.sync_api import sync_playwright

    from sim.priority import ONBOARD_NICE

    with socket.socket() as sk:
        sk.bind(("127.0.0.1", 0))
        port = sk.getsockname()[1]
    # as `teleservo serve` runs it: the remote in a child process (no interpreter lock shared with the
    # page), each site at its priority
    child = start_remote_child("fixture", 0, 1.0, nice=ONBOARD_NICE if raised else 0)
    ws = Workstation("127.0.0.1", port, StationConfig("fixture", 0, 1.0, child.address, link_key=child.key))
    thread = threading.Thread(target=ws.run, daemon=True)
    thread.start()
    clicks_ms: list[float] = []
    parts: dict[str, list[float]] = {"in": [], "answered": [], "drawn": []}
    out: dict = {}
    try:
        with sync_playwright() as p:
            browser = launch(p)
            try:
                page = browser.new_page(viewport={"width": SIZE[0], "height": SIZE[1]})
                page.add_init_script(_FRAME_COUNTER)
                page.goto(f"http://127.0.0.1:{port}/")
                page.get_by_text("begin on the images now").wait_for(timeout=60000)
                until(lambda: ws.station.held_frames(("ext_left", "ext_right")) is not None, 60)
                page.get_by_text("begin on the images now").click()
                s = ws.station.session
                until(lambda: s.operation is not None, 10)
                cam = next(iter(ws.server.get_clients().values())).camera
                found = {d.target_id: d.centre for d in TargetDetector().detect(s.frames.images["ext_left"])}
                for tid in sorted(found):
                    uv = found[tid] + np.array([3.0, -2.0])
                    xy = to_screen(
                        pixel_to_world(ws.screens.origins[0], uv[None])[0], cam.position, cam.look_at, cam.fov, SIZE
                    )
                    t = time.perf_counter()
                    page.mouse.click(float(xy[0]), float(xy[1]))
                    got: list[tuple[float, float, float]] = []
                    if until(lambda t=t, got=got: _answered(ws.timings, t, got) and s.pending is not None, 5):
                        # where the time went: to the page's server, to the session's answer, to the drawing
                        came, done, drawn = got[-1]
                        clicks_ms.append(1000 * (drawn - t))
                        parts["in"].append(1000 * (came - t))
                        parts["answered"].append(1000 * (done - came))
                        parts["drawn"].append(1000 * (drawn - done))
                    time.sleep(0.3)
                # the model moving: a positioning dispatched, the predicted hand redrawn as it goes
                ws.station.dispatch("positioning")
                until(lambda: ws.station.local.executor.running, 10)
                t0 = time.perf_counter()
                f0 = page.evaluate("window.__frames")
                time.sleep(5.0)
                out["browser_frames_per_s"] = (page.evaluate("window.__frames") - f0) / (time.perf_counter() - t0)
                drawn = [t for t in ws.timings["phantom_drawn"] if t >= t0]
                out["ui_predicted_hz"] = len(drawn) / 5.0
            finally:
                browser.close()
    finally:
        ws.close()
        thread.join(10)
        child.close()
    out["click_to_feature_ms"] = statistics.median(clicks_ms) if clicks_ms else float("nan")
    out["click_to_feature_clicks"] = len(clicks_ms)
    for k, v in parts.items():
        out[f"click_{k}_ms"] = statistics.median(v) if v else float("nan")
    out["clicks_ms"] = [round(x, 1) for x in clicks_ms]  # each click, and its parts, in the JSON
    out["click_parts_ms"] = {k: [round(x, 1) for x in v] for k, v in parts.items()}
    out["overlay_ms"] = statistics.median(ws.timings["overlay_ms"]) if ws.timings["overlay_ms"] else float("nan")
    lat = ws.timings["image_latency_ms"]
    out["image_latency_ms"] = statistics.median(lat) if lat else float("nan")
    return out
