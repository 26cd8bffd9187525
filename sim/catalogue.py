"""The feature catalogue: labelled 3-D points, edges and lines attached to the workcell's bodies.

The catalogue is model knowledge (what the ground station's graphics model registers), so it holds
only body-frame geometry; where a body actually is comes from whichever world evaluates it.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from sim.assets import FEATURES_TOML

FeatureKind = Literal["corner", "point", "target", "edge", "line"]
_KINDS: tuple[str, ...] = ("corner", "point", "target", "edge", "line")
_REQUIRED: dict[str, tuple[str, ...]] = {
    "corner": ("point",),
    "point": ("point",),
    "target": ("point", "normal", "id", "size"),
    "edge": ("ends",),
    "line": ("point", "direction"),
}
_OPTIONAL = ("description",)


@dataclass(frozen=True)
class Feature:
    label: str
    kind: FeatureKind
    body: str
    points: np.ndarray  # (1, 3) for corner/point/target/line, (2, 3) for an edge: body frame
    direction: np.ndarray | None = None  # unit, body frame; lines and edges
    normal: np.ndarray | None = None  # targets: outward face normal
    target_id: int | None = None
    size: float | None = None
    description: str = ""

    @property
    def is_linear(self) -> bool:
        return self.kind in ("edge", "line")

    def in_world(self, pos: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """World points (n, 3) and world direction of this feature for its body at (pos, R)."""
        pts = self.points @ R.T + pos
        d = None if self.direction is None else R @ self.direction
        return pts, d


@dataclass(frozen=True)
class Catalogue:
    features: dict[str, Feature]

    def __getitem__(self, label: str) -> Feature:
        try:
            return self.features[label]
        except KeyError:
            raise KeyError(f"no feature {label!r} in the catalogue") from None

    def __iter__(self):
        return iter(self.features.values())

    def __len__(self) -> int:
        return len(self.features)

    def of_kind(self, *kinds: FeatureKind) -> list[Feature]:
        return [f for f in self.features.values() if f.kind in kinds]

    def target(self, target_id: int) -> Feature:
        for f in self.of_kind("target"):
            if f.target_id == target_id:
                return f
        raise KeyError(f"no target with id {target_id}")


def load_catalogue(path: Path | str = FEATURES_TOML) -> Catalogue:
    """Read and check a catalogue; a malformed entry raises ValueError naming it and why."""
    with open(path, "rb") as fh:
        raw = tomllib.load(fh)
    entries = raw.get("feature", [])
    features: dict[str, Feature] = {}
    for n, e in enumerate(entries, start=1):
        where = f"{path}: feature #{n} ({e.get('label', 'no label')})"
        for key in ("label", "kind", "body"):
            if key not in e:
                raise ValueError(f"{where}: missing {key!r}")
        kind = e["kind"]
        if kind not in _KINDS:
            raise ValueError(f"{where}: kind {kind!r} is not one of {', '.join(_KINDS)}")
        missing = [k for k in _REQUIRED[kind] if k not in e]
        if missing:
            raise ValueError(f"{where}: a {kind} needs {', '.join(missing)}")
        unknown = set(e) - {"label", "kind", "body", *_REQUIRED[kind], *_OPTIONAL}
        if unknown:
            raise ValueError(f"{where}: unknown keys {', '.join(sorted(unknown))}")
        if e["label"] in features:
            raise ValueError(f"{where}: label used twice")
        features[e["label"]] = _feature(e, where)
    return Catalogue(features)


def _vec(v, shape: tuple[int, ...], where: str, key: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != shape or not np.all(np.isfinite(a)):
        raise ValueError(f"{where}: {key} must be {shape} finite numbers, got {v!r}")
    return a


def _unit(v: np.ndarray, where: str, key: str) -> np.ndarray:
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise ValueError(f"{where}: {key} has zero length")
    return v / n


def _feature(e: dict, where: str) -> Feature:
    kind = e["kind"]
    common = dict(label=e["label"], kind=kind, body=e["body"], description=e.get("description", ""))
    if kind == "edge":
        ends = _vec(e["ends"], (2, 3), where, "ends")
        return Feature(points=ends, direction=_unit(ends[1] - ends[0], where, "ends"), **common)
    point = _vec(e["point"], (3,), where, "point")[None, :]
    if kind == "line":
        return Feature(
            points=point, direction=_unit(_vec(e["direction"], (3,), where, "direction"), where, "direction"), **common
        )
    if kind == "target":
        return Feature(
            points=point,
            normal=_unit(_vec(e["normal"], (3,), where, "normal"), where, "normal"),
            target_id=int(e["id"]),
            size=float(e["size"]),
            **common,
        )
    return Feature(points=point, **common)
