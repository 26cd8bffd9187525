"""`teleservo campaign CAMPAIGN.toml`: a sweep of headless runs to a table, a summary and a plot.

``spec`` reads the sweep, ``runs`` is one run (the project's own experiments and demos), ``pool``
spreads the runs over worker processes or a Ray cluster, ``table`` writes a row per run as each ends
(so a campaign resumes where it stopped) and summarises each cell, ``plot`` draws the paper's claim.
"""

from __future__ import annotations

import math
import subprocess
from collections.abc import Callable
from pathlib import Path

from app.campaign.plot import plot_campaign
from app.campaign.pool import Crashed, run_all
from app.campaign.runs import crashed, execute
from app.campaign.spec import Campaign, load_campaign
from app.campaign.table import append_row, read_rows, row_key, summarise, write_rows, write_summary

__all__ = ["Campaign", "load_campaign", "run_campaign"]
REPO = Path(__file__).resolve().parents[2]


def commit() -> str:
    """The code's commit, "+changes" when the work tree differs from it ("unknown" outside git)."""
    try:
        head = subprocess.run(
            ["git", "-C", str(REPO), "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True, check=True
        )
        dirty = subprocess.run(
            ["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head.stdout.strip() + ("+changes" if dirty.stdout.strip() else "")


def run_campaign(
    campaign: Campaign,
    workers: int = 1,
    ray: str | None = None,
    log: Callable[[str], None] = print,
    progress: bool | None = None,
) -> list[dict]:
    """Every run of the campaign not yet in its table, then the summary and the plot: all the rows."""
    table = campaign.out / "runs.csv"
    done = {row_key(r) for r in read_rows(table)}
    todo = [r for r in campaign.runs if r.key() not in done]
    log(
        f"campaign {campaign.name}: {len(campaign.runs)} runs, {len(campaign.runs) - len(todo)} already in {table}, "
        f"{len(todo)} to run on " + (f"Ray ({ray})" if ray else f"{workers} worker{'s' * (workers > 1)}")
    )
    code = commit()

    def record(i: int, result) -> None:
        row = crashed(todo[i], result.reason) if isinstance(result, Crashed) else result
        row["commit"] = code
        append_row(table, row)

    run_all(execute, todo, workers, ray=ray, on_result=record, desc=campaign.name, progress=progress)
    # the table in the campaign's order (seed order within each cell), whatever order the runs ended in;
    # rows of runs the campaign no longer names stay, after its own
    order = {r.key(): n for n, r in enumerate(campaign.runs)}
    every = sorted(read_rows(table), key=lambda r: order.get(row_key(r), len(order)))
    write_rows(table, every)
    mine = [r for r in every if row_key(r) in order]
    summary = summarise(mine)
    write_summary(campaign.out / "summary.csv", summary)
    for s in summary:
        what = s["operation"] if s["operation"] != "script" else Path(s["script"]).name
        log(
            f"  {s['scene']:>6} {what:<24} x{s['calibration_scale']:<4g} {s['world_error']:<10} "
            f"{s['succeeded']:>3}/{s['runs']:<3} median {s['error_mm_median']:.3f} mm, p95 {s['error_mm_p95']:.3f}, "
            f"max {s['error_mm_max']:.3f}"
            + (f"; look-then-move {s['peer_mm_median']:.2f} mm" if math.isfinite(s["peer_mm_median"]) else "")
        )
    plot = plot_campaign(mine, campaign.out / "plot.png", campaign.name)
    log(f"table {table}, summary {campaign.out / 'summary.csv'}" + (f", plot {plot}" if plot else ""))
    return mine
