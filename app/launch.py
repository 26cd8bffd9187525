"""`teleservo serve`: the workstation started as a user starts it, and ended however it is ended.

The remote site is a child process (its own interpreter, so the page and the station never hold up its
control loop), restarted if it dies; or a thread of this process (``in_process``); or another machine's.
"""

from __future__ import annotations

import signal
import threading
from pathlib import Path

from app.remote_child import RemoteSupervisor, start_remote_child
from app.serve import Workstation
from app.station import StationConfig
from sim.priority import STATION_NICE, raise_priority


def _interrupt(signum: int, _frame) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def serve(
    host: str = "127.0.0.1",
    port: int = 8080,
    scene: str = "fixture",
    delay_s: float = 0.0,
    remote: str | None = None,
    seed: int = 0,
    key_file: Path | None = None,
    log_path: Path | None = None,
    jitter_s: float = 0.0,
    loss: float = 0.0,
    in_process: bool = False,
    world_error: str | None = None,
    guided: bool = False,
) -> None:
    """The workstation. The remote site runs as a child process (its own interpreter, so the page and
    the station never hold up its control loop), or in a thread of this one with ``in_process``, or is
    another machine's (``remote``)."""
    # a service manager's stop (SIGTERM) or a closed terminal (SIGHUP) ends it as Ctrl-C does, from the
    # start: the page closed, the child remote stopped (a SIGKILL, which no handler sees, the child
    # notices by itself). SIGINT too: started in the background by a shell, a process inherits SIGINT
    # ignored, and Python then sets no handler of its own, so `kill -INT` did nothing
    if threading.current_thread() is threading.main_thread():  # only the main thread may set handlers
        for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
            signal.signal(sig, _interrupt)
    child = None
    try:
        if remote is None and not in_process:
            child = RemoteSupervisor(
                lambda: start_remote_child(scene, seed, delay_s, jitter_s, loss, world_error=world_error)
            )
            remote = child.child.address
        where = "in this process" if remote is None else ("a child process at " if child else "") + remote
        # after the child has started (it sets its own), before this process's threads do
        _, priority = raise_priority(STATION_NICE, "station")
        config = StationConfig(
            scene,
            seed,
            delay_s,
            remote,
            key_file,
            log_path,
            jitter_s=jitter_s,
            loss=loss,
            world_error=world_error,
            link_key=child.child.key if child is not None else None,
        )
        ws = Workstation(host, port, config, guided=guided, supervisor=child)
        print(
            f"teleservo workstation on http://{host}:{port}  (scene {scene}, delay {delay_s:.2f} s each way, "
            f"remote {where}; {priority}; session log {log_path}; Ctrl-C to stop)",
            flush=True,
        )
        try:
            ws.run()
        finally:
            ws.close()
    except KeyboardInterrupt:
        pass
    finally:
        if child is not None:
            child.close()
