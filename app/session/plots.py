"""Image error against time, as the remote reported it and as the local model predicted it (PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: files only
import matplotlib.pyplot as plt

CYCLE_S = 1.0 / 25.0  # the executor's cycle on both sites


def plot_errors(reports, out_dir: Path) -> list[Path]:
    """One PNG per dispatched operation: max image error (px, log scale) against time since it began."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for n, rep in enumerate(reports, 1):
        remote = rep.remote.get("error_history_px") or []
        if not remote:
            continue
        fig, ax = plt.subplots(figsize=(7, 4), dpi=100)
        ax.semilogy([k * CYCLE_S for k in range(len(remote))], remote, label="remote (telemetry)", color="tab:blue")
        predicted = rep.remote.get("predicted_error_history_px") or []
        if predicted:
            ax.semilogy(
                [k * CYCLE_S for k in range(len(predicted))],
                predicted,
                "--",
                label="local model (predicted)",
                color="tab:orange",
            )
        preview = rep.preview.get("error_history_px") or []
        if preview:
            ax.semilogy([k / 12.5 for k in range(len(preview))], preview, ":", label="preview", color="tab:green")
        ax.set_xlabel("time since the operation began (s)")
        ax.set_ylabel("largest image error (px)")
        mm = rep.remote.get("final_task_error_mm")
        ax.set_title(f"{n}. {rep.kind}: {rep.status}" + (f", {mm:.3f} mm in the true world" if mm == mm else ""))
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        fig.tight_layout()
        path = out_dir / f"{n:02d}-{rep.kind.replace(' ', '-')}.png"
        fig.savefig(path)
        plt.close(fig)
        paths.append(path)
    return paths
