"""`teleservo bench session`: picks snapped and matched on rendered images, and the example scripts.

Held-out work: seeds 101 on (the session's snapping and matching were developed on seeds 0-20), each
seed drawing the believed calibration's default errors and its scene's world errors (the demos'
magnitudes: the drive, the ORU, the parts displaced), so no scene is the one tuned on. Every registered
target, corner and edge the external pair sees is clicked 2 px off its true projection in the left
image, as an operator clicks; the session snaps it. A person looks at the highlight: right when it lies
within 3 px of the feature meant (an edge along its length); when it is another, the alternative that
is the one meant is taken, or an edge is stroked along (each counted). The session then proposes the
match in the right image; a proposal counts as right when its first candidate is the true match
(within 2 px, an edge on the true edge's line); a pick counts only where the true match is itself a
feature the tracker takes in the right image (else there is nothing right to propose). The benchmark
knows where things are (it is a report); the session does not.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.campaign.pool import Pool
from app.campaign.spec import session_scripts
from app.session import FrameSet, Session
from app.session.picking import snap
from sim.calibration import CalibrationError, true_calibration
from sim.catalogue import load_catalogue
from sim.local import LocalModel
from sim.meters import feature_world, visible_from
from sim.render import Renderer, mujoco_camera
from sim.site import SiteIO
from sim.world import World
from sim.world_error import WorldError, WorldErrorMagnitudes
from tracking.stereo import fundamental_from_projections

RIG = ("ext_left", "ext_right")
HELD_OUT = tuple(range(101, 111))
SEEN_PX = 3.0  # a highlight a person takes for the feature meant
# each scene's world errors, as its demo has them (mm, deg of the objects; mm, deg of the grasp)
SCENE_ERRORS = {"home": (5.0, 2.0, 0.0, 0.0), "floppy": (10.0, 3.0, 5.0, 5.0), "oru": (20.0, 5.0, 0.0, 0.0)}
PICK_KINDS = {"target": "target", "corner": "corner", "edge": "edge"}
EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@dataclass
class EpipolarTally:
    picked: dict[str, int] = field(default_factory=dict)  # clicks snapped in the left image
    matchable: dict[str, int] = field(default_factory=dict)  # whose true match the tracker takes on the right
    first: dict[str, int] = field(default_factory=dict)  # proposed first
    refused: dict[str, int] = field(default_factory=dict)  # clicks the left image refused
    alternative: dict[str, int] = field(default_factory=dict)  # picks put right by taking an alternative
    stroked: dict[str, int] = field(default_factory=dict)  # ... by a stroke along the edge
    pick_ms: list[float] = field(default_factory=list)  # a click to a snapped feature with its proposal
    misses: list[str] = field(default_factory=list)

    def clicks(self, kind: str) -> int:
        return self.picked.get(kind, 0) + self.refused.get(kind, 0)

    def rate(self, kinds: tuple[str, ...] | None = None) -> float:
        kinds = kinds or tuple(self.matchable)
        n = sum(self.matchable.get(k, 0) for k in kinds)
        return sum(self.first.get(k, 0) for k in kinds) / n if n else float("nan")

    def merge(self, other: EpipolarTally) -> None:
        """Add another tally's counts (one seed's) to this one's."""
        for name in ("picked", "matchable", "first", "refused", "alternative", "stroked"):
            mine = getattr(self, name)
            for k, n in getattr(other, name).items():
                mine[k] = mine.get(k, 0) + n
        self.pick_ms += other.pick_ms
        self.misses += other.misses


def epipolar_trials(
    scenes: tuple[str, ...] = ("home", "floppy", "oru"),
    seeds: tuple[int, ...] = HELD_OUT,
    displaced: bool = True,
    pool: Pool | None = None,
) -> EpipolarTally:
    """Every seed's picks on each scene; ``displaced``: the scene's objects moved by its world errors
    (False: as modelled, only the calibration drawn). Each scene and seed is one run of ``pool``."""
    out = EpipolarTally()
    jobs = [(scene, seed, displaced) for scene in scenes for seed in seeds]
    for tally in (pool or Pool()).map(seed_tally, jobs, desc="session scenes"):
        out.merge(tally)
    return out


def seed_tally(job: tuple[str, int, bool]) -> EpipolarTally:
    """One scene and seed's picks: the scene built with its world errors (or none), its images rendered."""
    scene, seed, displaced = job
    cat = load_catalogue()
    out = EpipolarTally()
    mags = WorldErrorMagnitudes(*SCENE_ERRORS[scene]) if displaced else WorldErrorMagnitudes(0, 0, 0, 0)
    world = World(error=WorldError.sample(seed, mags))
    world.reset(scene)
    renderer = Renderer(world.model)
    cams = {c: mujoco_camera(world.model, world.data, c) for c in RIG}
    believed = CalibrationError.sample(seed).believed(true_calibration(world.model))
    site = SiteIO(world, renderer, believed)
    frames = site.capture(RIG)
    fs = FrameSet(frames[RIG[0]].index, 0.0, {c: frames[c].image for c in RIG}, site.encoders())
    local = LocalModel(believed, scene)
    try:
        _trials(out, Session(believed, cat, local, scene), fs, cams, world, cat, f"{scene} seed {seed}")
    finally:
        local.close()
        renderer.close()
    return out


def _is(kind: str, s, cams, P: np.ndarray, camera: str) -> bool:
    """Whether a highlight is the feature at world points ``P`` as a person sees it (within 3 px; an edge
    along its whole length)."""
    uv = cams[camera].project(P)
    if s.line is not None:
        return max(abs(s.line[:2] @ p + s.line[2]) for p in uv) <= SEEN_PX
    return float(np.linalg.norm(s.uv - uv.mean(axis=0))) <= SEEN_PX


def _pick_as_a_person(out: EpipolarTally, s: Session, kind: str, left: np.ndarray, cams, P: np.ndarray):
    """The click, looked at, and put right as a person would: the reply that ended it, or None."""
    r = s.pick(RIG[0], *(left + np.array([2.0, -2.0])), type=kind)
    if r.ok and r.snapped is not None and _is(kind, r.snapped, cams, P, RIG[0]):
        return r
    for k, a in enumerate(r.alternatives, 1):
        if _is(kind, a.snapped, cams, P, RIG[0]):
            out.alternative[kind] = out.alternative.get(kind, 0) + 1
            c = s.choose(k)
            return c if c.ok else None
    if kind == "edge" and (r.ok or r.alternatives):
        ends = cams[RIG[0]].project(P)
        d = (ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])
        c = s.pick(RIG[0], *(left - 10.0 * d), type=kind, to=tuple(left + 10.0 * d))
        if c.ok and c.snapped is not None and _is(kind, c.snapped, cams, P, RIG[0]):
            out.stroked[kind] = out.stroked.get(kind, 0) + 1
            return c
    return None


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
        r = _pick_as_a_person(out, s, kind, left, cams, P)
        out.pick_ms.append(1000 * (time.perf_counter() - t))
        if r is None:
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


def bench_session(examples: bool = True, pool: Pool | None = None) -> tuple[dict, list[tuple[str, str, str]]]:
    tally = epipolar_trials(pool=pool)
    ms = statistics.median(tally.pick_ms)
    result = {
        "pick_to_feature_ms": ms,
        "pick_to_feature_p90_ms": float(np.percentile(tally.pick_ms, 90)),
        "epipolar_top1_rate": tally.rate(),
        **{f"epipolar_top1_rate_{k}": tally.rate((k,)) for k in PICK_KINDS},
        "picks_refused": dict(tally.refused),
        **{f"picks_refused_rate_{k}": tally.refused.get(k, 0) / max(tally.clicks(k), 1) for k in PICK_KINDS},
        "picks_put_right_by_alternative": dict(tally.alternative),
        "picks_put_right_by_stroke": dict(tally.stroked),
        "picks_needing_a_second_gesture_rate": (sum(tally.alternative.values()) + sum(tally.stroked.values()))
        / max(sum(tally.clicks(k) for k in PICK_KINDS), 1),
        "seeds": f"{HELD_OUT[0]}-{HELD_OUT[-1]} (held out)",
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
            + f" (held-out seeds {HELD_OUT[0]}-{HELD_OUT[-1]}, scenes displaced); goal targets 99, corners and "
            "edges 97 %",
        ),
        (
            "clicks refused in the left image",
            str(sum(tally.refused.values())),
            ", ".join(f"{k} {tally.refused.get(k, 0)} of {tally.clicks(k)}" for k in PICK_KINDS)
            + "; goal corners <= 5 %",
        ),
        (
            "picks put right by a second gesture",
            f"{100 * result['picks_needing_a_second_gesture_rate']:.0f} %",
            "alternative taken: "
            + (", ".join(f"{k} {v}" for k, v in tally.alternative.items()) or "none")
            + "; stroked: "
            + (", ".join(f"{k} {v}" for k, v in tally.stroked.items()) or "none"),
        ),
    ]
    if examples:
        walls = {}
        for path in session_scripts(EXAMPLES):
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
