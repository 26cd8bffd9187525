"""`teleservo bench demos`: the floppy insertion's phase 1 over seeds, headless, through the link.

Each seed draws the world's errors the demo names (the disk slipped up to 5 mm and 5 degrees in the
gripper, the drive up to 10 mm and 3 degrees off its model) and the believed calibration's default
errors; a simulated operator clicks where the features are, as the guided steps ask, and looks at each
highlighted pick. The mouth error is measured in the true world at the end of phase 1.
"""

from __future__ import annotations

import statistics

from app.demo.run import MOUTH_DEG, MOUTH_MM, run_floppy

SEEDS = 20
DELAY_S = 3.0


def bench_demos(seeds: int = SEEDS) -> tuple[dict, list[tuple[str, str, str]]]:
    runs = [run_floppy(seed, DELAY_S, log=lambda _line: None) for seed in range(1, seeds + 1)]
    done = [r for r in runs if r.get("status") == "converged"]
    lateral = [r["mouth"]["lateral_mm"] for r in done]
    deg = [r["mouth"]["angle_deg"] for r in done]
    times = [r["phase1_sim_time_s"] for r in done]
    clicks = [r["clicks"] for r in runs if r.get("clicks") is not None]
    failures = {r["seed"]: r.get("reason", "") for r in runs if r.get("status") != "converged"}
    med = statistics.median
    values = {
        "floppy_phase1_converged_rate": len(done) / len(runs),
        "floppy_at_mouth_rate": sum(bool(r.get("at_mouth")) for r in runs) / len(runs),
        "floppy_mouth_error_mm": med(lateral) if lateral else float("nan"),
        "floppy_mouth_error_mm_max": max(lateral) if lateral else float("nan"),
        "floppy_mouth_error_deg": med(deg) if deg else float("nan"),
        "floppy_mouth_error_deg_max": max(deg) if deg else float("nan"),
        "floppy_phase1_time_s": med(times) if times else float("nan"),
        "floppy_clicks_median": med(clicks) if clicks else float("nan"),
        "floppy_failures": failures,
    }
    rows = [
        ("floppy phase 1 converged", f"{len(done)}/{len(runs)} seeds", f"{DELAY_S:g} s each way, default errors"),
        (
            "floppy mouth error (median, max)",
            f"{values['floppy_mouth_error_mm']:.2f}, {values['floppy_mouth_error_mm_max']:.2f} mm",
            f"goal {MOUTH_MM} mm (off the insertion axis, true world)",
        ),
        (
            "floppy angle from parallel",
            f"{values['floppy_mouth_error_deg']:.2f}, {values['floppy_mouth_error_deg_max']:.2f} deg",
            f"goal {MOUTH_DEG} deg",
        ),
        ("floppy phase 1 time (median)", f"{values['floppy_phase1_time_s']:.1f} s", "sim time, dispatch to converged"),
        ("floppy clicks (median)", f"{values['floppy_clicks_median']:.0f}", "goal <= 15 on the images"),
    ]
    rows += [(f"  seed {s} failed", "", reason[:90]) for s, reason in failures.items()]
    return values, rows
