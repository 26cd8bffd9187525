"""The remote site's process killed in the middle of an operation (kill -9 of serve's child): the ground
says so at once, reports the operation lost and never runs it again, starts a new remote with a new key,
and the local model re-syncs from the new remote's first telemetry."""

from __future__ import annotations

import os
import signal
import threading
import time

from waiting import wait

from app.remote_child import RemoteSupervisor, start_remote_child
from app.station import Station, StationConfig
from sim.link.ground import GroundLink

DELAY_S = 0.3


def test_a_remote_killed_mid_operation_is_reported_lost_and_replaced(tmp_path):
    sup = RemoteSupervisor(lambda: start_remote_child("fixture", 0, DELAY_S))
    first = sup.child
    config = StationConfig(
        scene="fixture", delay_s=DELAY_S, remote=first.address, link_key=first.key, log_path=tmp_path / "s.log"
    )
    st = Station(config, sup)
    loop = threading.Thread(target=st.run, daemon=True)
    loop.start()
    try:
        wait(lambda: st.ready.is_set() and st.link.telemetry is not None, 60, "the first remote's telemetry")
        st.dispatch("positioning")
        wait(lambda: (st.link.telemetry or {}).get("cycles", 0) >= 5, 60, "the positioning to be running")
        op, old = st.watching, st.link
        os.kill(first.process.pid, signal.SIGKILL)
        killed = time.monotonic()
        wait(lambda: any("ended (exit code -9)" in t for _, t in st.link.notes), 10, "the ground to say so")
        # said within the link's silence timeout and a second (here: at its next tick, from the process)
        assert time.monotonic() - killed <= GroundLink.__dataclass_fields__["silence_s"].default + 1.0
        wait(lambda: any("ended (exit code -9)" in n for n in st.view.notes), 2, "the page's notes to show it")
        r = st.link.operations[op].result
        assert r["status"] == "lost" and "not re-run" in r["reason"]
        # a new remote, a new process and a new key; its telemetry comes, and the model follows it
        wait(lambda: st.link is not old and st.link.telemetry is not None, 90, "the new remote's telemetry")
        assert sup.restarts == 1
        assert sup.child.process.pid != first.process.pid and sup.child.key != first.key
        wait(
            lambda: max(abs(st.local.joints()[j] - v) for j, v in st.link.telemetry["joints"].items()) < 1e-3,
            10,
            "the model re-synced where the new remote's arm is",
        )
        # nothing was sent again: the new remote stays idle, and the lost op keeps its report
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            assert st.link.telemetry["operation"] is None
            time.sleep(0.1)
        assert st.link.operations[op].result["status"] == "lost"
    finally:
        st.close()
        sup.close()
    log = (tmp_path / "s.log").read_bytes()
    assert b"starting a new one" in log
