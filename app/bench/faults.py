"""`teleservo bench faults`: each fault injected several times, and how the sites came through it.

- **The remote's process killed** (SIGKILL of serve's child) while a positioning servoes, on the wall
  clock: how long the ground took to say so (`detected_s`), and until a new remote's telemetry came
  (`recovered_s`).
- **A link outage** of 10 s both ways while an insertion servoes, on the simulated clock: how long the
  remote took to stop after the last message it heard (`detected_s`), and from the link's return until the
  ground had the result (`recovered_s`).

For both: operations that ended with no report at the ground (must be 0), and operations the remote
started more than once (commands executed twice: must be 0).
"""

from __future__ import annotations

import os
import signal
import statistics
import threading
import time
from collections import Counter
from pathlib import Path
from tempfile import TemporaryDirectory

import numpy as np

from app.bench.timing import until
from app.remote_child import RemoteSupervisor, start_remote_child
from app.station import Station, StationConfig
from sim.calibration import CalibrationError
from sim.experiment import Experiment, spec
from sim.link.channel import LinkSettings
from sim.link.log import read_log
from sim.linked import LinkedSites

REPEATS = 3
DELAY_S = 0.3  # each way, for the crash (on the wall clock)
OUTAGE_S = 10.0


def _starts(log: Path) -> Counter:
    """How many times the remote said it started each operation, as the ground's session log has it."""
    return Counter(r.body["op"] for r in read_log(log) if r.direction == "down" and r.kind == "started")


def _crash(tmp: Path, k: int) -> dict:
    sup = RemoteSupervisor(lambda: start_remote_child("fixture", k, DELAY_S))
    first = sup.child
    log = tmp / f"crash-{k}.log"
    config = StationConfig(
        scene="fixture", seed=k, delay_s=DELAY_S, remote=first.address, link_key=first.key, log_path=log
    )
    st = Station(config, sup)
    threading.Thread(target=st.run, daemon=True).start()
    out = {"detected_s": float("nan"), "recovered_s": float("nan"), "unreported": 0, "twice": 0}
    try:
        if not until(lambda: st.ready.is_set() and st.link.telemetry is not None, 60):
            return {**out, "failed": "no telemetry from the first remote"}
        st.dispatch("positioning")
        until(lambda: (st.link.telemetry or {}).get("cycles", 0) >= 5, 60)
        old = st.link
        os.kill(first.process.pid, signal.SIGKILL)
        t = time.monotonic()
        if until(lambda: any("ended (exit code" in n for _, n in st.link.notes), 10):
            out["detected_s"] = time.monotonic() - t
        # the link to the new remote (not the old one, whose last telemetry is the dead remote's)
        if until(lambda: st.link is not old and st.link.telemetry is not None, 90):
            out["recovered_s"] = time.monotonic() - t
        # what the new remote does over three seconds: nothing, unless a command ran twice
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            out["twice"] = max(out["twice"], int((st.link.telemetry or {}).get("operation") is not None))
            time.sleep(0.1)
        out["unreported"] = sum(d.result is None for d in st.link.operations.values())
    finally:
        st.close()
        sup.close()
    out["twice"] += sum(n > 1 for n in _starts(log).values())
    return out


def _outage(ex: Experiment, believed, tmp: Path, k: int) -> dict:
    q0 = ex.start_pose(np.random.default_rng(k))[0]
    ex.reset(q0)
    log = tmp / f"outage-{k}.log"
    ls = LinkedSites(ex.world, believed, LinkSettings.symmetric(1.0), renderer=ex.renderer, seed=k, log_path=log)
    out = {"detected_s": float("nan"), "recovered_s": float("nan"), "unreported": 0, "twice": 0}
    op = ls.ground.dispatch(spec("insertion"))
    ls.run_until(lambda: ls.remote.executor.running and ls.remote.executor.progress.cycles >= 10, 20.0)
    ls.outage(OUTAGE_S)
    back = ls.clock.now() + OUTAGE_S
    if ls.run_until(lambda: ls.remote.silent, OUTAGE_S):  # (the step it fell silent in)
        # from the last message it heard: those in flight when the link went came in after it went
        out["detected_s"] = ls.clock.now() - ls.remote.link.last_heard
    ls.run_for(max(0.0, back - ls.clock.now()))
    if ls.run_until(lambda: ls.ground.result(op) is not None, 30.0):
        out["recovered_s"] = ls.ground.operations[op].result_arrived - back
    out["unreported"] = sum(d.result is None for d in ls.ground.operations.values())
    ls.close()
    out["twice"] = sum(n > 1 for n in _starts(log).values())
    return out


def _summary(runs: list[dict], key: str) -> dict:
    det = [r["detected_s"] for r in runs if np.isfinite(r["detected_s"])]
    rec = [r["recovered_s"] for r in runs if np.isfinite(r["recovered_s"])]
    return {
        f"{key}_detected_s": statistics.median(det) if det else float("nan"),
        f"{key}_detected_s_max": max(det) if det else float("nan"),
        f"{key}_recovered_s": statistics.median(rec) if rec else float("nan"),
        f"{key}_recovered_s_max": max(rec) if rec else float("nan"),
        f"{key}_recovered": len(rec),
        f"{key}_runs": len(runs),
        f"{key}_unreported": sum(r["unreported"] for r in runs),
        f"{key}_executed_twice": sum(r["twice"] for r in runs),
    }


def bench_faults(repeats: int = REPEATS) -> tuple[dict, list[tuple[str, str, str]]]:
    with TemporaryDirectory() as d:
        tmp = Path(d)
        crashes = [_crash(tmp, k) for k in range(repeats)]
        ex = Experiment()
        believed = CalibrationError.sample(0).believed(ex.truth)
        outages = [_outage(ex, believed, tmp, k) for k in range(repeats)]
        ex.close()
    v = {**_summary(crashes, "crash"), **_summary(outages, "outage")}
    rows = [
        (
            "remote killed mid-operation: said",
            f"{v['crash_detected_s']:.2f} s",
            f"max {v['crash_detected_s_max']:.2f} s of {v['crash_runs']} kills; goal <= the 5 s silence timeout + 1 s",
        ),
        (
            "  a new remote's telemetry",
            f"{v['crash_recovered_s']:.1f} s",
            f"max {v['crash_recovered_s_max']:.1f} s; {v['crash_recovered']} of {v['crash_runs']} recovered",
        ),
        (
            "link out 10 s both ways: remote stopped",
            f"{v['outage_detected_s']:.2f} s",
            f"after the last message heard; max {v['outage_detected_s_max']:.2f} s (its silence timeout: 5 s)",
        ),
        (
            "  the result at the ground",
            f"{v['outage_recovered_s']:.1f} s",
            f"after the link came back; max {v['outage_recovered_s_max']:.1f} s; "
            f"{v['outage_recovered']} of {v['outage_runs']}",
        ),
        (
            "operations lost without a report",
            f"{v['crash_unreported'] + v['outage_unreported']}",
            "goal 0 (a killed remote's operation is reported lost)",
        ),
        (
            "commands executed twice",
            f"{v['crash_executed_twice'] + v['outage_executed_twice']}",
            "goal 0",
        ),
    ]
    return v, rows
