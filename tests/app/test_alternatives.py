"""When more than one edge fits a click, the session offers them ranked with a reason each, and the
operator takes one by its number or by clicking on it; a number not offered is refused, naming those
that are."""

from pathlib import Path

import numpy as np
import pytest
from test_strokes import _two_edges

from app.demo import floppy
from app.demo.guide import LEFT, RIGHT, FloppyGuide
from app.demo.run import FLOPPY_WORLD
from app.session.operations import RIGS
from app.session.picking import edge_alternatives
from app.session.run import ScriptedSession
from app.session.script import Script
from app.session.truth import OperatorEye
from app.session.types import FrameSet


def test_a_click_between_two_parallel_edges_6_px_apart_offers_both_each_tracked_on_its_own():
    image, edges, d = _two_edges()
    for click in (edges[0] + [3.0, 0.0], edges[0] + [2.0, 1.0]):  # between them
        alts = edge_alternatives("cam", image, click)
        assert len(alts) == 2, [a.reason for a in alts]
        for p in edges:  # each of the two, to a third of a pixel along 40 px of it
            assert any(
                max(abs(a.snapped.line[:2] @ q + a.snapped.line[2]) for q in (p - 20 * d, p + 20 * d)) < 0.3
                for a in alts
            )
        # ranked nearest the click first, each with why
        off = [abs(a.snapped.line[:2] @ click + a.snapped.line[2]) for a in alts]
        assert off == sorted(off) and all("px" in a.reason or "through the click" in a.reason for a in alts)
    assert edge_alternatives("cam", np.full((120, 160), 90, np.uint8), np.array([80.0, 60.0])) == []


@pytest.fixture(scope="module")
def runner():
    r = ScriptedSession(Script(Path("<test>"), {**FLOPPY_WORLD, "seed": 3}, {"delay_s": 0.5}, []), log=print)
    yield r
    r.close()


def test_two_parallel_edges_on_the_held_images_are_a_choice_and_a_number_or_a_click_takes_one(runner):
    """The two synthetic edges put on the held images: a click between them is a choice, not a refusal."""
    image, edges, d = _two_edges((640, 480))
    frames = runner.frames(RIGS["external"])
    s = runner.session
    held = FrameSet(frames.index, frames.time, {c: image for c in RIGS["external"]}, frames.joints)
    assert s.begin("positioning", held).ok
    r = s.pick(LEFT, *(edges[0] + [3.0, 0.0]), frame=held.index, type="edge", name="e")
    assert not r.ok and len(r.alternatives) == 2 and "choose one" in r.text
    assert "e" not in s.features and s.pending is None  # nothing taken yet
    wrong = s.choose(3)
    assert not wrong.ok and "alternative 3 does not exist: this pick offers 1, 2" in wrong.text
    far = int(np.argmax([abs(a.snapped.line[:2] @ edges[1] + a.snapped.line[2]) < 0.3 for a in r.alternatives])) + 1
    took = s.choose(far)
    assert took.ok and abs(s.pending_pick.line[:2] @ edges[1] + s.pending_pick.line[2]) < 0.3
    # the same click again offers both again; a click on the near one's line takes that one
    r = s.pick(LEFT, *(edges[0] + [3.0, 0.0]), frame=held.index, type="edge", name="e")
    assert len(r.alternatives) == 2
    on = s.pick(LEFT, *(edges[0] + 8.0 * d), frame=held.index, type="edge", name="e")
    assert on.ok and abs(s.pending_pick.line[:2] @ edges[0] + s.pending_pick.line[2]) < 0.3
    assert s.alternatives == ()  # taken: nothing more is offered
    s.clear()


def test_a_match_click_beside_a_parallel_edge_is_offered_the_edge_meant_and_taking_it_builds_the_feature(runner):
    """The drive's right front edge e2 clicked in the right image where a weaker edge runs 4 px beside it:
    refused as ambiguous before; now the edge that stands alone under a 3 px search is offered."""
    s, g = runner.session, FloppyGuide()
    eye = OperatorEye(runner.truth.world, runner.catalogue, 3, jitter_px=0.0)
    frames = runner.frames(RIGS["external"])
    assert g.start(s, frames).ok
    st = {x.name: x for x in floppy.STEPS}["e2"]
    assert s.pick(LEFT, *eye.click(st.label, LEFT, st.along), frame=frames.index, type="edge", name="e2").ok
    r = s.pick(RIGHT, *eye.click(st.label, RIGHT, 0.15), frame=frames.index)
    meant = [k for k, a in enumerate(r.alternatives, 1) if eye.sees(st.label, RIGHT, a.snapped)]
    assert meant, r.text
    took = s.choose(meant[0])
    assert took.ok and "e2" in s.features, took.text
    assert eye.sees(st.label, RIGHT, s.features["e2"].picks[RIGHT])
    s.clear()
