"""Constructions on picked features (paper section 2.2), evaluated and checked in both images.

Each construction is computed in each image from its inputs' image values, as the remote's feature
network will compute it every frame, and is checked there (coincident points, parallel lines) and in
space, on the inputs triangulated with the believed calibration (lines that do not meet in space have
no common point, edges that are not parallel in the world have no vanishing point that means anything).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from servo.camera import PinholeCamera
from servo.geometry import stand_off, triangulate_line
from servo.operation import LineThrough, Meet, Midpoint, Towards, Vanishing
from tracking.network import CONSTRUCT, Value, construct, finite

# Triangulated with the believed calibration, directions are off by a few degrees and lines by some
# millimetres: the checks leave room for that and refuse only what no calibration error explains.
MAX_PARALLEL_DEG = 10.0
MAX_MISS_MM = 80.0  # believed triangulation alone: the fixture's crossing lines come out 40 mm apart
MAX_EPIPOLAR_PX = 3.0  # with F from the targets (no calibration in it): lines that meet agree to a pixel

SPEC_TYPES = {
    "line-through": LineThrough,
    "intersection": Meet,
    "vanishing-point": Vanishing,
    "towards": Towards,
    "midpoint": Midpoint,
}
INPUT_KINDS = {
    "line-through": ("point", "point"),
    "intersection": ("line", "line"),
    "vanishing-point": ("line", "line"),
    "towards": ("point", "point"),
    "midpoint": ("point", "point"),
    "parallel-line": ("line", "line", "point"),
    "stand-off": ("line", "point"),
}
OUTPUT_KIND = {
    "line-through": "line",
    "intersection": "point",
    "vanishing-point": "point",
    "towards": "line",
    "midpoint": "point",
    "parallel-line": "line",
    "stand-off": "point",
}
STAND_OFF_MM = (1.0, 50.0)  # how far up its line a stand-off point may be


@dataclass(frozen=True)
class Built:
    """One construction's result: its image value per camera, and any warning that goes with it."""

    values: dict[str, Value]
    warning: str = ""


def evaluate(
    kind: str,
    inputs: list[dict[str, Value]],
    cams: dict[str, PinholeCamera],
    F_targets: np.ndarray | None = None,
    height_mm: float | None = None,
) -> Built | str:
    """The construction ``kind`` on inputs (their values per camera); or the reason it is refused.

    Whether two lines meet in space is judged best without the calibration: the images of one point
    lie on each other's epipolar lines, and F from the targets both cameras see (``F_targets``, first
    camera to second) knows the epipolar geometry to a pixel. Without it the believed triangulation
    judges, with room for its error."""
    if kind == "stand-off":
        return _stand_off(inputs, cams, F_targets, height_mm)
    if kind not in CONSTRUCT:
        return f"unknown construction {kind!r}"
    out: dict[str, Value] = {}
    for cam in cams:
        v = [x[cam] for x in inputs]
        r = construct(kind, v)  # as the remote's loop computes it every frame
        if kind in ("vanishing-point", "parallel-line") and _one_line(v[0].h, v[1].h):
            return (
                f"{kind}: the two edges are one line in the {cam.replace('_', ' ')} image (an edge picked twice?): "
                "they give no vanishing point - pick two different edges parallel in the world"
            )
        if not r.ok:
            return f"{kind} in the {cam.replace('_', ' ')} image: {r.reason}"
        out[cam] = r
    names = list(cams)
    warning = ""
    if len(names) < 2:  # one camera (the grasp's): nothing to check in space
        return Built(out, "")
    if kind in ("intersection", "vanishing-point", "parallel-line"):
        lines = [_world_line(cams, names, x) for x in inputs[:2]]
        if any(L is None for L in lines):
            return f"{kind}: a line is parallel to the camera baseline, so where it runs in space is unknown"
        (p1, d1), (p2, d2) = lines
        angle = float(np.degrees(np.arccos(min(1.0, abs(d1 @ d2)))))
        if kind == "intersection" and F_targets is not None:
            x1, x2 = (finite(out[c].h) for c in names)
            if x1 is not None and x2 is not None:
                l2 = F_targets @ np.array([*x1, 1.0])
                d = float(abs(l2 @ np.array([*x2, 1.0])) / np.hypot(l2[0], l2[1]))
                if d > MAX_EPIPOLAR_PX:
                    return (
                        f"intersection: the crossings in the two images are {d:.1f} px off each other's epipolar "
                        "lines (from the targets): the lines do not meet in space - pick lines that meet"
                    )
        elif kind == "intersection":
            n = np.cross(d1, d2)
            miss = abs((p2 - p1) @ n) / max(np.linalg.norm(n), 1e-12)
            if 1000 * miss > MAX_MISS_MM:
                return (
                    f"intersection: the two lines pass {1000 * miss:.0f} mm apart in space, so their crossings in the "
                    "two images are not the image of one point - pick lines that meet"
                )
        elif angle > MAX_PARALLEL_DEG:
            return (
                f"{kind}: the two edges are {angle:.0f} degrees from parallel in space (more than the calibration "
                f"error explains): their vanishing point is the direction of neither - pick edges parallel in the world"
            )
    if kind == "midpoint":
        warning = (
            "a midpoint is not projectively invariant: the image midpoint is not the image of the midpoint in "
            "space, so the rig cannot verify this task precisely (use intersections and lines through points)"
        )
    return Built(out, warning)


def _world_line(cams: dict[str, PinholeCamera], names: list[str], x: dict[str, Value]):
    l1, l2 = x[names[0]].h, x[names[1]].h
    try:
        X, d = triangulate_line(cams[names[0]], cams[names[1]], l1, l2)
    except (ValueError, np.linalg.LinAlgError):
        return None
    if not np.all(np.isfinite(X)) or not np.all(np.isfinite(d)):
        return None
    return X, d / np.linalg.norm(d)


def _stand_off(
    inputs: list[dict[str, Value]], cams: dict[str, PinholeCamera], F: np.ndarray | None, height_mm: float | None
) -> Built | str:
    """The point a height up a line from a point of it, in both images (see ``servo.operation.StandOff``)."""
    lo, hi = STAND_OFF_MM
    if height_mm is None or not lo <= height_mm <= hi:
        return f"stand-off: give its height up the line, {lo:.0f} to {hi:.0f} mm"
    if F is None:
        return "stand-off: it needs the epipolar geometry from three or more targets both cameras see"
    names = list(cams)
    line, point = inputs
    x = [finite(point[c].h) for c in names]
    if any(p is None for p in x):
        return "stand-off: its point lies at infinity"
    got = stand_off(cams[names[0]], cams[names[1]], F, tuple(line[c].h for c in names), tuple(x), height_mm / 1000)
    if isinstance(got, str):
        return f"stand-off: {got}"
    return Built({c: Value("point", np.array([*uv, 1.0])) for c, uv in zip(names, got, strict=True)})


def _one_line(a: np.ndarray, b: np.ndarray, within_px: float = 2.0, max_deg: float = 1.5) -> bool:
    """Whether two image lines are one (an edge picked twice): within ``max_deg`` of each other and within
    ``within_px`` where the second passes nearest a 640 x 480 image's centre. Their meet is then anywhere."""
    a, b = a / np.hypot(a[0], a[1]), b / np.hypot(b[0], b[1])
    if abs(a[0] * b[1] - a[1] * b[0]) > np.sin(np.radians(max_deg)):
        return False
    centre = np.array([319.5, 239.5])
    foot = centre - (b[:2] @ centre + b[2]) * b[:2]
    return abs(a[:2] @ foot + a[2]) <= within_px
