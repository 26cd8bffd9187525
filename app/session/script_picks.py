"""A session script's picks: the ``[[operation.pick]]`` tables checked (by label, by pixels, or by a
stroke along an edge) and what kind of feature each gives."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from app.session.picking import LINE_TYPES, PICK_TYPES
from sim.catalogue import Catalogue

LABEL_KIND = {"target": "point", "corner": "point", "point": "point", "edge": "line", "line": "line"}
ROLE_KIND = {
    "P": "point",
    "R": "point",
    "S": "point",
    "Q": "point",
    "Q2": "point",
    "L": "line",
    "M": "line",
    "H": "line",
}


class ScriptError(ValueError):
    def __init__(self, path: Path, line: int, key: str, reason: str) -> None:
        super().__init__(f"{path}:{line}: {key}: {reason}")
        self.path, self.line, self.key, self.reason = path, line, key, reason


@dataclass
class Pick:
    name: str
    line: int
    type: str | None = None
    label: str | None = None
    at: dict[str, tuple[float, float]] = field(default_factory=dict)
    accept: int = 0
    to: dict[str, tuple[float, float]] = field(default_factory=dict)  # a stroke's end, where at is its start
    alternative: int | None = None  # when the click fits several features: the one of this number


def parse_pick(path: Path, lines, d: dict, pl: int, key: str, catalogue: Catalogue, cams) -> Pick:
    """One ``[[operation.pick]]`` table checked: a ScriptError names its line, key and reason."""
    if "name" not in d:
        raise ScriptError(path, pl, f"{key}.name", "missing: every pick is named (a role, or a name constructions use)")
    if ("label" in d) == ("at" in d):
        raise ScriptError(path, pl, key, "give either label (from the model) or at (pixels in a named camera)")
    # errors in the images point at the line of what was asked: its label or its pixels
    p = Pick(
        d["name"],
        lines.key("label" if "label" in d else "at", pl),
        d.get("type"),
        d.get("label"),
        accept=d.get("accept", 0),
        alternative=d.get("alternative"),
    )
    if p.alternative is not None and p.alternative < 1:
        raise ScriptError(path, lines.key("alternative", pl), f"{key}.alternative", "alternatives count from 1")
    if p.type is not None and p.type not in PICK_TYPES:
        raise ScriptError(
            path, lines.key("type", pl), f"{key}.type", f"unknown type {p.type!r}; known: {', '.join(PICK_TYPES)}"
        )
    if p.label is not None:
        try:
            f = catalogue[p.label]
        except KeyError:
            raise ScriptError(
                path, lines.key("label", pl), f"{key}.label", f"no feature {p.label!r} in the catalogue"
            ) from None
        if f.kind == "line":
            raise ScriptError(
                path,
                lines.key("label", pl),
                f"{key}.label",
                f"{p.label} is a line of the model, not an image feature: pick its edge",
            )
    for cam, uv in d.get("at", {}).items():
        line = lines.key("at", pl)
        if cams and cam not in cams:
            raise ScriptError(
                path, line, f"{key}.at.{cam}", f"not a camera of this operation's rig ({', '.join(cams)})"
            )
        stroke = isinstance(uv, list) and len(uv) == 2 and all(_pixel(x) for x in uv)
        if not (_pixel(uv) or stroke):
            raise ScriptError(
                path, line, f"{key}.at.{cam}", "a pixel position [u, v], or a stroke [[u0, v0], [u1, v1]]"
            )
        if stroke and p.type not in (None, "edge"):
            raise ScriptError(path, line, f"{key}.at.{cam}", f"a stroke picks an edge, not a {p.type}: give [u, v]")
        if stroke:
            p.at[cam], p.to[cam] = (float(uv[0][0]), float(uv[0][1])), (float(uv[1][0]), float(uv[1][1]))
        else:
            p.at[cam] = (float(uv[0]), float(uv[1]))
    if "at" in d and not p.at:
        raise ScriptError(path, lines.key("at", pl), f"{key}.at", "names no camera")
    return p


def _pixel(x) -> bool:
    return (
        isinstance(x, list) and len(x) == 2 and all(isinstance(c, int | float) and not isinstance(c, bool) for c in x)
    )


def pick_kind(p: Pick, catalogue: Catalogue) -> str:
    """A pick's kind (point or line): a stroke's, its label's, its type's, or its role's."""
    if p.to:
        return "line"
    if p.label is not None:
        return LABEL_KIND[catalogue[p.label].kind]
    if p.type is not None:
        return "line" if p.type in LINE_TYPES else "point"
    return ROLE_KIND.get(p.name, "point")
