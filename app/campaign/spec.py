"""Campaign files (TOML): a sweep of runs, checked whole before anything runs.

    [campaign]
    name = "servo against calibration error"
    out = "campaigns/calibration"          # the table, summary and plot go here

    [[sweep]]                              # every combination of its lists is a run
    scene = "home"
    operations = ["positioning", "alignment", "insertion"]
    calibration_scales = [0, 1, 2, 3]      # times the believed calibration's default errors
    world_errors = ["default"]             # or "OBJECT_MM,OBJECT_DEG,GRASP_MM,GRASP_DEG"
    seeds = { first = 1, count = 10 }      # or a list: [1, 2, 3]

A sweep may name session scripts instead of a scene and operations (``scripts = ["a.toml"]``, paths
relative to the campaign file), and a link delay for the runs that go through the link (``delay_s``:
the demos' default is 3 s, a script's its own ``[link]``). Errors name the file, the line, the key and the reason.
"""

from __future__ import annotations

import itertools
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.campaign.runs import DEFAULT, OPERATIONS, Run, links
from app.session.script import TomlLines, read_toml
from app.session.script_picks import ScriptError
from sim.world_error import WorldErrorMagnitudes

_CAMPAIGN = {"name": str, "out": str}
_SWEEP = {
    "scene": str,
    "operations": list,
    "scripts": list,
    "calibration_scales": list,
    "world_errors": list,
    "seeds": (list, dict),
    "delay_s": (int, float),
}
DELAY_S = 3.0
MAX_SCALE = 10.0  # beyond ten times the default errors the believed cameras no longer see the scene


class CampaignError(ScriptError):
    """A campaign file that cannot run: names the file, the line, the key and the reason."""


@dataclass
class Campaign:
    path: Path
    name: str
    out: Path
    runs: list[Run]


def _lists(path: Path, key: str, line: int, value: Any, want: type) -> list:
    if not isinstance(value, list):
        raise CampaignError(path, line, key, f"must be a list, not {value!r}")
    if not value:
        raise CampaignError(path, line, key, "is empty: the sweep would have no runs")
    for v in value:
        if want is float and isinstance(v, int) and not isinstance(v, bool):
            continue
        if not isinstance(v, want) or isinstance(v, bool):
            raise CampaignError(path, line, key, f"must hold {want.__name__}s, not {v!r}")
    return [float(v) if want is float else v for v in value]


def load_campaign(path: Path | str, out: Path | None = None) -> Campaign:
    """Read and check a campaign; a CampaignError names the file, line, key and reason."""
    path = Path(path)
    raw, lines = read_toml(path, "campaign", CampaignError)
    for k in raw:
        if k not in ("campaign", "sweep"):
            line = lines.table(k) if not isinstance(raw[k], list) else lines.header(k, 0)
            raise CampaignError(path, line, k, "unknown table; known: campaign, sweep")
    head = raw.get("campaign", {})
    start = lines.table("campaign")
    for k, v in head.items():
        if k not in _CAMPAIGN:
            raise CampaignError(
                path, lines.key(k, start), f"campaign.{k}", f"unknown key; known: {', '.join(_CAMPAIGN)}"
            )
        if not isinstance(v, str):
            raise CampaignError(path, lines.key(k, start), f"campaign.{k}", f"must be a string, not {v!r}")
    sweeps = raw.get("sweep", [])
    if not isinstance(sweeps, list):
        raise CampaignError(path, lines.table("sweep"), "sweep", "must be an array of tables: [[sweep]]")
    if not sweeps:
        raise CampaignError(path, 1, "sweep", "the campaign has no [[sweep]]: nothing to run")
    runs: list[Run] = []
    for n, sweep in enumerate(sweeps):
        runs += _sweep(path, lines, sweep, n)
    seen: set[tuple] = set()
    unique = [r for r in runs if not (r.key() in seen or seen.add(r.key()))]
    name = head.get("name", path.stem)
    return Campaign(path, name, out or Path(head.get("out", Path("campaigns") / path.stem)), unique)


def _sweep(path: Path, lines: TomlLines, sweep: dict, n: int) -> list[Run]:
    start = lines.header("sweep", n)
    where = f"sweep[{n + 1}]"

    def line(k: str) -> int:
        return lines.key(k, start)

    for k, v in sweep.items():
        if k not in _SWEEP:
            raise CampaignError(path, line(k), f"{where}.{k}", f"unknown key; known: {', '.join(_SWEEP)}")
        if not isinstance(v, _SWEEP[k]) or isinstance(v, bool):
            raise CampaignError(path, line(k), f"{where}.{k}", f"not {v!r}: see the format in docs/campaigns.md")
    scripts = sweep.get("scripts")
    if scripts is not None:
        if "scene" in sweep or "operations" in sweep:
            raise CampaignError(
                path, line("scripts"), f"{where}.scripts", "a sweep has scripts, or a scene and operations"
            )
        items = [(scene, "script", p) for p, scene in _scripts(path, line("scripts"), f"{where}.scripts", scripts)]
    else:
        scene = sweep.get("scene")
        if scene not in OPERATIONS:
            raise CampaignError(
                path,
                line("scene") if scene is not None else start,
                f"{where}.scene",
                f"unknown scene {scene!r}; known: {', '.join(OPERATIONS)}" if scene else "missing (or scripts = [...])",
            )
        if "operations" not in sweep:
            raise CampaignError(
                path, start, f"{where}.operations", f"missing; {scene} has {', '.join(OPERATIONS[scene])}"
            )
        ops = _lists(path, f"{where}.operations", line("operations"), sweep["operations"], str)
        for op in ops:
            if op not in OPERATIONS[scene]:
                raise CampaignError(
                    path,
                    line("operations"),
                    f"{where}.operations",
                    f"unknown operation {op!r} in scene {scene}; known: {', '.join(OPERATIONS[scene])}",
                )
        items = [(scene, op, "") for op in ops]
    scales = _lists(
        path,
        f"{where}.calibration_scales",
        line("calibration_scales"),
        sweep.get("calibration_scales", [1.0]),
        float,
    )
    for s in scales:
        if not 0 <= s <= MAX_SCALE:
            raise CampaignError(
                path, line("calibration_scales"), f"{where}.calibration_scales", f"{s:g} is not in [0, {MAX_SCALE:g}]"
            )
    worlds = _lists(path, f"{where}.world_errors", line("world_errors"), sweep.get("world_errors", [DEFAULT]), str)
    for w in worlds:
        if w == DEFAULT:
            continue
        try:
            WorldErrorMagnitudes.parse(w)
        except ValueError as e:
            raise CampaignError(path, line("world_errors"), f"{where}.world_errors", f"{e}, or {DEFAULT!r}") from None
        fixed = [(scene, op) for scene, op, _ in items if not links(scene, op)]
        if fixed:
            raise CampaignError(
                path,
                line("world_errors"),
                f"{where}.world_errors",
                f"{fixed[0][1]} in {fixed[0][0]} has its objects where the model has them: only {DEFAULT!r} (world "
                "errors are for the demos and scripts)",
            )
    seeds = _seeds(path, line("seeds") if "seeds" in sweep else start, f"{where}.seeds", sweep.get("seeds"))
    linked = any(links(scene, op) for scene, op, _ in items)
    if "delay_s" in sweep and not linked:
        raise CampaignError(
            path, line("delay_s"), f"{where}.delay_s", "no operation of this sweep goes through the link"
        )
    delay = float(sweep.get("delay_s", DELAY_S))
    if delay < 0:
        raise CampaignError(path, line("delay_s"), f"{where}.delay_s", "must be >= 0 s")
    runs = []
    for (scene, op, script), scale, world, seed in itertools.product(items, scales, worlds, seeds):
        if op == "script":  # a script keeps its own link unless the sweep sets the delay
            runs.append(Run(scene, op, scale, world, seed, script, delay if "delay_s" in sweep else 0.0))
        else:
            runs.append(Run(scene, op, scale, world, seed, script, delay if links(scene, op) else 0.0))
    return runs


def is_campaign(path: Path) -> bool:
    """Whether a TOML file is a campaign (it has a [[sweep]]) rather than a session script."""
    try:
        return "sweep" in tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError):
        return False


def session_scripts(folder: Path) -> list[Path]:
    """The session scripts in a folder (its TOML files that are not campaigns), by name."""
    return [p for p in sorted(folder.glob("*.toml")) if not is_campaign(p)]


def _scripts(path: Path, line: int, key: str, scripts: list) -> list[tuple[str, str]]:
    """Each script's resolved path and scene, once it loads."""
    from app.session.script import load_script
    from sim.catalogue import load_catalogue

    if not scripts:
        raise CampaignError(path, line, key, "is empty: the sweep would have no runs")
    out = []
    for s in scripts:
        if not isinstance(s, str):
            raise CampaignError(path, line, key, f"must hold paths, not {s!r}")
        p = (path.parent / s).resolve()
        try:
            script = load_script(p, load_catalogue())
        except ScriptError as e:
            raise CampaignError(path, line, key, f"{s}: {e}") from None
        out.append((str(p), script.world.get("scene", "fixture")))
    return out


def _seeds(path: Path, line: int, key: str, seeds: Any) -> list[int]:
    if seeds is None:
        raise CampaignError(path, line, key, "missing: a list of seeds, or { first = N, count = M }")
    if isinstance(seeds, dict):
        unknown = set(seeds) - {"first", "count"}
        first, count = seeds.get("first", 1), seeds.get("count")
        if unknown or not isinstance(first, int) or not isinstance(count, int) or isinstance(count, bool):
            raise CampaignError(path, line, key, "must be { first = N, count = M } with whole numbers")
        if count < 1:
            raise CampaignError(path, line, key, f"count = {count}: the sweep would have no runs")
        return list(range(first, first + count))
    return _lists(path, key, line, seeds, int)
