"""The paper's claim in one picture: final error in the true world against calibration error, the
servo beside look-then-move, one colour per operation."""

from __future__ import annotations

import math
import statistics
from pathlib import Path
from typing import Any

FLOOR_MM = 1e-3  # a log axis shows nothing at 0


def plot_campaign(rows: list[dict[str, Any]], path: Path, title: str) -> Path | None:
    """Final error (mm) against calibration-error scale; None when no run measured an error."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [r for r in rows if r["ok"] and math.isfinite(r["error_mm"])]
    if not done:
        return None
    ops = sorted({(r["scene"], r["operation"] if r["operation"] != "script" else Path(r["script"]).stem) for r in done})
    fig, ax = plt.subplots(figsize=(7.6, 4.8), dpi=100)
    colours = plt.get_cmap("tab10")
    for n, (scene, op) in enumerate(ops):
        mine = [r for r in done if r["scene"] == scene and (r["operation"] == op or Path(r["script"]).stem == op)]
        scales = sorted({r["calibration_scale"] for r in mine})
        for key, style, who in (("error_mm", "-o", "servo"), ("peer_mm", "--s", "look-then-move")):
            pts = [(r["calibration_scale"], r[key]) for r in mine if math.isfinite(r[key])]
            if not pts:
                continue
            ax.scatter([s for s, _ in pts], [max(v, FLOOR_MM) for _, v in pts], s=7, color=colours(n), alpha=0.35)
            at = [s for s in scales if any(x == s for x, _ in pts)]
            med = [statistics.median(v for x, v in pts if x == s) for s in at]
            ax.plot(at, [max(v, FLOOR_MM) for v in med], style, color=colours(n), label=f"{op} ({scene}), {who}")
    ax.set_yscale("log")
    ax.set_xlabel("calibration error (times the default errors)")
    ax.set_ylabel("final error in the true world (mm)")
    ax.set_title(f"{title}: median and every run that succeeded", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
