"""The remote site in its own process, across a real socket: the ground dispatches, the remote servos."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time

import pytest

from app.station import Station, StationConfig
from sim.experiment import spec
from sim.link.channel import DirectionSettings
from sim.link.clock import WallClock
from sim.link.ground import GroundLink
from sim.link.protocol import Endpoint
from sim.link.transport import ZmqCarrier

KEY = "a key shared by both processes, 40 bytes"


@pytest.fixture
def remote_process(free_port):
    env = dict(os.environ, TELESERVO_LINK_KEY=KEY, MUJOCO_GL="egl")
    address = f"tcp://127.0.0.1:{free_port}"
    proc = subprocess.Popen(
        [sys.executable, "-m", "app", "remote", "--listen", address, "--seed", "0", "--uplink-delay", "0.5"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    yield address, proc
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()


def poll_until(ground: GroundLink, done, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        ground.poll()
        if done():
            return True
        time.sleep(0.02)
    return False


def test_a_remote_process_runs_a_dispatched_operation_to_convergence(remote_process):
    address, proc = remote_process
    clock = WallClock()
    carrier = ZmqCarrier(address, False, DirectionSettings(delay_s=0.5), clock)
    ground = GroundLink(Endpoint(KEY.encode(), clock, carrier))
    try:
        # the remote builds its world and starts sending telemetry (half a second late)
        started = poll_until(ground, lambda: ground.telemetry is not None, 90.0)
        assert started, f"no telemetry from the remote process; it said: {proc.stdout.read() if proc.poll() else ''}"
        op = ground.dispatch(spec("positioning"))
        assert poll_until(ground, lambda: ground.result(op) is not None, 120.0)
        r = ground.result(op)
        assert r["status"] == "converged", r["reason"]
        assert r["final_image_error_px"] < 0.12
        d = ground.operations[op]
        assert d.started - d.sent >= 1.0  # 0.5 s up and 0.5 s down, on the wall clock
        state = ground.state()
        assert state.up and state.uplink_delay_s >= 0.5 and state.downlink_delay_s >= 0.5
        assert ground.telemetry["realtime_factor"] > 0.2
    finally:
        carrier.close()


def test_the_ground_station_connects_to_a_remote_process_and_latches_its_estop(remote_process, monkeypatch):
    address, _ = remote_process
    monkeypatch.setenv("TELESERVO_LINK_KEY", KEY)
    st = Station(StationConfig(remote=address, delay_s=0.5))

    thread = threading.Thread(target=st.run, daemon=True)
    thread.start()
    try:
        end = time.monotonic() + 90
        while st.link.telemetry is None and time.monotonic() < end:
            time.sleep(0.1)
        assert st.link.telemetry is not None, "no telemetry from the remote process"
        st.estop()
        end = time.monotonic() + 10
        while "E-STOP LATCHED" not in st.view.remote and time.monotonic() < end:
            time.sleep(0.1)
        assert "E-STOP LATCHED" in st.view.remote
        assert "link up" in st.view.link
        st.reset()
        end = time.monotonic() + 10
        while "E-STOP" in st.view.remote and time.monotonic() < end:
            time.sleep(0.1)
        assert "E-STOP" not in st.view.remote
    finally:
        st.close()
        thread.join(10)
