"""`teleservo bench servo`: the paper's claim measured, servo beside look-then-move, and the servo step.

Each trial: a seeded believed calibration at a magnitude (1 = focal 10 %, principal point 10 px,
camera rotation 3 deg, position 30 mm, joint zeros 1 deg), a start pose 10-20 cm and 10-20 deg from
the goal, the task servoed on rendered images to convergence, and the error measured in the true
world. The baseline triangulates with the same believed calibration and moves there open loop.
Beside them: the alignment with the roles swapped (the hand holds the line), and the cameras the
hand carries above the ORU (the one-camera approach and the palm pair's positioning).
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

import numpy as np

from app.campaign.pool import Pool
from servo.camera import Intrinsics, PinholeCamera, look_at
from servo.control import PIRegulator
from servo.tasks import Measurement, Rig, regulator_6dof
from sim.experiment import Trial
from sim.hand_experiment import HAND_KINDS, HandTrial

KINDS = ("positioning", "alignment", "insertion")


def _measurement() -> tuple[Measurement, Rig, np.ndarray]:
    """The external rig and the fixture task's features, projected exactly: arithmetic only."""
    K = Intrinsics.from_fovy(50.0, 640, 480)
    aim = np.array([0.0, -0.1, 0.25])
    cams = tuple(
        PinholeCamera(K, look_at(c, aim), c) for c in (np.array([-0.2, -0.42, 0.5]), np.array([0.2, -0.42, 0.5]))
    )
    rig = Rig(cams)
    m = Measurement()
    for name, P in {"P": [0.01, -0.15, 0.28], "R": [0.01, -0.126, 0.312], "S": [0.05, -0.15, 0.28]}.items():
        m.points[name] = tuple(c.project(np.array([P]))[0] for c in cams)
    Q = np.array([0.0, -0.16, 0.30])
    m.lines["L"] = tuple(c.project_line(Q, np.array([0.0, 0.6, 0.8])) for c in cams)
    m.lines["M"] = tuple(c.project_line(Q, np.array([1.0, -0.6, -0.8])) for c in cams)
    return m, rig, np.array([0.0, -0.08, 0.3])


def servo_step_us(repeats: int = 2000) -> float:
    """One 6-DOF cycle's arithmetic: the stacked Jacobian of eq. (4) and the PI solve."""
    m, rig, origin = _measurement()
    task = regulator_6dof("P", "R", "S", "L", "M")
    reg = PIRegulator()
    for _ in range(20):
        reg(task.error(m, rig), task.jacobian(m, rig, origin), 0.04)
    t = time.perf_counter()
    for _ in range(repeats):
        reg(task.error(m, rig), task.jacobian(m, rig, origin), 0.04)
    return 1e6 * (time.perf_counter() - t) / repeats


def plot(trials: list[Trial], path: Path) -> None:
    """Final true positioning error against calibration-error magnitude, both methods, log scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [t for t in trials if t.kind == "positioning"]
    mags = sorted({t.magnitude for t in pts})
    fig, ax = plt.subplots(figsize=(7.2, 4.8), dpi=100)
    for key, colour, label in (("servo_mm", "tab:blue", "visual servo"), ("baseline_mm", "tab:red", "look-then-move")):
        ax.scatter([t.magnitude for t in pts], [max(getattr(t, key), 1e-3) for t in pts], s=8, color=colour, alpha=0.5)
        med = [statistics.median([getattr(t, key) for t in pts if t.magnitude == m]) for m in mags]
        ax.plot(mags, [max(v, 1e-3) for v in med], "-o", color=colour, label=f"{label} (median)")
    ax.set_yscale("log")
    ax.set_xticks(mags, [f"{m:g}x" for m in mags])
    ax.set_xlabel("calibration error (times the default errors)")
    ax.set_ylabel("final positioning error in the true world (mm)")
    ax.set_title("final true positioning error against calibration error", fontsize=11)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _median(values: list[float]) -> float:
    return float(statistics.median(values)) if values else float("nan")


def _others(swapped: list[Trial], hand: list[HandTrial]) -> dict:
    sw = [t for t in swapped if t.status == "converged"]
    out = {
        "swapped_alignment_error_mm": _median([t.servo_mm for t in sw]),
        "swapped_alignment_success_rate": len(sw) / max(len(swapped), 1),
    }
    for kind in HAND_KINDS:
        key = kind.replace(" ", "_")
        runs = [t for t in hand if t.kind == kind]
        ok = [t for t in runs if t.status == "converged"]
        out[f"{key}_error_mm"] = _median([t.error_mm for t in ok])
        if kind != "palm positioning":
            out[f"{key}_error_deg"] = _median([t.error_deg for t in ok])
        out[f"{key}_success_rate"] = len(ok) / max(len(runs), 1)
    return out


def _other_rows(swapped: list[Trial], hand: list[HandTrial]) -> list[tuple[str, str, str]]:
    rows = []
    sw = [t for t in swapped if t.status == "converged"]
    rows.append(
        (
            "alignment, the hand holding the line",
            f"{_median([t.servo_mm for t in sw]):.3f} mm",
            f"{_median([t.servo_deg for t in sw]):.3f} deg; {len(sw)} of {len(swapped)} converged",
        )
    )
    for kind in HAND_KINDS:
        runs = [t for t in hand if t.kind == kind]
        ok = [t for t in runs if t.status == "converged"]
        deg = f"{_median([t.error_deg for t in ok]):.3f} deg; " if kind != "palm positioning" else ""
        fails = "; ".join(f"seed {t.seed}: {t.reason}" for t in runs if t.status != "converged")
        rows.append(
            (
                f"{kind}, palm cameras",
                f"{_median([t.error_mm for t in ok]):.3f} mm",
                f"{deg}from {_median([t.start_mm for t in runs]):.0f} mm; {len(ok)} of {len(runs)} converged"
                + (f" ({fails})" if fails else ""),
            )
        )
    return rows


def servo_trial(job: tuple) -> Trial | HandTrial:
    """One trial in this process's experiment: ("fixture", seed, kind, magnitude, hand) or
    ("palm", seed, kind)."""
    from app.campaign.runs import experiment

    if job[0] == "fixture":
        _, seed, kind, mag, hand = job
        return experiment("home").trial(seed, kind, mag, hand=hand)
    _, seed, kind = job
    return experiment("hand").trial(seed, kind)


def _trials(
    seeds: int, magnitudes: tuple[float, ...], log, pool: Pool | None = None
) -> tuple[list[Trial], list[Trial], list[HandTrial]]:
    """The fixture's tasks at each calibration-error magnitude, the alignment with the roles swapped
    (the hand holds the line, the fixture the points), and the palm cameras' tasks above the ORU (the
    approach with one palm camera, 6 DOF, and the palm pair's positioning, 3 DOF, each onto a goal
    taught by putting the hand there once). Each trial draws only from its own seed, so spread over
    ``pool``'s workers they give the figures they give one after another."""
    jobs: list[tuple] = []
    for mag in magnitudes:
        kinds = KINDS if mag == 1.0 else ("positioning",)
        for seed in range(seeds if mag == 1.0 else max(3, seeds // 3)):
            jobs += [("fixture", seed, kind, mag, "points") for kind in kinds]
    n_main = len(jobs)
    jobs += [("fixture", seed, "alignment", 1.0, "lines") for seed in range(max(3, seeds // 5))]
    n_swapped = len(jobs) - n_main
    jobs += [("palm", seed, kind) for seed in range(max(3, seeds // 5)) for kind in HAND_KINDS]
    out = (pool or Pool()).map(servo_trial, jobs, desc="servo trials")
    for tr in out:
        log(json.dumps(tr.__dict__))
    return out[:n_main], out[n_main : n_main + n_swapped], out[n_main + n_swapped :]


def bench_servo(
    seeds: int = 10,
    magnitudes: tuple[float, ...] = (0.0, 1.0, 2.0),
    plot_path: Path | None = None,
    log=print,
    pool: Pool | None = None,
) -> tuple[dict, list[tuple[str, str, str]]]:
    t0 = time.time()
    trials, swapped, hand_trials = _trials(seeds, magnitudes, log, pool)
    at1 = [t for t in trials if t.magnitude == 1.0]
    ok = [t for t in at1 if t.status == "converged"]

    def med(kind, key):
        v = [getattr(t, key) for t in ok if t.kind == kind]
        return float(statistics.median(v)) if v else float("nan")

    base = [t.baseline_mm for t in at1 if t.kind == "positioning"]
    result = {
        "servo_step_us": servo_step_us(),
        "positioning_error_mm": med("positioning", "servo_mm"),
        "alignment_error_mm": med("alignment", "servo_mm"),
        "insertion_error_mm": med("insertion", "servo_mm"),
        "insertion_error_deg": med("insertion", "servo_deg"),
        "baseline_positioning_error_mm": float(statistics.median(base)),
        "success_rate": len(ok) / len(at1),
        "servo_trials": len(trials),
        "servo_convergence_s": float(statistics.median([t.sim_time_s for t in ok])) if ok else float("nan"),
        "servo_cycles": float(statistics.median([t.cycles for t in ok])) if ok else float("nan"),
        **_others(swapped, hand_trials),
    }
    if plot_path is not None:
        plot(trials, plot_path)
    rows = [("servo step, 6-DOF Jacobian + solve", f"{result['servo_step_us']:.0f} us", "goal 100 us")]
    for mag in magnitudes:
        p = [t for t in trials if t.magnitude == mag and t.kind == "positioning" and t.status == "converged"]
        if p:
            s, b = statistics.median(t.servo_mm for t in p), statistics.median(t.baseline_mm for t in p)
            rows.append(
                (
                    f"positioning at {mag:g}x calibration error",
                    f"{s:.3f} mm",
                    f"look-then-move {b:.2f} mm ({b / s:.0f}x worse), {len(p)} trials",
                )
            )
    for kind in KINDS:
        k = [t for t in ok if t.kind == kind]
        if k:
            rows.append(
                (
                    f"{kind} at 1x",
                    f"{med(kind, 'servo_mm'):.3f} mm",
                    f"{med(kind, 'servo_deg'):.3f} deg, {statistics.median(t.sim_time_s for t in k):.1f} s, "
                    f"{statistics.median(t.cycles for t in k):.0f} cycles",
                )
            )
    rows += _other_rows(swapped, hand_trials)
    fails = [t for t in at1 if t.status != "converged"]
    rows.append(
        (
            "success at 1x",
            f"{100 * result['success_rate']:.0f} %",
            f"{len(at1)} trials; " + ("; ".join(f"{t.kind} seed {t.seed}: {t.reason}" for t in fails) or "no failures"),
        )
    )
    rows.append(("wall time", f"{time.time() - t0:.0f} s", ""))
    return result, rows
