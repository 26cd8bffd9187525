"""`teleservo bench session`: picks snapped and matched on rendered images, and the example scripts.

Every registered target, corner and edge the external pair sees is clicked 2 px off its true
projection in the left image, as an operator clicks; the session snaps it and proposes its match in the
right image with the believed calibration at the default errors. A proposal counts as right when its
first candidate is the true match (within 2 px, an edge on the true edge's line); a pick counts only
where the true match is itself a feature the tracker takes in the right image (else there is nothing
right to propose). The benchmark knows where things are (it is a report); the session does not.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.session import FrameSet, Session
from app.session.picking import snap
from sim.calibration import CalibrationError, true_calibration
from sim.catalogue import load_catalogue
from sim.local import LocalModel
from sim.meters import feature_world, visible_from
from sim.render import Renderer, mujoco_camera
from sim.site import SiteIO
from sim.world import World
from tracking.stereo import fundamental_from_projections

RIG = ("ext_left", "ext_right")
PICK_KINDS = {"target": "target", "corner": "corner", "edge": "edge"}
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@dataclass
class EpipolarTally:
    picked: dict[str, int] = field(default_factory=dict)  # clicks snapped in the left image
    matchable: dict[str, int] = field(default_factory=dict)  # whose true match the tracker takes on the right
    first: dict[str, int] = field(default_factory=dict)  # proposed first
    refused: dict[str, int] = field(default_factory=dict)  # clicks the left image refused
    pick_ms: list[float] = field(default_factory=list)  # a click to a snapped feature with its proposal
    misses: list[str] = field(default_factory=list)

    def rate(self, kinds: tuple[str, ...] | None = None) -> float:
        kinds = kinds or tuple(self.matchable)
        n = sum(self.matchable.get(k, 0) for k in kinds)
        return sum(self.first.get(k, 0) for k in kinds) / n if n else float("nan")


def epipolar_trials(
    scenes: tuple[str, ...] = ("home", "floppy", "oru"), seeds: tuple[int, ...] = (0, 1, 2)
) -> EpipolarTally:
    cat = load_catalogue()
    world = World()
    renderer = Renderer(world.model)
    truth = true_calibration(world.model)
    out = EpipolarTally()
    try:
        for scene in scenes:
            world.reset(scene)
            cams = {c: mujoco_camera(world.model, world.data, c) for c in RIG}
            for seed in seeds:
                believed = CalibrationError.sample(seed).believed(truth)
                site = SiteIO(world, renderer, believed)
                frames = site.capture(RIG)
                fs = FrameSet(frames[RIG[0]].index, 0.0, {c: frames[c].image for c in RIG}, site.encoders())
                local = LocalModel(believed, scene)
                try:
                    _trials(out, Session(believed, cat, local, scene), fs, cams, world, cat, f"{scene} seed {seed}")
                finally:
                    local.close()
    finally:
        renderer.close()
    return out


def _trials(out: EpipolarTally, s: Session, fs: FrameSet, cams, world, cat, where: str) -> None:
    for f in cat:
        kind = PICK_KINDS.get(f.kind)
        if kind is None:
            continue
        P, _ = feature_world(world, f)
        X = P.mean(axis=0)
        if not all(
            cams[c].depth(X[None])[0] > 0
            and cams[c].in_image(cams[c].project(X[None]), 30)[0]
            and visible_from(world, cams[c].c, X)
            for c in RIG
        ):
            continue
        left, right = (cams[c].project(X[None])[0] for c in RIG)
        if f.kind == "edge" and _along_epipolar(cams, P):
            continue  # an edge along the epipolar lines crosses them nowhere in particular: no proposal
        s.begin("positioning", fs)
        t = time.perf_counter()
        r = s.pick(RIG[0], *(left + np.array([2.0, -2.0])), type=kind)
        out.pick_ms.append(1000 * (time.perf_counter() - t))
        if not r.ok:
            out.refused[kind] = out.refused.get(kind, 0) + 1
            continue
        out.picked[kind] = out.picked.get(kind, 0) + 1
        there = snap(kind, RIG[1], fs.images[RIG[1]], right + np.array([1.5, 1.5]))
        if isinstance(there, str) or (kind != "edge" and np.linalg.norm(there.uv - right) > 1.0):
            continue
        out.matchable[kind] = out.matchable.get(kind, 0) + 1
        best = r.proposal.best
        if kind == "edge":
            a, b = (np.array([*cams[RIG[1]].project(p[None])[0], 1.0]) for p in P)
            line = np.cross(a, b)
            line /= np.hypot(line[0], line[1])
            ok = best is not None and abs(line @ np.array([*best.uv, 1.0])) < 1.5
        else:
            ok = best is not None and float(np.linalg.norm(best.uv - right)) < 2.0
        if ok:
            out.first[kind] = out.first.get(kind, 0) + 1
        else:
            out.misses.append(f"{where}: {f.label}")


def run_example(path: Path) -> tuple[int, float]:
    """One example script in its own process, as a user runs it: (exit code, wall seconds)."""
    t = time.perf_counter()
    code = subprocess.run([sys.executable, "-m", "app", "run", str(path)], capture_output=True).returncode
    return code, time.perf_counter() - t


def bench_session(examples: bool = True) -> tuple[dict, list[tuple[str, str, str]]]:
    tally = epipolar_trials()
    ms = statistics.median(tally.pick_ms)
    result = {
        "pick_to_feature_ms": ms,
        "pick_to_feature_p90_ms": float(np.percentile(tally.pick_ms, 90)),
        "epipolar_top1_rate": tally.rate(),
        **{f"epipolar_top1_rate_{k}": tally.rate((k,)) for k in PICK_KINDS},
        "picks_refused": dict(tally.refused),
    }
    rows = [
        (
            "pick to snapped feature + proposal",
            f"{ms:.0f} ms",
            f"median of {len(tally.pick_ms)}, p90 {result['pick_to_feature_p90_ms']:.0f} ms; goal 50 ms",
        ),
        (
            "epipolar proposal right first",
            f"{100 * tally.rate():.0f} %",
            ", ".join(f"{k} {tally.first.get(k, 0)}/{tally.matchable.get(k, 0)}" for k in PICK_KINDS)
            + " (believed calibration, default errors); goal 95 %",
        ),
        (
            "clicks refused in the left image",
            str(sum(tally.refused.values())),
            ", ".join(f"{k} {v} of {v + tally.picked.get(k, 0)}" for k, v in tally.refused.items()),
        ),
    ]
    if examples:
        walls = {}
        for path in sorted(EXAMPLES.glob("*.toml")):
            code, wall = run_example(path)
            walls[path.stem] = {"exit": code, "wall_s": wall}
            rows.append((f"example {path.stem}", f"{wall:.0f} s", "as expected" if code == 0 else f"exit {code}"))
        result["example_wall_s"] = walls
    return result, rows


def _along_epipolar(cams, P: np.ndarray, min_deg: float = 15.0) -> bool:
    """Whether an edge's image in the second camera runs within ``min_deg`` of the epipolar line through it."""
    a, b = (cams[c].project(P) for c in RIG)
    F = fundamental_from_projections(cams[RIG[0]].projection_matrix, cams[RIG[1]].projection_matrix)
    e = F @ np.array([*a.mean(axis=0), 1.0])
    d = b[1] - b[0]
    sine = abs(e[0] * d[0] + e[1] * d[1]) / (np.hypot(e[0], e[1]) * np.linalg.norm(d))  # e's normal along d
    return sine < np.sin(np.radians(min_deg))
