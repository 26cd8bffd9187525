"""An edge's match is judged, and proposed, where its line crosses the epipolar line of the first pick:
a proposal on the matching edge away from that crossing used to be refused on accept as "more than the
6 px the calibration error allows" (sb, e1, e2 of the guided floppy), and so was a click on that edge
away from the crossing."""

from pathlib import Path

import pytest

from app.demo import floppy
from app.demo.guide import LEFT, RIGHT, FloppyGuide
from app.demo.run import FLOPPY_WORLD
from app.session.operations import RIGS
from app.session.run import ScriptedSession
from app.session.script import Script
from app.session.truth import OperatorEye


@pytest.fixture(scope="module")
def runner():
    r = ScriptedSession(Script(Path("<test>"), {**FLOPPY_WORLD, "seed": 3}, {"delay_s": 0.5}, []), log=print)
    yield r
    r.close()


STEPS = {s.name: s for s in floppy.STEPS}


@pytest.mark.parametrize("name", ["sb", "e1", "e2"])
def test_an_edge_s_proposal_is_at_its_crossing_and_a_click_anywhere_along_the_match_is_accepted(runner, name):
    s, g = runner.session, FloppyGuide()
    eye = OperatorEye(runner.truth.world, runner.catalogue, 3, jitter_px=0.0)
    frames = runner.frames(RIGS["external"])
    assert g.start(s, frames).ok
    st = STEPS[name]
    r = s.pick(LEFT, *eye.click(st.label, LEFT, st.along), frame=frames.index, type="edge", name=name)
    assert r.ok and eye.sees(st.label, LEFT, r.snapped, 3.0), r.text
    prop = r.proposal
    band = prop.band_px
    line = prop.line  # the first pick's epipolar line in the right image
    if name != "sb":  # (sb, high on the disk's side, has no candidate on the line in this world: it is clicked)
        assert prop.candidates, prop.note
        # every candidate offered lies on the epipolar line (at its crossing), and its accept is not refused
        assert max(prop.distances_px) <= band
        meant = [i for i, c in enumerate(prop.candidates) if eye.sees(st.label, RIGHT, c, 3.0)]
        assert meant, f"{name}: none of the {len(prop.candidates)} candidates is the {st.label}"
        got = s.accept(meant[0])
        assert got.ok, got.text
        right = s.features[name].picks[RIGHT]
        assert abs(line[:2] @ right.uv + line[2]) < 1.0  # the match's point is the crossing
        s.undo()
    # clicks on the matching edge far from the crossing: taken at the crossing, not refused
    for along in (0.3, 0.7):
        assert s.pick(LEFT, *eye.click(st.label, LEFT, st.along), frame=frames.index, type="edge", name=name).ok
        got = s.pick(RIGHT, *eye.click(st.label, RIGHT, along), frame=frames.index)
        assert got.ok, f"{name} clicked {along:.0%} along in the right image: {got.text}"
        right = s.features[name].picks[RIGHT]
        assert eye.sees(st.label, RIGHT, right, 3.0) and abs(line[:2] @ right.uv + line[2]) < 1.0
        s.undo()
    s.clear()
