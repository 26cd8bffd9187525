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


def test_the_check_judges_m_through_its_stand_off_points_as_the_remote_does():
    """Held-out seed 115: M is the line through the two stand-off points, and the remote's measure judges
    it through them. The session's check before dispatch took M as the meet of its back-projected planes
    instead, which the believed calibration (10 % focal errors on this seed) put 120 mm from L, and
    refused a task the remote would have servoed ("no pose satisfies this task"). Built from the same
    clicks, the check now passes, and the stand-off points lie on L as the check sees them."""
    import numpy as np

    from app.session.checks import held_measurement
    from servo.tasks import _point_line_distance

    r = ScriptedSession(Script(Path("<test>"), {**FLOPPY_WORLD, "seed": 115}, {"delay_s": 0.5}, []), log=print)
    try:
        s, g = r.session, FloppyGuide()
        frames = r.frames(RIGS["external"])
        assert g.start(s, frames).ok
        _, why = play_phase1(g, s, frames.index, OperatorEye(r.truth.world, r.catalogue, 115))
        assert not why, why
        assert not [c.text for c in s.checks() if c.level == "refuse"]
        m, rig, _ = held_measurement(s)
        assert m.through["M"] == tuple(s.features["M"].of[:2])
        # M as the check takes it is the two stand-off points; from its back-projected planes it would
        # run a decimetre away from them
        A, B = rig.built_line_points(m, "M")
        assert np.allclose(A, rig.point(m, m.through["M"][0])) and np.allclose(B, rig.point(m, m.through["M"][1]))
        X, u = rig.line_points(m, "M")
        assert min(_point_line_distance(p, X, u - X) for p in (A, B)) > 0.05
    finally:
        r.close()


def test_the_operator_takes_the_proposed_match_meant_by_its_number(monkeypatch):
    """Held-out seed 108: the drive's front-left edge (e1) is proposed in the right image, but not first.
    The simulated operator looks at the numbered candidates as the page draws them and takes the one meant
    (one gesture), where accepting the first and undoing cost three and took the run past 15 gestures."""
    from app.demo import guide as guide_module

    r = ScriptedSession(Script(Path("<test>"), {**FLOPPY_WORLD, "seed": 108}, {"delay_s": 0.5}, []), log=print)
    try:
        s, g = r.session, FloppyGuide()
        eye = OperatorEye(r.truth.world, r.catalogue, 108)
        frames = r.frames(RIGS["external"])
        assert g.start(s, frames).ok
        taken: dict[str, int | None] = {}
        proposed = guide_module._proposed

        def seen(session, eye_, label):
            k = proposed(session, eye_, label)
            taken[label] = k
            return k

        monkeypatch.setattr(guide_module, "_proposed", seen)
        clicks, why = play_phase1(g, s, frames.index, eye)
        assert not why, why
        e1 = next(st for st in floppy.STEPS if st.name == "e1")
        assert taken[e1.label] is not None and taken[e1.label] > 0  # not the first candidate, yet offered
        assert eye.sees(e1.label, RIGHT, s.features["e1"].picks[RIGHT])
        assert clicks == floppy.clicks() + 1 <= 15  # the one gesture of choosing it
    finally:
        r.close()
