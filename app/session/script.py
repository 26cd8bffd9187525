"""Session scripts (TOML): everything an operator does in the page, said in a file.

A script has a ``[world]`` (scene, seed, calibration and world errors), a ``[link]`` (delays, jitter,
loss) and an ordered list of ``[[operation]]`` tables, each with its picks (by catalogue label or by
pixels), constructions, roles, registered features and operator inputs; docs/session-scripts.md has the
whole format. Errors name the file, the line, the key and the reason; nothing is dispatched from a
script with one.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

from app.session.constructions import INPUT_KINDS, OUTPUT_KIND
from app.session.operations import OPERATIONS
from app.session.proposals import EPIPOLAR_SOURCES
from app.session.script_picks import ROLE_KIND, Pick, ScriptError, parse_pick, pick_kind
from sim.catalogue import Catalogue

SCENES = ("fixture", "home", "floppy", "oru")
KINDS = (*OPERATIONS, "teach", "jog")
STATUSES = ("converged", "rejected", "failed", "aborted")


@dataclass
class Construct:
    name: str
    kind: str
    of: list[str]
    line: int
    height_mm: float | None = None  # a stand-off's


@dataclass
class OperatorInput:
    at_s: float
    for_s: float
    twist: tuple[float, ...]


@dataclass
class ScriptOperation:
    kind: str
    line: int
    picks: list[Pick] = field(default_factory=list)
    constructs: list[Construct] = field(default_factory=list)
    uses: list[tuple[str, str]] = field(default_factory=list)  # (label, name)
    roles: dict[str, str] = field(default_factory=dict)
    register: dict[str, str] = field(default_factory=dict)
    operator: list[OperatorInput] = field(default_factory=list)
    operator_toward: str | None = None
    epipolar: str = "auto"
    preview: bool = True
    dispatch: bool = True
    expect: str = "converged"
    reason_contains: str = ""
    options: dict[str, Any] = field(default_factory=dict)  # tolerance_px, timeout_s, settle_cycles, settle_mean_px
    follow_on: bool = False  # begun with the scene's features of the operation before it (Session.follow_on)
    settings: dict[str, float] = field(default_factory=dict)  # what is not a feature (a guarded insertion's)
    built: dict[str, str] = field(default_factory=dict)  # feature name -> point / line, as the script has them


@dataclass
class Script:
    path: Path
    world: dict[str, Any]
    link: dict[str, float]
    operations: list[ScriptOperation]


_WORLD = {
    "scene": str,
    "seed": int,
    "calibration_scale": float,
    "object_mm": float,
    "object_deg": float,
    "grasp_mm": float,
    "grasp_deg": float,
    "calibration": dict,
}
_CALIBRATION = (
    "focal_pct",
    "principal_px",
    "camera_rot_deg",
    "camera_trans_mm",
    "rig_rot_deg",
    "rig_trans_mm",
    "joint_zero_deg",
    "link_length_mm",
)
_LINK = {"delay_s": float, "uplink_delay_s": float, "downlink_delay_s": float, "jitter_s": float, "loss": float}
_OPERATION = {
    "kind": str,
    "pick": list,
    "construct": list,
    "use": list,
    "roles": dict,
    "register": dict,
    "operator": list,
    "operator_toward": str,
    "epipolar": str,
    "preview": bool,
    "dispatch": bool,
    "expect": str,
    "reason_contains": str,
    "tolerance_px": float,
    "timeout_s": float,
    "settle_cycles": int,
    "settle_mean_px": float,
    "follow_on": bool,
    "settings": dict,
}
_PICK = {"name": str, "type": str, "label": str, "at": dict, "accept": int, "alternative": int}
_CONSTRUCT = {"name": str, "kind": str, "of": list, "height_mm": float}
_USE = {"label": str, "name": str}
_OPERATOR = {"at_s": float, "for_s": float, "twist": list}


class TomlLines:
    """Where keys are in the file, for error messages (tomllib gives values, not positions)."""

    def __init__(self, text: str) -> None:
        self.lines = text.splitlines()

    def header(self, name: str, n: int, after: int = 0, before: int | None = None) -> int:
        """Line (1-based) of the n-th (0-based) ``[[name]]`` header after line ``after``."""
        pat = re.compile(rf"^\s*\[\[\s*{re.escape(name)}\s*\]\]")
        seen = 0
        for i in range(after, before or len(self.lines)):
            if pat.match(self.lines[i]):
                if seen == n:
                    return i + 1
                seen += 1
        return after + 1 if after else 1

    def table(self, name: str) -> int:
        pat = re.compile(rf"^\s*\[\s*{re.escape(name)}\s*\]")
        return next((i + 1 for i, s in enumerate(self.lines) if pat.match(s)), 1)

    def key(self, key: str, start: int) -> int:
        """The line of ``key = ...`` at or after line ``start`` (before the next table header)."""
        pat = re.compile(rf"^\s*{re.escape(key)}\s*=")
        for i in range(start - 1, len(self.lines)):
            if i >= start and self.lines[i].lstrip().startswith("["):
                break
            if pat.match(self.lines[i]):
                return i + 1
        return start


def _typed(path: Path, line: int, key: str, value: Any, want: type) -> Any:
    if want is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if want is bool and not isinstance(value, bool):
        raise ScriptError(path, line, key, f"must be true or false, not {value!r}")
    if not isinstance(value, want) or (want is int and isinstance(value, bool)):
        raise ScriptError(path, line, key, f"must be a {want.__name__}, not {type(value).__name__} {value!r}")
    return value


def _table(path: Path, lines: TomlLines, t: dict, schema: dict, start: int, where: str) -> dict:
    out = {}
    for k, v in t.items():
        line = lines.key(k, start)
        if k not in schema:
            raise ScriptError(path, line, f"{where}.{k}" if where else k, f"unknown key; known: {', '.join(schema)}")
        out[k] = _typed(path, line, f"{where}.{k}", v, schema[k])
    return out


def read_toml(path: Path, what: str, error: type[ScriptError] = ScriptError) -> tuple[dict, TomlLines]:
    """A TOML file's tables and where its keys are; ``error`` (a ScriptError) names the file, the line
    and the reason when it cannot be read or is not TOML."""
    try:
        text = path.read_text()
    except OSError as e:
        raise error(path, 0, "-", f"cannot read the {what}: {e.strerror}") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"line (\d+)", str(e))
        raise error(path, int(m.group(1)) if m else 0, "-", f"not valid TOML: {e}") from None
    return raw, TomlLines(text)


def load_script(path: Path | str, catalogue: Catalogue) -> Script:
    """Read and check a script; a ScriptError names the file, line, key and reason."""
    path = Path(path)
    raw, lines = read_toml(path, "script")
    for k in raw:
        if k not in ("world", "link", "operation"):
            raise ScriptError(
                path,
                lines.table(k) if not isinstance(raw[k], list) else lines.header(k, 0),
                k,
                "unknown table; known: world, link, operation",
            )
    world = _table(path, lines, raw.get("world", {}), _WORLD, lines.table("world"), "world")
    if world.get("scene", "fixture") not in SCENES:
        raise ScriptError(
            path,
            lines.key("scene", lines.table("world")),
            "world.scene",
            f"unknown scene {world['scene']!r}; known: {', '.join(SCENES)}",
        )
    for k, v in world.get("calibration", {}).items():
        line = lines.key(k, lines.table("world.calibration"))
        if k not in _CALIBRATION:
            raise ScriptError(path, line, f"world.calibration.{k}", f"unknown error; known: {', '.join(_CALIBRATION)}")
        world["calibration"][k] = _typed(path, line, f"world.calibration.{k}", v, float)
    link = _table(path, lines, raw.get("link", {}), _LINK, lines.table("link"), "link")
    if not 0 <= link.get("loss", 0.0) < 1:
        raise ScriptError(path, lines.key("loss", lines.table("link")), "link.loss", "must be a probability in [0, 1)")
    for k in ("delay_s", "uplink_delay_s", "downlink_delay_s", "jitter_s"):
        if link.get(k, 0.0) < 0:
            raise ScriptError(path, lines.key(k, lines.table("link")), f"link.{k}", "must be >= 0 s")
    ops = raw.get("operation", [])
    if not isinstance(ops, list):
        raise ScriptError(path, lines.table("operation"), "operation", "must be an array of tables: [[operation]]")
    out: list[ScriptOperation] = []
    registered: dict[str, str] = {}  # label -> kind, across operations
    for n, op in enumerate(ops):
        start = lines.header("operation", n)
        end = lines.header("operation", n + 1) - 1 if n + 1 < len(ops) else None
        before = out[-1].built if out else None
        out.append(_operation(path, lines, op, start, end, n, catalogue, registered, before))
    if not out:
        raise ScriptError(path, 1, "operation", "the script has no [[operation]]: nothing to do")
    return Script(path, world, link, out)


def _operation(path, lines, op, start, end, n, catalogue, registered, before=None) -> ScriptOperation:
    where = f"operation[{n + 1}]"
    t = _table(
        path,
        lines,
        {k: v for k, v in op.items() if k not in ("pick", "construct", "use", "operator")},
        _OPERATION,
        start,
        where,
    )
    if "kind" not in op:
        raise ScriptError(path, start, f"{where}.kind", f"missing; one of {', '.join(KINDS)}")
    kind = t["kind"]
    if kind not in KINDS:
        raise ScriptError(
            path, lines.key("kind", start), f"{where}.kind", f"unknown operation {kind!r}; known: {', '.join(KINDS)}"
        )
    o = ScriptOperation(kind, start)
    for k in ("epipolar", "preview", "dispatch", "expect", "reason_contains", "operator_toward"):
        if k in t:
            setattr(o, k, t[k])
    if o.epipolar not in EPIPOLAR_SOURCES:
        raise ScriptError(path, lines.key("epipolar", start), f"{where}.epipolar", "is 'auto', 'believed' or 'targets'")
    if o.expect not in STATUSES:
        raise ScriptError(path, lines.key("expect", start), f"{where}.expect", f"one of {', '.join(STATUSES)}")
    o.options = {k: t[k] for k in ("tolerance_px", "timeout_s", "settle_cycles", "settle_mean_px") if k in t}
    o.follow_on = t.get("follow_on", False)
    if o.follow_on and before is None:
        raise ScriptError(path, lines.key("follow_on", start), f"{where}.follow_on", "there is no operation before it")
    for k, v in t.get("settings", {}).items():
        o.settings[k] = _typed(path, lines.key(k, start), f"{where}.settings.{k}", v, float)
    # feature name -> point / line, as the script builds them (a follow-on starts with those before it;
    # the session keeps only the scene's, and says so for a role given one of the hand's)
    kinds: dict[str, str] = dict(before) if o.follow_on else {}
    o.built = kinds
    at = _At(path, lines, op, start, end, where)
    cams = OPERATIONS[kind].cameras if kind in OPERATIONS else ()
    _picks(at, o, kinds, catalogue, cams)
    _uses(at, o, kinds, registered)
    _constructs(at, o, kinds)
    _roles_and_registered(at, t, o, kinds, registered)
    _operator_inputs(at, o)
    if o.operator_toward is not None and o.operator_toward not in kinds:
        raise ScriptError(
            path,
            lines.key("operator_toward", start),
            f"{where}.operator_toward",
            f"{o.operator_toward!r} is not picked or built here",
        )
    return o


class _At(NamedTuple):
    """Where in the script an operation's tables are: for the error that names file, line and key."""

    path: Path
    lines: TomlLines
    op: dict
    start: int
    end: int
    where: str

    def items(self, key: str) -> list[tuple[int, int, dict]]:
        """The operation's ``[[operation.key]]`` tables: (index, first line, table)."""
        got = _list(self.path, self.lines, self.op, key, self.start, self.where)
        return [(m, self.lines.header(f"operation.{key}", m, self.start - 1, self.end), d) for m, d in enumerate(got)]


def _picks(at: _At, o: ScriptOperation, kinds: dict[str, str], catalogue, cams) -> None:
    for m, pl, p in at.items("pick"):
        d = _table(at.path, at.lines, p, _PICK, pl, f"{at.where}.pick[{m + 1}]")
        pick = parse_pick(at.path, at.lines, d, pl, f"{at.where}.pick[{m + 1}]", catalogue, cams)
        if pick.name in kinds:
            raise ScriptError(
                at.path, at.lines.key("name", pl), f"{at.where}.pick[{m + 1}].name", f"{pick.name} is picked twice"
            )
        kinds[pick.name] = pick_kind(pick, catalogue)
        o.picks.append(pick)


def _uses(at: _At, o: ScriptOperation, kinds: dict[str, str], registered: dict[str, str]) -> None:
    for m, ul, u in at.items("use"):
        d = _table(at.path, at.lines, u, _USE, ul, f"{at.where}.use[{m + 1}]")
        if d.get("label") not in registered:
            raise ScriptError(
                at.path,
                at.lines.key("label", ul),
                f"{at.where}.use[{m + 1}].label",
                f"no earlier operation registers {d.get('label')!r}",
            )
        name = d.get("name", d["label"])
        kinds[name] = registered[d["label"]]
        o.uses.append((d["label"], name))


def _constructs(at: _At, o: ScriptOperation, kinds: dict[str, str]) -> None:
    path, lines = at.path, at.lines
    for m, cl, c in at.items("construct"):
        key = f"{at.where}.construct[{m + 1}]"
        d = _table(path, lines, c, _CONSTRUCT, cl, key)
        for k in ("name", "kind", "of"):
            if k not in d:
                raise ScriptError(path, cl, f"{key}.{k}", "missing")
        if d["kind"] not in INPUT_KINDS:
            raise ScriptError(
                path,
                lines.key("kind", cl),
                f"{key}.kind",
                f"unknown construction {d['kind']!r}; known: {', '.join(INPUT_KINDS)}",
            )
        want = INPUT_KINDS[d["kind"]]
        of = d["of"]
        if len(of) != len(want) or not all(isinstance(x, str) for x in of):
            raise ScriptError(
                path,
                lines.key("of", cl),
                f"{key}.of",
                f"{d['kind']} is built on {len(want)} features ({', '.join(want)}): give their names",
            )
        for x, k in zip(of, want, strict=True):
            if x not in kinds:
                raise ScriptError(path, lines.key("of", cl), f"{key}.of", f"{x!r} is not picked or built before it")
            if kinds[x] != k:
                raise ScriptError(
                    path,
                    lines.key("of", cl),
                    f"{key}.of",
                    f"{d['kind']} is built on {', '.join(want)}, and {x} is a {kinds[x]}",
                )
        kinds[d["name"]] = OUTPUT_KIND[d["kind"]]
        o.constructs.append(Construct(d["name"], d["kind"], list(of), cl, d.get("height_mm")))


def _roles_and_registered(
    at: _At, t: dict, o: ScriptOperation, kinds: dict[str, str], registered: dict[str, str]
) -> None:
    path, lines, where = at.path, at.lines, at.where
    roles_line = lines.key("roles", at.start)
    for role, name in t.get("roles", {}).items():
        if not isinstance(name, str) or name not in kinds:
            raise ScriptError(path, roles_line, f"{where}.roles.{role}", f"{name!r} is not picked or built here")
        if role in ROLE_KIND and kinds[name] != ROLE_KIND[role]:
            raise ScriptError(
                path, roles_line, f"{where}.roles.{role}", f"{role} is a {ROLE_KIND[role]}: {name} is a {kinds[name]}"
            )
        o.roles[role] = name
    for label, name in t.get("register", {}).items():
        if name not in kinds:
            raise ScriptError(
                path, lines.key("register", at.start), f"{where}.register.{label}", f"{name!r} is not picked here"
            )
        o.register[label] = name
        registered[label] = kinds[name]


def _operator_inputs(at: _At, o: ScriptOperation) -> None:
    for m, ol, u in at.items("operator"):
        key = f"{at.where}.operator[{m + 1}]"
        d = _table(at.path, at.lines, u, _OPERATOR, ol, key)
        tw = d.get("twist", [])
        if len(tw) != 6 or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in tw):
            raise ScriptError(
                at.path, at.lines.key("twist", ol), f"{key}.twist", "six numbers: (vx, vy, vz) m/s, (wx, wy, wz) rad/s"
            )
        o.operator.append(OperatorInput(d.get("at_s", 0.0), d.get("for_s", 0.5), tuple(float(x) for x in tw)))


def _list(path, lines, op, key, start, where) -> list[dict]:
    v = op.get(key, [])
    if not isinstance(v, list) or not all(isinstance(x, dict) for x in v):
        raise ScriptError(
            path, lines.key(key, start), f"{where}.{key}", f"must be an array of tables: [[operation.{key}]]"
        )
    return v
