"""`teleservo bench soak --minutes N`: operations again and again through a jittery, lossy link, the page
open in headless Chromium, as `teleservo serve` runs (the remote a child process).

Each round dispatches a positioning from the fixture's start pose, waits for its end, and sends the arm back
by joint targets. Measured over the run: each process's memory (RSS), threads and open files at the start
of the second minute and at the end (the first minute is warm-up: caches, compiled kernels, the browser's
first frames); every operation's status (each must end with one); the remote loop's rate, its 5th
percentile against its median.
"""

from __future__ import annotations

import socket
import statistics
import threading
import time
from pathlib import Path

import numpy as np

from app.page.browser import page_open
from app.remote_child import RemoteSupervisor, start_remote_child
from app.serve import Workstation
from app.station import StationConfig
from servo.site import ARM_JOINTS

DELAY_S, JITTER_S, LOSS = 1.0, 0.3, 0.05  # each way
WARM_UP_S = 60.0
OP_TIMEOUT_S = 90.0


def _proc(pid: int) -> dict[str, float]:
    """RSS (MB), threads and open files of one process, from /proc."""
    status = Path(f"/proc/{pid}/status").read_text()
    rss = next(int(line.split()[1]) for line in status.splitlines() if line.startswith("VmRSS:"))
    return {
        "rss_mb": rss / 1024,
        "threads": len(list(Path(f"/proc/{pid}/task").iterdir())),
        "files": len(list(Path(f"/proc/{pid}/fd").iterdir())),
    }


def _tree(pid: int) -> list[int]:
    """``pid`` and every process under it (the browser's renderers and GPU process)."""
    parents: dict[int, int] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            parents[int(stat.parent.name)] = int(stat.read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError):
            continue
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += [c for c, pp in parents.items() if pp == p]
    return out


def _sample(pids: dict[str, int]) -> dict[str, dict[str, float]]:
    out = {}
    for name, pid in pids.items():
        parts = []
        for p in _tree(pid) if name == "browser" else [pid]:
            try:
                parts.append(_proc(p))
            except (OSError, StopIteration):
                continue
        out[name] = {k: sum(x[k] for x in parts) for k in ("rss_mb", "threads", "files")}
    return out


def _round(st, q0: dict[str, float]) -> str:
    """One positioning to its end, then the arm back to its start: the operation's status."""
    before = len(st.link.operations)
    st.dispatch("positioning")
    end = time.monotonic() + OP_TIMEOUT_S
    while time.monotonic() < end and len(st.link.operations) == before:
        time.sleep(0.1)
    op = max(st.link.operations)
    while time.monotonic() < end and st.link.operations[op].result is None:
        time.sleep(0.2)
    status = (st.link.operations[op].result or {}).get("status", "no status")
    st.joints(np.array([q0[j] for j in ARM_JOINTS]))
    back = time.monotonic() + 30.0
    while time.monotonic() < back:
        t = st.link.telemetry or {}
        if max(abs(t.get("joints", {}).get(j, 1e9) - q0[j]) for j in ARM_JOINTS) < 0.01:
            break
        time.sleep(0.2)
    return status


def _second_half(series: list[tuple[float, dict[str, float]]]) -> dict[str, float]:
    """Each process's memory growth (MB) over the second half of the run: what keeps growing once the
    caches have filled, beside the whole run's growth."""
    if len(series) < 4:
        return {}
    mid, end = series[len(series) // 2][1], series[-1][1]
    return {n: end[n] - mid[n] for n in end}


def bench_soak(minutes: float = 30.0) -> tuple[dict, list[tuple[str, str, str]]]:
    import os

    sup = RemoteSupervisor(lambda: start_remote_child("fixture", 0, DELAY_S, JITTER_S, LOSS))
    with socket.socket() as sk:
        sk.bind(("127.0.0.1", 0))
        port = sk.getsockname()[1]
    config = StationConfig(
        "fixture", 0, DELAY_S, sup.child.address, jitter_s=JITTER_S, loss=LOSS, link_key=sup.child.key
    )
    ws = Workstation("127.0.0.1", port, config, supervisor=sup)
    threading.Thread(target=ws.run, daemon=True).start()
    statuses: list[str] = []
    rates: list[float] = []
    first = last = None
    series: list[tuple[float, dict[str, float]]] = []
    try:
        with page_open(f"http://127.0.0.1:{port}/") as browser:
            st = ws.station
            while st.link.telemetry is None:
                time.sleep(0.2)
            q0 = dict(st.link.telemetry["joints"])
            pids = {"station and page": os.getpid(), "remote": sup.child.process.pid, "browser": browser.pid}
            start = time.monotonic()
            sampler_stop = threading.Event()

            def sample_rates() -> None:
                while not sampler_stop.wait(1.0):
                    hz = (st.link.telemetry or {}).get("loop_hz")
                    if hz and time.monotonic() - start > WARM_UP_S:
                        rates.append(float(hz))

            threading.Thread(target=sample_rates, daemon=True).start()
            while time.monotonic() - start < 60.0 * minutes:
                statuses.append(_round(st, q0))
                elapsed = time.monotonic() - start
                if first is None and elapsed > WARM_UP_S:
                    first = _sample(pids)
                if elapsed > 60.0 * (len(series) + 1):  # each minute's memory, to tell growth from warm-up
                    series.append((elapsed / 60.0, {n: s["rss_mb"] for n, s in _sample(pids).items()}))
            sampler_stop.set()
            last = _sample(pids)
            first = first or last
            restarts = sup.restarts
    finally:
        ws.close()
        sup.close()
    growth = {name: {k: last[name][k] - first[name][k] for k in last[name]} for name in last}
    p5 = float(np.percentile(rates, 5)) if rates else float("nan")
    med = statistics.median(rates) if rates else float("nan")
    v = {
        "soak_minutes": minutes,
        "soak_operations": len(statuses),
        "soak_operations_without_status": sum(s == "no status" for s in statuses),
        "soak_statuses": {s: statuses.count(s) for s in set(statuses)},
        "soak_growth": growth,
        "soak_loop_hz_median": med,
        "soak_loop_hz_p5": p5,
        "soak_remote_restarts": restarts,
        "soak_rss_series": series,
        "soak_growth_second_half": _second_half(series),
    }
    rows = [
        (
            f"soak, {minutes:g} min: operations",
            f"{len(statuses)}",
            ", ".join(f"{n} {s}" for s, n in sorted(v["soak_statuses"].items()))
            + f"; {v['soak_operations_without_status']} without a status (goal 0)",
        ),
        *[
            (
                f"  {name}: growth",
                f"{g['rss_mb']:+.1f} MB",
                f"threads {g['threads']:+.0f}, open files {g['files']:+.0f}; second half "
                f"{v['soak_growth_second_half'].get(name, float('nan')):+.1f} MB (goal <= 50 MB, none accumulating)",
            )
            for name, g in growth.items()
        ],
        (
            "  remote loop rate, 5th percentile",
            f"{p5:.1f} Hz",
            f"median {med:.1f} Hz, ratio {p5 / med:.2f} (goal >= 0.8)",
        ),
    ]
    return v, rows
