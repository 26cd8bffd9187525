"""The campaign's table: one row per run, appended as each run ends, so a stopped campaign resumes.

CSV, written with the standard library and read back typed; pandas reads it as it is
(``pandas.read_csv``). Floats are written in full (``repr``), so a figure read back is the one measured.
"""

from __future__ import annotations

import csv
import math
import statistics
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from app.campaign.runs import Run

INPUTS = ("scene", "operation", "script", "calibration_scale", "world_error", "seed", "delay_s")
FIGURES = ("error_mm", "error_deg", "peer_mm", "peer_deg", "start_mm", "start_deg", "sim_s", "wall_s")
COLUMNS = (*INPUTS, "status", "ok", "reason", *FIGURES, "gestures", "commit")
_FLOATS = {"calibration_scale", "delay_s", *FIGURES}
_INTS = {"seed", "gestures"}


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def _typed(column: str, text: str) -> Any:
    if column in _FLOATS:
        return float(text) if text else float("nan")
    if column in _INTS:
        return int(text)
    if column == "ok":
        return text == "true"
    return text


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The rows already written (none when there is no table yet)."""
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return [{k: _typed(k, v) for k, v in r.items() if k in COLUMNS} for r in csv.DictReader(f)]


def append_row(path: Path, row: dict[str, Any]) -> None:
    """One more row, on disk at once; the header with the first."""
    new = not path.exists() or path.stat().st_size == 0
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a", newline="") as f:
        w = csv.writer(f)
        if new:
            w.writerow(COLUMNS)
        w.writerow([_cell(row.get(c, "")) for c in COLUMNS])


def write_rows(path: Path, rows: list[dict[str, Any]]) -> None:
    """The whole table at once (the rows in the order given), replacing the file only when written."""
    part = path.with_suffix(".csv.part")
    part.unlink(missing_ok=True)
    for row in rows:
        append_row(part, row)
    part.replace(path)


def row_key(row: dict[str, Any]) -> tuple:
    return Run(**{k: row[k] for k in INPUTS}).key()


def _stats(values: list[float]) -> dict[str, float]:
    xs = sorted(v for v in values if not math.isnan(v))
    if not xs:
        return {"median": float("nan"), "p95": float("nan"), "max": float("nan")}
    # p95 by the nearest rank: a value that was measured, never one in between
    return {"median": statistics.median(xs), "p95": xs[max(0, math.ceil(0.95 * len(xs)) - 1)], "max": xs[-1]}


CELL = ("scene", "operation", "script", "calibration_scale", "world_error", "delay_s")


def summarise(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each cell of the sweep (every input but the seed): runs, success rate, and the median, p95 and max
    of its errors, over the runs that succeeded (the rate says how many did)."""
    cells: dict[tuple, list[dict]] = {}
    for r in rows:
        cells.setdefault(tuple(r[c] for c in CELL), []).append(r)
    out = []
    for key, rs in sorted(cells.items(), key=lambda kv: tuple(str(x) for x in kv[0])):
        ok = [r for r in rs if r["ok"]]
        s = dict(zip(CELL, key, strict=True)) | {
            "runs": len(rs),
            "succeeded": len(ok),
            "success_rate": len(ok) / len(rs),
        }
        for fig in ("error_mm", "error_deg", "peer_mm"):
            s |= {f"{fig}_{k}": v for k, v in _stats([r[fig] for r in ok]).items()}
        s["failures"] = "; ".join(f"seed {r['seed']}: {r['status']}: {r['reason']}"[:160] for r in rs if not r["ok"])
        out.append(s)
    return out


def write_summary(path: Path, summary: list[dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(summary[0]) if summary else list(CELL))
        w.writeheader()
        for s in summary:
            w.writerow({k: _cell(v) for k, v in s.items()})
