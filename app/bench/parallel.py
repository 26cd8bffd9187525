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

from app.campaign.pool import cores, on_processes, run_all
from app.campaign.runs import Run, execute

RUNS = [
    Run("home", op, 1.0, "default", seed) for op in ("positioning", "alignment", "insertion") for seed in (1, 2, 3, 4)
]


def _same(a: list[dict], b: list[dict]) -> bool:
    def figures(r: dict) -> dict:
        return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items() if k != "wall_s"}

    return [figures(r) for r in a] == [figures(r) for r in b]


def _one_worker(runs: list[Run]) -> list[dict]:
    """The runs one after another in one worker process, with a worker's one thread."""
    out: list = [None] * len(runs)
    on_processes(execute, runs, 1, out.__setitem__)
    return out


def bench_parallel(workers: int = 2) -> tuple[dict, list[tuple[str, str, str]]]:
    load = os.getloadavg()[0]
    timed = {}
    results = {}
    for name, go in (
        ("serial", lambda: run_all(execute, RUNS, workers=1, progress=False)),
        ("workers", lambda: run_all(execute, RUNS, workers=workers, progress=False)),
        ("one_thread", lambda: _one_worker(RUNS)),
    ):
        t = time.perf_counter()
        results[name] = go()
        timed[name] = time.perf_counter() - t
    same = _same(results["serial"], results["workers"]) and _same(results["serial"], results["one_thread"])
    v = {
        "parallel_serial_s": timed["serial"],
        "parallel_workers_s": timed["workers"],
        "parallel_one_thread_s": timed["one_thread"],
        "parallel_workers": workers,
        "parallel_speedup": timed["serial"] / timed["workers"],
        "parallel_speedup_vs_one_thread": timed["one_thread"] / timed["workers"],
        "parallel_identical": same,
        "parallel_load_before": load,
    }
    rows = [
        (
            f"{len(RUNS)} servo runs, {workers} workers against serial",
            f"{v['parallel_speedup']:.2f}x",
            f"{timed['workers']:.0f} s against {timed['serial']:.0f} s in this run; goal 1.7x on {cores()} cores; "
            f"load average {load:.1f} before",
        ),
        (
            "  against one worker's one thread",
            f"{v['parallel_speedup_vs_one_thread']:.2f}x",
            f"{timed['one_thread']:.0f} s: serial, llvmpipe renders on more threads than one",
        ),
        ("  every run's figures identical", "yes" if same else "NO", "all three ways; all but the wall time"),
    ]
    return v, rows
