"""The floppy demo's guided mode on the session: prompts that say what to click and why, clicks routed
as the step asks, refusals that say what to do first, and the constructions built without a click."""

from pathlib import Path

import pytest

from app.demo import floppy
from app.demo.guide import LEFT, RIGHT, FloppyGuide, play_phase1
from app.demo.run import FLOPPY_WORLD
from app.session import Session
from app.session.operations import RIGS
from app.session.run import ScriptedSession
from app.session.script import Script
from app.session.truth import OperatorEye


@pytest.fixture(scope="module")
def runner():
    r = ScriptedSession(Script(Path("<test>"), {**FLOPPY_WORLD, "seed": 3}, {"delay_s": 0.5}, []), log=print)
    yield r
    r.close()


def test_the_guide_walks_the_steps_and_refuses_what_comes_too_early(runner):
    s, g = runner.session, FloppyGuide()
    eye = OperatorEye(runner.truth.world, runner.catalogue, 3)
    frames = runner.frames(RIGS["external"])
    assert "press **start**" in g.prompt(s)
    elsewhere = g.start(Session(runner.believed, runner.catalogue, runner.local, "fixture"), frames)
    assert not elsewhere.ok and "floppy scene" in elsewhere.text and g.stage == "idle"
    early = g.click(s, LEFT, 100.0, 100.0, frames.index)
    assert not early.ok and "no pick is asked for now" in early.text
    assert g.start(s, frames).ok and g.stage == "picking"
    first = floppy.STEPS[0]
    assert g.prompt(s).startswith(f"step 1 of {len(floppy.STEPS)}, {first.name}: {first.prompt}")
    wrong = g.click(s, RIGHT, *eye.click(first.label, RIGHT), frames.index)
    assert not wrong.ok and "left image first" in wrong.text and not s.features
    assert not g.build(s).ok  # nothing picked yet
    assert not g.confirm(s, frames).ok and "dispatch phase 1 and let it converge first" in g.confirm(s, frames).text
    clicks, why = play_phase1(g, s, frames.index, eye)
    assert not why, why
    assert clicks <= 15 and g.stage == "built"
    assert {"P", "R", "S", "L", "M"} <= set(s.features) and not [c for c in s.checks() if c.level == "refuse"]
    assert "**dispatch** phase 1" in g.prompt(s)
    assert FloppyGuide.options("built")["extra"]["via_mm"] == floppy.VIA_MM
