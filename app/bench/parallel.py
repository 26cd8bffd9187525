"""`teleservo bench parallel`: the same runs one after another and over worker processes, in one run.

Twelve of the fixture's servo runs (its three tasks, four seeds) go through ``app.campaign.pool``
serially in this process, then over 2 spawned workers. The figures must come out identical; the wall
times give the speed-up (goal: 1.7x on two cores). The machine's load average is reported beside
them, since other work on the machine takes cores from the workers and not from the serial run alone.
"""

from __future__ import annotations

import math
import os
import time

from app.campaign.pool import cores, run_all
from app.campaign.runs import Run, execute

RUNS = [
    Run("home", op, 1.0, "default", seed) for op in ("positioning", "alignment", "insertion") for seed in (1, 2, 3, 4)
]


def _same(a: list[dict], b: list[dict]) -> bool:
    def figures(r: dict) -> dict:
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items() if k != "wall_s"}

    return [figures(r) for r in a] == [figures(r) for r in b]


def bench_parallel(workers: int = 2) -> tuple[dict, list[tuple[str, str, str]]]:
    load = os.getloadavg()[0]
    t = time.perf_counter()
    serial = run_all(execute, RUNS, workers=1, progress=False)
    serial_s = time.perf_counter() - t
    t = time.perf_counter()
    spread = run_all(execute, RUNS, workers=workers, progress=False)
    spread_s = time.perf_counter() - t
    same = _same(serial, spread)
    v = {
        "parallel_serial_s": serial_s,
        "parallel_workers_s": spread_s,
        "parallel_workers": workers,
        "parallel_speedup": serial_s / spread_s,
        "parallel_identical": same,
        "parallel_load_before": load,
    }
    rows = [
        (
            f"{len(RUNS)} servo runs, {workers} workers against serial",
            f"{v['parallel_speedup']:.2f}x",
            f"{spread_s:.0f} s against {serial_s:.0f} s in this run; goal 1.7x on {cores()} cores; "
            f"load average {load:.1f} before",
        ),
        ("  every run's figures identical", "yes" if same else "NO", "all but the wall time, nan for nan"),
    ]
    return v, rows
