"""The on-board software does not trust the ground: specs sent straight up the link, past the session's
checks, are refused by the remote before anything moves, with the session's own sentences."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from servo.operation import LineThrough, TargetPoint
from sim.experiment import spec
from sim.link.channel import LinkSettings
from sim.linked import LinkedSites


def _with(s, *features):
    """``s`` with some of its features replaced by name."""
    by = {f.name: f for f in features}
    return replace(s, features=tuple(by.get(f.name, f) for f in s.features))


CASES = {
    # eq. 4 with M the same line as L: with P and R on L, S can only reach lines d(S, PR) from L
    "no pose satisfies eq. 4": (
        _with(spec("insertion"), LineThrough("M", "A", "B")),
        "no pose satisfies this task",
    ),
    # the goal on the tool plate, which the hand carries: P onto the plate's own S
    "a goal that moves with the hand": (
        replace(spec("positioning"), roles={"P": "P", "Q": "S"}),
        "the goal Q (S) is on the target_11, which moves with the hand",
    ),
    # P and R the same target: the line through them is undefined
    "coincident points": (_with(spec("alignment"), TargetPoint("R", 10)), "coincide"),
    # a line through one point twice
    "a line through one point": (
        _with(spec("alignment"), LineThrough("L", "A", "A")),
        "the line through them is undefined",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_the_remote_refuses_an_ill_posed_spec_before_anything_moves(ex, believed, start, case):
    bad, words = CASES[case]
    ex.reset(start)
    ls = LinkedSites(ex.world, believed, LinkSettings.symmetric(0.5), renderer=ex.renderer)
    try:
        q0 = ex.world.arm_q.copy()
        op = ls.ground.dispatch(bad)
        assert ls.run_until(lambda: ls.ground.result(op) is not None, 20.0)
        r = ls.ground.result(op)
        assert r["status"] == "rejected" and words in r["reason"], r
        assert np.abs(ex.world.arm_q - q0).max() < 1e-3  # nothing moved (a milliradian: the servos' hold)
    finally:
        ls.close()
