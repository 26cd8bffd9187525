"""`teleservo bench link`: the remote site in real time, images on the downlink, and prediction drift.

- The remote runs a positioning in real time on the wall clock, behind an in-process link (0.5 s
  each way), its loop in one thread and the ground station polling in another: loop rate and
  real-time factor while servoing and while idle, images delivered per second at the chosen JPEG
  quality, and their size beside a lossless PNG of the same frame (the peer).
- Stereo pairs through a clean 3 s link and through 3 s with 0.5 s of jitter and 20 % loss each way
  (simulated clock): how many pairs a second the ground has to pick on, beside the sets sent.
- The local predictive model previews and predicts an insertion behind a 3 s link (headless, on the
  simulated clock) with the world matching the model, and again with the fixture 10 mm from where
  the model has it: drift between prediction and remote at completion.
"""

from __future__ import annotations

import statistics
import threading
import time
from dataclasses import replace

import cv2
import numpy as np

from sim.calibration import CalibrationError
from sim.experiment import Experiment, spec
from sim.link.channel import DirectionSettings, LinkSettings
from sim.link.clock import WallClock
from sim.link.ground import GroundLink
from sim.link.protocol import Endpoint
from sim.link.transport import in_process
from sim.linked import LinkedSites
from sim.local import LocalModel, drift_between
from sim.priority import station_priority
from sim.remote import RemoteConfig, RemoteSite
from sim.remote_process import run_realtime
from sim.site import SiteIO

FIXTURE = ("target_13", "target_14", "target_15", "target_16")


def _realtime(ex: Experiment, believed, q0: np.ndarray) -> dict:
    ex.reset(q0)
    clock = WallClock()
    g, r = in_process(LinkSettings.symmetric(0.5), clock)
    key = b"bench key, 32 bytes long, really"
    ground = GroundLink(Endpoint(key, clock, g))
    config = RemoteConfig()
    remote = RemoteSite(SiteIO(ex.world, ex.renderer, believed), Endpoint(key, clock, r), config)
    stop = threading.Event()
    servo_hz, servo_rtf, idle_hz, idle_rtf = [], [], [], []
    images = 0
    status = "timed out"

    def poll(seconds: float, hz: list, rtf: list, until=None) -> None:
        nonlocal images
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until and until()):
            images += sum(m.kind == "image" for m in ground.poll())
            if remote.loop_hz is not None:
                hz.append(remote.loop_hz)
                rtf.append(remote.realtime_factor)
            time.sleep(0.05)

    def operator() -> None:
        # the ground station's side, in its own thread: the remote's loop keeps the GL context
        nonlocal status
        try:
            poll(4.0, idle_hz, idle_rtf)
            op = ground.dispatch(spec("positioning"))
            poll(60.0, servo_hz, servo_rtf, until=lambda: ground.result(op) is not None)
            status = (ground.result(op) or {}).get("status", "timed out")
        finally:
            stop.set()

    t0 = time.monotonic()
    thread = threading.Thread(target=operator, daemon=True)
    thread.start()
    run_realtime(remote, stop)
    thread.join(5)
    wall = time.monotonic() - t0
    frame = ex.renderer.render(ex.world.data, "ext_left")
    bgr = cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)
    jpeg = len(cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, config.jpeg_quality])[1])
    png = len(cv2.imencode(".png", bgr)[1])
    half = len(servo_hz) // 2  # the second half: the loop has settled into its rate
    return {
        "remote_loop_hz": statistics.median(servo_hz[half:]) if servo_hz else float("nan"),
        "remote_realtime_factor": statistics.median(servo_rtf[half:]) if servo_rtf else float("nan"),
        "remote_idle_loop_hz": statistics.median(idle_hz[len(idle_hz) // 2 :]) if idle_hz else float("nan"),
        "remote_idle_realtime_factor": statistics.median(idle_rtf[len(idle_rtf) // 2 :]) if idle_rtf else float("nan"),
        "link_images_per_s": images / wall,
        "link_jpeg_kb": jpeg / 1000,
        "link_png_kb": png / 1000,
        "link_jpeg_quality": config.jpeg_quality,
        "realtime_status": status,
    }


def _drift(ex: Experiment, believed, q0: np.ndarray, fixture_offset_m: float) -> tuple[float, float, str]:
    ex.reset(q0)
    ids = [ex.world.model.body(n).id for n in FIXTURE]
    original = ex.world.model.body_pos[ids].copy()
    ex.world.model.body_pos[ids] += np.array([fixture_offset_m, 0.0, 0.0])  # the truth the model lacks
    try:
        local = LocalModel(believed, uplink_delay_s=3.0)
        ls = LinkedSites(ex.world, believed, LinkSettings.symmetric(3.0), renderer=ex.renderer, local=local)
        ls.run_until(lambda: local.synced, 10.0)
        op = ls.dispatch(spec("insertion"))
        ls.run_until(lambda: ls.ground.result(op) is not None and local.last_result is not None, 90.0)
        r = ls.ground.result(op)
        if r is None or local.last_result is None:
            return float("nan"), float("nan"), "timed out"
        d = drift_between(believed, local.last_joints, r["joints"])
        return d.max_mm, d.max_deg, f"remote {r['status']}, model {local.last_result.status}"
    finally:
        ex.world.model.body_pos[ids] = original


def _preview(ex: Experiment, believed, q0: np.ndarray) -> dict:
    """The local model's preview of an insertion at the remote's rate and at half of it."""
    ex.reset(q0)
    joints = ex.site(believed).encoders()
    local = LocalModel(believed)
    local.sync(joints)
    out = {}
    for key, rate in (("", None), ("_half_rate", 12.5)):
        t = time.perf_counter()
        p = local.preview(spec("insertion"), rate_hz=rate)
        out[f"preview_realtime_factor{key}"] = p.result.sim_time_s / (time.perf_counter() - t)
        out[f"preview_status{key}"] = p.result.status
        out[f"preview_joints{key}"] = p.joints
    gap = drift_between(believed, out.pop("preview_joints"), out.pop("preview_joints_half_rate"))
    out["preview_half_rate_vs_full_mm"] = gap.max_mm
    local.close()
    return out


IMPAIRED = DirectionSettings(3.0, jitter_s=0.5, loss=0.2)  # each way: what a relay link can do
PAIRS_S = 40.0  # link time watched on the clean link
PAIRS_IMPAIRED_S = 200.0  # and on the lossy one: about 385 sets, so the loss's own draw is within 0.025


def _pairs(ex: Experiment, believed, q0: np.ndarray) -> dict:
    """Stereo pairs a second at the ground, through a clean link and an impaired one."""
    out = {}
    for key, link in (("", LinkSettings.symmetric(3.0)), ("_impaired", LinkSettings(IMPAIRED, IMPAIRED))):
        ex.reset(q0)
        ls = LinkedSites(ex.world, believed, link, renderer=ex.renderer, seed=3)
        ls.run_until(lambda ls=ls: ls.ground.pair(("ext_left", "ext_right")) is not None, 20.0)
        w = ls.watch_pairs(("ext_left", "ext_right"), PAIRS_IMPAIRED_S if key else PAIRS_S)
        ls.close()
        out[f"pairs_per_s{key}"], out[f"pairs_sent_per_s{key}"] = w.pairs_per_s, w.sent_per_s
        out[f"pairs_kept{key}"] = w.pairs_per_s / w.sent_per_s
        # the most there could be: the sets both of whose images came through the loss
        out[f"pairs_both_came_per_s{key}"] = len(w.both_came) / w.seconds
    return out


def bench_link() -> tuple[dict, list[tuple[str, str, str]]]:
    ex = Experiment()
    q0 = ex.start_pose(np.random.default_rng(0))[0]
    believed = CalibrationError.sample(0).believed(ex.truth)
    out = _realtime(ex, believed, q0)
    out.update(_preview(ex, believed, q0))
    out["prediction_drift_mm"], out["prediction_drift_deg"], match = _drift(ex, believed, q0, 0.0)
    out["prediction_drift_mismatch_mm"], out["prediction_drift_mismatch_deg"], mismatch = _drift(
        ex, believed, q0, 0.010
    )
    # the model's robot is the believed one: its joint zeros' errors end the prediction elsewhere; with
    # them set aside (the cameras' errors alone), what is left is the prediction's own error
    exact_robot = replace(CalibrationError.sample(0), joint_zero={}).believed(ex.truth)
    out["prediction_drift_exact_joints_mm"], out["prediction_drift_exact_joints_deg"], _ = _drift(
        ex, exact_robot, q0, 0.0
    )
    out.update(_rate_accuracy(ex))
    out.update(_pairs(ex, believed, q0))
    ex.close()
    with station_priority():
        out.update(_child_remote(page=False))
        out.update(_child_remote(page=True))
        out.update(_child_remote(page=True, whole=True))
    with station_priority(raised=False):
        out.update(_child_remote(page=True, raised=False))
    out["cycle_ms"] = out.get("cycle_ms_child", {})
    out["cycle_ms_p95"] = out.get("cycle_ms_p95_child", {})
    return out, _rows(out, match, mismatch)


def _rows(out: dict, match: str, mismatch: str) -> list[tuple[str, str, str]]:
    return _loop_rows(out) + _link_rows(out, match, mismatch)


def _loop_rows(out: dict) -> list[tuple[str, str, str]]:
    """The remote's loop rate and its cycle, with the page and beside its peers."""
    parts = lambda d: ", ".join(f"{k} {v:.1f}" for k, v in d.items() if k != "total")  # noqa: E731
    return [
        (
            "remote as a child process, servoing",
            f"{out['remote_loop_hz_child']:.1f} Hz",
            f"real-time factor {out['remote_realtime_factor_child']:.2f} ({out['status_child']}); "
            f"idle {out['remote_idle_loop_hz_child']:.1f} Hz",
        ),
        (
            "  the same, the page open in Chromium",
            f"{out['remote_loop_hz_with_page']:.1f} Hz",
            f"real-time factor {out['remote_realtime_factor_with_page']:.2f} ({out['status_with_page']}); "
            f"goal >= 0.98 and >= 15 Hz",
        ),
        (
            "  peer: the whole pair drawn every cycle",
            f"{out['remote_loop_hz_with_page_whole']:.1f} Hz",
            f"real-time factor {out['remote_realtime_factor_with_page_whole']:.2f} "
            f"({out['status_with_page_whole']}); the page open; cycle "
            f"{out['cycle_ms_with_page_whole'].get('total', float('nan')):.1f} ms (render "
            f"{out['cycle_ms_with_page_whole'].get('render', float('nan')):.1f}) against "
            f"{out['cycle_ms_with_page'].get('total', float('nan')):.1f} (render "
            f"{out['cycle_ms_with_page'].get('render', float('nan')):.1f}, "
            f"{100 * (out['drawn_share_with_page'] or float('nan')):.0f}% of the pixels)",
        ),
        (
            "  peer: both sites at nice 0",
            f"{out['remote_loop_hz_with_page_nice0']:.1f} Hz",
            f"real-time factor {out['remote_realtime_factor_with_page_nice0']:.2f} "
            f"({out['status_with_page_nice0']}); the page open, as before the sites' priorities",
        ),
        (
            "  cycle by part, median, no browser",
            f"{out['cycle_ms'].get('total', float('nan')):.1f} ms",
            parts(out["cycle_ms"]) + "; p95 " + f"{out['cycle_ms_p95'].get('total', float('nan')):.1f} ms",
        ),
        (
            "  cycle by part, median, the page open",
            f"{out['cycle_ms_with_page'].get('total', float('nan')):.1f} ms",
            parts(out["cycle_ms_with_page"])
            + "; p95 "
            + f"{out['cycle_ms_p95_with_page'].get('total', float('nan')):.1f} ms",
        ),
        (
            "positioning at 8 Hz",
            f"{out['positioning_error_mm_8hz']:.3f} mm",
            f"at 25 Hz {out['positioning_error_mm_25hz']:.3f} mm; {out['positioning_time_s_8hz']:.1f} s against "
            f"{out['positioning_time_s_25hz']:.1f} s; converged {out['positioning_converged_8hz']} and "
            f"{out['positioning_converged_25hz']} of 3",
        ),
    ]


def _link_rows(out: dict, match: str, mismatch: str) -> list[tuple[str, str, str]]:
    """The loop in-process and idle, the downlink, the preview and the prediction's drift."""
    return [
        (
            "remote loop in-process, servoing (stereo)",
            f"{out['remote_loop_hz']:.1f} Hz",
            f"real-time factor {out['remote_realtime_factor']:.2f} at a 25 Hz target ({out['realtime_status']})",
        ),
        (
            "remote loop, idle (telemetry; the pair at 10 frames/s)",
            f"{out['remote_idle_loop_hz']:.1f} Hz",
            f"real-time factor {out['remote_idle_realtime_factor']:.2f}; goal >= 20 Hz",
        ),
        (
            "downlink images",
            f"{out['link_images_per_s']:.1f} /s",
            f"JPEG q{out['link_jpeg_quality']} {out['link_jpeg_kb']:.0f} kB; peer PNG {out['link_png_kb']:.0f} kB "
            f"({out['link_png_kb'] / out['link_jpeg_kb']:.0f}x)",
        ),
        (
            "stereo pairs at the ground, 3 s, 0.5 s jitter, 20% loss",
            f"{out['pairs_per_s_impaired']:.2f} /s",
            f"of {out['pairs_sent_per_s_impaired']:.2f} sent ({out['pairs_kept_impaired']:.2f}; "
            f"(1 - loss)^2 = {(1 - IMPAIRED.loss) ** 2:.2f}); both images came for "
            f"{out['pairs_both_came_per_s_impaired']:.2f} /s; a clean 3 s link {out['pairs_per_s']:.2f} of "
            f"{out['pairs_sent_per_s']:.2f}",
        ),
        (
            "preview of an insertion",
            f"{out['preview_realtime_factor']:.2f}x real time",
            f"at half the rate {out['preview_realtime_factor_half_rate']:.2f}x, ending "
            f"{out['preview_half_rate_vs_full_mm']:.2f} mm from the full-rate preview",
        ),
        (
            "prediction drift at completion",
            f"{out['prediction_drift_mm']:.2f} mm",
            f"{out['prediction_drift_deg']:.2f} deg, world matching the model ({match}); the believed robot's "
            "joint zeros 1 deg off",
        ),
        (
            "  the joint zeros exact",
            f"{out['prediction_drift_exact_joints_mm']:.2f} mm",
            f"{out['prediction_drift_exact_joints_deg']:.2f} deg: the cameras' errors alone; goal <= 1 mm",
        ),
        (
            "  with the fixture 10 mm off",
            f"{out['prediction_drift_mismatch_mm']:.2f} mm",
            f"{out['prediction_drift_mismatch_deg']:.2f} deg ({mismatch})",
        ),
    ]


def _child_remote(
    page: bool, idle_s: float = 4.0, timeout_s: float = 90.0, raised: bool = True, whole: bool = False
) -> dict:
    """As `teleservo serve` runs by default: the remote in a child process, the station and the page's
    server here (at the priority the caller set for this process); with ``page``, headless Chromium
    holds the page open (WebGL in software). A positioning is dispatched behind a 0.5 s link; loop
    rate, real-time factor and cycle parts come from telemetry. Without ``raised``, the remote runs at
    nice 0 (the peer: as it ran before the sites' priorities); with ``whole``, it renders the whole
    pair every cycle (the peer: as it ran before it rendered only the trackers' regions)."""
    import socket
    from contextlib import nullcontext

    from app.page.browser import page_open
    from app.remote_child import start_remote_child
    from app.serve import Workstation
    from app.station import StationConfig
    from sim.priority import ONBOARD_NICE

    child = start_remote_child("fixture", 0, 0.5, nice=ONBOARD_NICE if raised else 0, whole_frames=whole)
    with socket.socket() as sk:
        sk.bind(("127.0.0.1", 0))
        port = sk.getsockname()[1]
    ws = Workstation("127.0.0.1", port, StationConfig("fixture", 0, 0.5, child.address, link_key=child.key))
    thread = threading.Thread(target=ws.run, daemon=True)
    thread.start()
    out: dict = {}
    try:
        with page_open(f"http://127.0.0.1:{port}/") if page else nullcontext():
            idle, samples, status = _watch_positioning(ws.station, idle_s, timeout_s)
        half = samples[len(samples) // 2 :] or samples
        key = ("_with_page" if page else "_child") + ("" if raised else "_nice0") + ("_whole" if whole else "")
        out[f"remote_loop_hz{key}"] = statistics.median([t["loop_hz"] for t in half]) if half else float("nan")
        out[f"remote_realtime_factor{key}"] = (
            statistics.median([t["realtime_factor"] for t in half]) if half else float("nan")
        )
        out[f"remote_idle_loop_hz{key}"] = idle.get("loop_hz") or float("nan")
        out[f"cycle_ms{key}"] = half[-1].get("cycle_ms", {}) if half else {}
        out[f"cycle_ms_p95{key}"] = half[-1].get("cycle_ms_p95", {}) if half else {}
        out[f"drawn_share{key}"] = half[-1].get("drawn_share") if half else None
        out[f"status{key}"] = status
    finally:
        ws.close()
        thread.join(10)
        child.close()
    return out


def _watch_positioning(st, idle_s: float, timeout_s: float) -> tuple[dict, list[dict], str]:
    """The remote idle for ``idle_s`` once its telemetry comes, then a positioning dispatched and its
    telemetry kept until its result: (the idle telemetry, the servoing telemetry, its status)."""
    end = time.monotonic() + 30.0
    while st.link.telemetry is None and time.monotonic() < end:
        time.sleep(0.1)
    time.sleep(idle_s)
    idle = dict(st.link.telemetry or {})
    st.dispatch("positioning")
    samples = []
    end = time.monotonic() + timeout_s
    status = "timed out"
    while time.monotonic() < end:
        t = st.link.telemetry
        if t is not None and t.get("operation") is not None and t.get("loop_hz"):
            samples.append(t)
        done = [d.result for d in st.link.operations.values() if d.result is not None]
        if done:
            status = done[-1]["status"]
            break
        time.sleep(0.2)
    return idle, samples, status


def _rate_accuracy(ex: Experiment, seeds: tuple[int, ...] = (0, 1, 2)) -> dict:
    """The fixture positioning servoed at 8 and at 25 Hz from the same starts: true error (mm) and time."""
    from servo.executor import Executor
    from sim.experiment import true_errors

    out = {}
    for hz in (8, 25):
        mm, secs = [], []
        for seed in seeds:
            q0 = ex.start_pose(np.random.default_rng(seed))[0]
            believed = CalibrationError.sample(seed).believed(ex.truth)
            ex.reset(q0)
            r = Executor(ex.site(believed), rate_hz=hz).run(spec("positioning"))
            mm.append(true_errors(ex.world, ex.catalogue, "positioning")[0] if r.status == "converged" else np.nan)
            secs.append(r.sim_time_s)
        out[f"positioning_error_mm_{hz}hz"] = float(np.nanmedian(mm))
        out[f"positioning_time_s_{hz}hz"] = float(np.median(secs))
        out[f"positioning_converged_{hz}hz"] = int(np.sum(np.isfinite(mm)))
    return out
