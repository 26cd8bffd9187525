"""`teleservo bench`: medians of repeated runs, printed beside their references and written as JSON.

One module a section (rendering, tracking, servo, link); each is imported when its section runs.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from app.campaign.pool import Pool


def _sim() -> tuple[dict, list[tuple[str, str, str]]]:
    from app.bench.rendering import bench_sim

    return bench_sim()


def _tracking() -> tuple[dict, list[tuple[str, str, str]]]:
    from app.bench.tracking import bench_tracking

    return bench_tracking()


def _servo(seeds: int = 10, pool: Pool | None = None) -> tuple[dict, list[tuple[str, str, str]]]:
    from app.bench.servo import bench_servo

    return bench_servo(seeds=seeds, plot_path=Path(SERVO_PLOT), log=lambda _line: None, pool=pool)


def _link() -> tuple[dict, list[tuple[str, str, str]]]:
    from app.bench.link import bench_link

    return bench_link()


def _session(pool: Pool | None = None) -> tuple[dict, list[tuple[str, str, str]]]:
    from app.bench.session import bench_session

    return bench_session(pool=pool)


def _ui() -> tuple[dict, list[tuple[str, str, str]]]:
    from app.bench.ui import bench_ui

    return bench_ui()


def _faults() -> tuple[dict, list[tuple[str, str, str]]]:
    from app.bench.faults import bench_faults

    return bench_faults()


def _parallel(pool: Pool | None = None) -> tuple[dict, list[tuple[str, str, str]]]:
    from app.bench.parallel import bench_parallel

    return bench_parallel(max(2, pool.workers) if pool else 2)


def _soak(minutes: float = 30.0) -> tuple[dict, list[tuple[str, str, str]]]:
    from app.bench.soak import bench_soak

    return bench_soak(minutes)


def _demos(pool: Pool | None = None) -> tuple[dict, list[tuple[str, str, str]]]:
    from app.bench.demos import SEEDS, bench_demos

    return bench_demos(SEEDS, pool=pool)


SERVO_PLOT = "bench_servo.png"
SECTIONS: dict[str, Callable[..., tuple[dict, list[tuple[str, str, str]]]]] = {
    "sim": _sim,
    "tracking": _tracking,
    "servo": _servo,
    "link": _link,
    "session": _session,
    "ui": _ui,
    "demos": _demos,
    "faults": _faults,
    "parallel": _parallel,
    "soak": _soak,
}
ON_REQUEST = ("soak",)  # long: run only when named, never in the whole bench


POOLED = ("servo", "session", "demos", "parallel")  # their runs are spread over --workers processes or --ray


def run_bench(
    sections: list[str],
    json_path: Path | None,
    seeds: int = 10,
    minutes: float = 30.0,
    workers: int = 1,
    ray: str | None = None,
) -> dict:
    results: dict = {}
    pool = Pool(workers, ray)
    for name in sections or [s for s in SECTIONS if s not in ON_REQUEST]:
        if name == "servo":
            values, rows = SECTIONS[name](seeds, pool)
        elif name in POOLED:
            values, rows = SECTIONS[name](pool)
        elif name == "soak":
            values, rows = SECTIONS[name](minutes)
        else:
            values, rows = SECTIONS[name]()
        results.update(values)
        print(f"[{name}]")
        for what, ours, ref in rows:
            print(f"  {what:<36} {ours:>18}   {ref}")
    if json_path is not None:
        existing = json.loads(json_path.read_text()) if json_path.exists() else {}
        existing.update(results)
        json_path.write_text(json.dumps(existing, indent=2) + "\n")
    return results
