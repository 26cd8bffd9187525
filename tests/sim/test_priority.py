"""The sites' scheduling priorities: raised where the system allows, said plainly where it does not."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from app.remote_child import start_remote_child
from sim.priority import ONBOARD_NICE, raise_priority, station_priority


def _may_raise(nice: int) -> bool:
    """Whether this system lets a process raise itself to ``nice`` (asked of a throwaway process)."""
    code = f"import os; os.setpriority(os.PRIO_PROCESS, 0, {nice})"
    return subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0


def test_a_raise_the_system_refuses_leaves_the_priority_and_says_why(monkeypatch):
    def refuse(*_):
        raise PermissionError(1, "Operation not permitted")

    now = os.getpriority(os.PRIO_PROCESS, 0)
    monkeypatch.setattr(os, "setpriority", refuse)
    nice, said = raise_priority(now - 5, "on-board loop")
    assert nice == now
    assert said == f"on-board loop at nice {now}: raising it to {now - 5} needs CAP_SYS_NICE"


def test_the_station_at_nice_0_for_a_block_comes_back_after():
    was = os.getpriority(os.PRIO_PROCESS, 0)
    with station_priority(raised=False) as said:
        assert os.getpriority(os.PRIO_PROCESS, 0) == max(was, 0)
        assert said == "station at nice 0"
    assert os.getpriority(os.PRIO_PROCESS, 0) == (was if was >= 0 or _may_raise(was) else 0)


def test_every_thread_of_the_remote_child_runs_at_the_on_board_priority():
    """Raised before the world and its renderer are built, so the renderer's threads inherit it."""
    child = start_remote_child("home", 0, 0.0)
    try:
        expected = ONBOARD_NICE if _may_raise(ONBOARD_NICE) else os.getpriority(os.PRIO_PROCESS, 0)
        tasks = list(Path(f"/proc/{child.process.pid}/task").iterdir())
        names = {t.name: (t / "comm").read_text().strip() for t in tasks}
        nices = {t.name: int((t / "stat").read_text().rsplit(")", 1)[1].split()[16]) for t in tasks}
        render = [tid for tid, n in names.items() if n.startswith("llvmpipe")]
        assert render, f"no renderer threads among {sorted(names.values())}"
        assert all(nices[t] == expected for t in [str(child.process.pid), *render]), (names, nices)
    finally:
        child.close()
