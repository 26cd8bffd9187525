"""`teleservo bench demos`: the floppy insertion over seeds, headless, through the link, with phase 1
by the stereo servo and, as the peer, by look-then-move on the same picks.

Each seed draws the world's errors the demo names (the disk slipped up to 5 mm and 5 degrees in the
gripper, the drive up to 10 mm and 3 degrees off its model) and the believed calibration's default
errors; a simulated operator clicks where the features are, as the guided steps ask, and looks at each
highlighted pick. The mouth error is measured in the true world at the end of phase 1, the seat at the
end of phase 2 (the guarded insertion, dispatched once phase 1 is confirmed on the final images).

Each run is scored by the issue's whole bound in that run, not by medians of the runs that got far: a
floppy run succeeds when the disk is seated AND phase 1 left it at the mouth within 0.3 mm and 0.1
degrees AND the operator needed at most 15 gestures; an ORU run when it is held after the lift AND the
grasp was within 1 mm and 1 degree AND it took at most 8 gestures with no move of the hand to a new start.
The seeds reported are held out (101 on): the guide, the convergence bound and the slot's geometry were
tuned on seeds 1-20, which are run beside them. The simulated operator takes a person's few seconds a
click (``OperatorEye``), and judges a highlight right within 3 image px of the feature meant.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable

from app.campaign.pool import Pool
from app.demo.oru import GRASP_DEG, GRASP_MM, run_oru
from app.demo.run import MOUTH_DEG, MOUTH_MM, run_floppy

SEEDS = 20
HELD_OUT = 101  # the first held-out seed: seeds 101 to 100 + N are the bench's; 1 to N were tuned on
DELAY_S = 3.0
FLOPPY_GESTURES, ORU_GESTURES = 15, 8


def floppy_ok(r: dict) -> bool:
    """A floppy run within the whole bound: seated, at the mouth within bounds, in at most 15 gestures."""
    return bool(r.get("seated") and r.get("at_mouth") and r.get("clicks", 99) <= FLOPPY_GESTURES)


def floppy_why(r: dict) -> str:
    if not r.get("seated"):
        return r.get("reason") or r.get("phase2_reason", "not seated")
    if not r.get("at_mouth"):
        m = r["mouth"]
        return f"seated, but phase 1 left it {m['lateral_mm']:.2f} mm and {m['angle_deg']:.3f} deg from the mouth"
    return f"{r['clicks']} gestures, more than {FLOPPY_GESTURES}"


def oru_ok(r: dict) -> bool:
    g = r.get("grasp") or {}
    return bool(
        r.get("held")
        and g.get("mm", 99) <= GRASP_MM
        and g.get("angle_deg", 99) <= GRASP_DEG
        and r.get("clicks", 99) <= ORU_GESTURES
        and r.get("hand_restarts", 1) == 0
    )


def oru_why(r: dict) -> str:
    g = r.get("grasp") or {}
    if not r.get("held"):
        return r.get("reason") or "not held"
    if g.get("mm", 99) > GRASP_MM or g.get("angle_deg", 99) > GRASP_DEG:
        return (
            f"held, but grasped {g.get('mm', float('nan')):.2f} mm and {g.get('angle_deg', float('nan')):.2f} deg off"
        )
    return f"{r.get('clicks')} gestures with {r.get('hand_restarts')} hand restarts (at most {ORU_GESTURES}, none)"


def _of(runs: list[dict], f: Callable[[dict], float], agg: Callable = statistics.median) -> float:
    """A figure over the runs that have it (nan when none has)."""
    xs = [f(r) for r in runs]
    return agg(xs) if xs else float("nan")


def _summary(runs: list[dict], key: str) -> dict:
    """One phase-1 method's figures over its runs (medians over the runs that got that far)."""
    done = [r for r in runs if r.get("status") == "converged"]
    seated = [r for r in runs if r.get("seated")]
    of = _of

    return {
        f"{key}_success_rate": sum(floppy_ok(r) for r in runs) / len(runs),
        f"{key}_seated_rate": len(seated) / len(runs),
        f"{key}_phase1_converged_rate": len(done) / len(runs),
        f"{key}_at_mouth_rate": sum(bool(r.get("at_mouth")) for r in runs) / len(runs),
        f"{key}_mouth_error_mm": of(done, lambda r: r["mouth"]["lateral_mm"]),
        f"{key}_mouth_error_mm_max": of(done, lambda r: r["mouth"]["lateral_mm"], max),
        f"{key}_mouth_error_deg": of(done, lambda r: r["mouth"]["angle_deg"]),
        f"{key}_mouth_error_deg_max": of(done, lambda r: r["mouth"]["angle_deg"], max),
        f"{key}_phase1_time_s": of(done, lambda r: r["phase1_sim_time_s"]),
        f"{key}_phase2_time_s": of(seated, lambda r: r["phase2_sim_time_s"]),
        f"{key}_time_s": of(seated, lambda r: r["time_s"]),
        f"{key}_peak_force_n_max": of(
            [r for r in runs if r.get("phase2_measured")], lambda r: r["phase2_measured"]["peak_force_n"], max
        ),
        f"{key}_clicks_max": of(runs, lambda r: r.get("clicks", 0), max),
        f"{key}_failures": {r["seed"]: floppy_why(r) for r in runs if not floppy_ok(r)},
    }


def demo_run(job: tuple) -> dict:
    """One headless demo run: ("floppy", seed, phase1) or ("oru", seed)."""
    quiet = lambda _line: None  # noqa: E731
    if job[0] == "floppy":
        return run_floppy(job[1], DELAY_S, log=quiet, phase1=job[2])
    return run_oru(job[1], DELAY_S, log=quiet)


def bench_demos(seeds: int = SEEDS, pool: Pool | None = None) -> tuple[dict, list[tuple[str, str, str]]]:
    held_out = range(HELD_OUT, HELD_OUT + seeds)
    tuned_seeds = range(1, seeds + 1)
    jobs = [("floppy", s, "servo") for s in held_out] + [("floppy", s, "look-then-move") for s in held_out]
    jobs += [("floppy", s, "servo") for s in tuned_seeds]
    jobs += [("oru", s) for s in held_out] + [("oru", s) for s in tuned_seeds]
    out = (pool or Pool()).map(demo_run, jobs, desc="demo runs")  # every run of both demos, spread at once
    n = len(held_out)
    servo, peer, tuned = out[:n], out[n : 2 * n], out[2 * n : 3 * n]
    values = _summary(servo, "floppy") | _summary(peer, "floppy_look_then_move") | _summary(tuned, "floppy_tuned")
    clicks = [r["clicks"] for r in servo if r.get("clicks") is not None]
    values["floppy_clicks_median"] = statistics.median(clicks) if clicks else float("nan")
    v = values
    rows = [
        (
            "floppy success (seated, at the mouth, <= 15 gestures)",
            f"{len(servo) * v['floppy_success_rate']:.0f}/{len(servo)} seeds",
            f"held-out seeds {held_out.start}-{held_out.stop - 1}, {DELAY_S:g} s each way, default errors; goal 0.95",
        ),
        (
            "  on the seeds tuned on",
            f"{len(tuned) * v['floppy_tuned_success_rate']:.0f}/{len(tuned)}",
            f"seeds 1-{seeds}; seated {len(tuned) * v['floppy_tuned_seated_rate']:.0f}",
        ),
        ("  seated (held-out)", f"{len(servo) * v['floppy_seated_rate']:.0f}/{len(servo)}", ""),
        (
            "  look-then-move phase 1 (peer)",
            f"{len(peer) * v['floppy_look_then_move_success_rate']:.0f}/{len(peer)}",
            "the same picks triangulated once, the arm sent open loop",
        ),
        ("floppy phase 1 converged", f"{len(servo) * v['floppy_phase1_converged_rate']:.0f}/{len(servo)} seeds", ""),
        (
            "floppy mouth error (median, max)",
            f"{v['floppy_mouth_error_mm']:.2f}, {v['floppy_mouth_error_mm_max']:.2f} mm",
            f"goal {MOUTH_MM} mm (off the insertion axis, true world)",
        ),
        (
            "  look-then-move (peer)",
            f"{v['floppy_look_then_move_mouth_error_mm']:.1f}, {v['floppy_look_then_move_mouth_error_mm_max']:.1f} mm",
            f"{v['floppy_look_then_move_mouth_error_mm'] / v['floppy_mouth_error_mm']:.0f}x the servo's median",
        ),
        (
            "floppy angle from parallel",
            f"{v['floppy_mouth_error_deg']:.2f}, {v['floppy_mouth_error_deg_max']:.2f} deg",
            f"goal {MOUTH_DEG} deg",
        ),
        (
            "  look-then-move (peer)",
            f"{v['floppy_look_then_move_mouth_error_deg']:.1f}, "
            f"{v['floppy_look_then_move_mouth_error_deg_max']:.1f} deg",
            "",
        ),
        (
            "floppy time, dispatch to seated (median)",
            f"{v['floppy_time_s']:.1f} s",
            f"sim time: phase 1 {v['floppy_phase1_time_s']:.1f} s, phase 2 {v['floppy_phase2_time_s']:.1f} s, "
            "the link's delays and the confirmation between",
        ),
        (
            "  look-then-move (peer)",
            f"{v['floppy_look_then_move_time_s']:.1f} s",
            f"phase 1 {v['floppy_look_then_move_phase1_time_s']:.1f} s of open-loop motion; seated runs only",
        ),
        ("floppy peak force in phase 2 (max)", f"{v['floppy_peak_force_n_max']:.1f} N", "limit 15 N"),
        (
            "floppy gestures (median, max)",
            f"{v['floppy_clicks_median']:.0f}, {v['floppy_clicks_max']:.0f}",
            "every click, accept and undo; goal <= 15",
        ),
    ]
    rows += [(f"  seed {s} failed", "", reason[:90]) for s, reason in v["floppy_failures"].items()]
    rows += [(f"  tuned seed {s} failed", "", reason[:90]) for s, reason in v["floppy_tuned_failures"].items()]
    oru_values, oru_rows = oru_figures(out[3 * n : 4 * n], out[4 * n :])
    return values | oru_values, rows + oru_rows


def oru_figures(runs: list[dict], tuned: list[dict]) -> tuple[dict, list[tuple[str, str, str]]]:
    """The ORU grasp over seeds (held out, and tuned on): held after the lift, and the grasp at
    touchdown in the true world."""
    seeds = len(runs)
    held = [r for r in runs if r.get("held")]
    touched = [r for r in runs if r.get("grasp")]
    peers = [r for r in runs if r.get("look_then_move_grasp")]
    of = _of
    v = {
        "oru_success_rate": sum(oru_ok(r) for r in runs) / len(runs),
        "oru_held_rate": len(held) / len(runs),
        "oru_tuned_success_rate": sum(oru_ok(r) for r in tuned) / len(tuned),
        "oru_hand_restarts": {r["seed"]: r.get("hand_restarts", 0) for r in runs if r.get("hand_restarts")},
        "oru_clicks_max": of(runs, lambda r: r.get("clicks", 0), max),
        "oru_grasp_error_mm": of(touched, lambda r: r["grasp"]["mm"]),
        "oru_grasp_error_mm_max": of(touched, lambda r: r["grasp"]["mm"], max),
        "oru_grasp_error_deg": of(touched, lambda r: r["grasp"]["angle_deg"]),
        "oru_grasp_error_deg_max": of(touched, lambda r: r["grasp"]["angle_deg"], max),
        # the peer: the hand sent open loop to the grasp where the model has the handle
        "oru_look_then_move_grasp_error_mm": of(peers, lambda r: r["look_then_move_grasp"]["mm"]),
        "oru_look_then_move_grasp_error_deg": of(peers, lambda r: r["look_then_move_grasp"]["angle_deg"]),
        "oru_time_s": of(held, lambda r: r["time_s"]),
        "oru_remote_time_s": of(held, lambda r: r["remote_sim_time_s"]),
        "oru_peak_force_n_max": of(touched, lambda r: r["peak_force_n"], max),
        "oru_clicks_median": of(runs, lambda r: r.get("clicks", 0)),
        "oru_failures": {r["seed"]: oru_why(r) for r in runs if not oru_ok(r)},
        "oru_tuned_failures": {r["seed"]: oru_why(r) for r in tuned if not oru_ok(r)},
    }
    rows = [
        (
            "ORU success (held, within 1 mm and 1 deg, <= 8 gestures, no restart)",
            f"{len(runs) * v['oru_success_rate']:.0f}/{len(runs)} seeds",
            f"held-out seeds {HELD_OUT}-{HELD_OUT + seeds - 1}, {DELAY_S:g} s each way, the ORU 20 mm and 5 deg off "
            "its model, default errors; goal 0.95",
        ),
        ("  on the seeds tuned on", f"{len(tuned) * v['oru_tuned_success_rate']:.0f}/{len(tuned)}", f"seeds 1-{seeds}"),
        ("  held after the 5 cm lift (held-out)", f"{len(held)}/{len(runs)}", ""),
        (
            "ORU grasp at touchdown (median, max)",
            f"{v['oru_grasp_error_mm']:.2f}, {v['oru_grasp_error_mm_max']:.2f} mm; "
            f"{v['oru_grasp_error_deg']:.2f}, {v['oru_grasp_error_deg_max']:.2f} deg",
            f"goal {GRASP_MM:g} mm and {GRASP_DEG:g} deg from the handle's true centre and axis",
        ),
        (
            "  look-then-move (peer, median)",
            f"{v['oru_look_then_move_grasp_error_mm']:.1f} mm, {v['oru_look_then_move_grasp_error_deg']:.1f} deg",
            "the hand sent open loop to the grasp where the model has the handle",
        ),
        (
            "ORU time, dispatch to held (median)",
            f"{v['oru_time_s']:.1f} s",
            f"the remote's own {v['oru_remote_time_s']:.1f} s (sim time) and the downlink's delay",
        ),
        ("ORU peak force before the lift (max)", f"{v['oru_peak_force_n_max']:.1f} N", "limit 12 N"),
        (
            "ORU gestures (median, max)",
            f"{v['oru_clicks_median']:.0f}, {v['oru_clicks_max']:.0f}",
            f"clicks and hand restarts, plus the approach input; goal <= {ORU_GESTURES}",
        ),
    ]
    rows += [(f"  seed {s} failed", "", reason[:90]) for s, reason in v["oru_failures"].items()]
    rows += [(f"  tuned seed {s} failed", "", reason[:90]) for s, reason in v["oru_tuned_failures"].items()]
    return v, rows
