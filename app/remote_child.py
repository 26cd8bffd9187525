"""The remote site as a child process of `teleservo serve` (the default): one command for the user, and
no interpreter lock shared between the remote's control loop and the page and the station.

The child is `teleservo remote` on a free loopback port with a fresh link key, handed over in its
environment (no file is left behind, however either process ends); it prints its address when it listens,
and the station connects to it. It watches this process and ends itself when this process has gone, by
whatever means (``--parent``). The uplink's delay, jitter and loss are the child's (it holds commands
for them); the downlink's are the station's.
"""

from __future__ import annotations

import os
import secrets
import signal
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field

from sim.link.protocol import KEY_ENV

READY_PREFIX = "teleservo remote site on "


@dataclass
class RemoteChild:
    process: subprocess.Popen
    address: str
    key: bytes  # the link's key, for the station

    def close(self, timeout_s: float = 10.0) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout_s)


@dataclass
class RemoteSupervisor:
    """The child remote, and a new one started in its place when it has died (a crash, a kill -9): a new
    process with a new key. It never re-sends what the old one was running (the station reports it lost)."""

    start: Callable[[], RemoteChild]
    child: RemoteChild = field(init=False)
    restarts: int = 0

    def __post_init__(self) -> None:
        self.child = self.start()

    def ended(self) -> int | None:
        """The child's exit code once it has ended, else None."""
        return self.child.process.poll()

    @staticmethod
    def crashed(code: int) -> bool:
        """Whether an exit code is a crash (an error, a kill), not a stop asked for (0, SIGINT, SIGTERM)."""
        return code not in (0, -signal.SIGINT, -signal.SIGTERM)

    def restart(self) -> RemoteChild:
        """A new child in place of the one that ended; ValueError with its last words if it does not start."""
        self.child = self.start()
        self.restarts += 1
        return self.child

    def close(self) -> None:
        self.child.close()


def start_remote_child(
    scene: str,
    seed: int,
    delay_s: float,
    jitter_s: float = 0.0,
    loss: float = 0.0,
    rate_hz: float = 25.0,
    world_error: str | None = None,
    nice: int | None = None,
    whole_frames: bool = False,
) -> RemoteChild:
    """Start `teleservo remote` and wait until it listens; ValueError with its last words if it does not."""
    key = secrets.token_hex(32).encode()
    cmd = [
        sys.executable,
        "-m",
        "app",
        "remote",
        "--listen",
        "tcp://127.0.0.1:*",
        "--parent",
        str(os.getpid()),
        "--scene",
        scene,
        "--seed",
        str(seed),
        "--uplink-delay",
        str(delay_s),
        "--uplink-jitter",
        str(jitter_s),
        "--uplink-loss",
        str(loss),
        "--rate",
        str(rate_hz),
        *(["--world-error", world_error] if world_error else []),
        *(["--nice", str(nice)] if nice is not None else []),
        *(["--whole-frames"] if whole_frames else []),
    ]
    env = {**os.environ, KEY_ENV: key.decode()}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1, env=env)
    said = []
    for line in proc.stdout:
        said.append(line.rstrip())
        if line.startswith(READY_PREFIX):
            address = line[len(READY_PREFIX) :].split()[0]
            _drain(proc)
            return RemoteChild(proc, address, key)
    proc.wait()
    raise ValueError("the remote site did not start: " + " / ".join(said[-5:]))


def _drain(proc: subprocess.Popen) -> None:
    """Pass the child's later output on to ours, so its notes and errors are not lost."""
    import threading

    def pump() -> None:
        for line in proc.stdout:
            print(f"[remote] {line.rstrip()}", flush=True)

    threading.Thread(target=pump, name="remote output", daemon=True).start()
