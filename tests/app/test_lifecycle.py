"""`teleservo serve` ended every way a user or a service manager ends it (SIGTERM, SIGINT, SIGHUP,
SIGKILL): its child remote ends with it, and no process of it and no key file is left behind."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from waiting import until


def _children(pid: int) -> list[int]:
    """The live processes whose parent is ``pid``."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"  # a zombie has ended; only its parent's wait is missing


def _serving(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def _key_files() -> set[str]:
    return {p.name for p in Path(tempfile.gettempdir()).glob("teleservo-key-*")}


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP, signal.SIGKILL])
def test_serve_ended_any_way_leaves_no_remote_and_no_key_file(sig, free_port, tmp_path):
    keys = _key_files()
    serve = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "app",
            "serve",
            "--port",
            str(free_port),
            "--delay",
            "0.2",
            "--log",
            str(tmp_path / "s.log"),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        assert until(lambda: _children(serve.pid), 120, poll_s=0.2), "serve started no remote"
        (child,) = _children(serve.pid)
        assert "remote" in Path(f"/proc/{child}/cmdline").read_text()
        assert until(lambda: b"--parent" in Path(f"/proc/{child}/cmdline").read_bytes(), 5)
        # the page served: the workstation is up, the remote listening and the station connected
        assert until(lambda: _serving(free_port), 120, poll_s=0.2), "the page never came up"
        os.kill(serve.pid, sig)
        serve.wait(30)
        ended = time.monotonic()
        # a liveness bound, not a speed claim: the remote watches for its parent every 0.2 s
        assert until(lambda: not _alive(child), 20, poll_s=0.05), f"the remote outlived serve ({sig.name})"
        print(f"{sig.name}: the remote gone {time.monotonic() - ended:.2f} s after serve")
        assert _key_files() <= keys  # no key file left behind
    finally:
        if serve.poll() is None:
            serve.kill()
            serve.wait(10)
