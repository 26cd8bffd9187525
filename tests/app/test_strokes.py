"""Edges picked with a stroke along them: only an edge in the stroke's direction, along its span, and
beside a parallel neighbour the one the stroke ran along."""

from pathlib import Path

import numpy as np
import pytest

from app.demo.guide import FloppyGuide
from app.demo.run import FLOPPY_WORLD
from app.session.operations import RIGS
from app.session.picking import Snapped, snap, snap_stroke
from app.session.run import ScriptedSession
from app.session.script import Script
from app.session.truth import OperatorEye

TILT = np.pi / 2 + 0.1  # near vertical, downwards: the bright side is to the right


def _two_edges(size: tuple[int, int] = (160, 120), sub: int = 8) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """Two parallel steps of the same polarity 6 px apart (60 -> 130 -> 200 grey levels), each pixel the
    mean of 8 x 8 point samples over its square (antialiased, sub-pixel exact)."""
    p1, p2 = np.array([80.0, 60.0]), np.array([86.0, 60.0])
    d = np.array([np.cos(TILT), np.sin(TILT)])
    n = np.array([d[1], -d[0]])  # towards the bright side
    w, h = size
    o = (np.arange(sub) + 0.5) / sub - 0.5
    V, U = np.meshgrid((np.arange(h)[:, None] + o).ravel(), (np.arange(w)[:, None] + o).ravel(), indexing="ij")
    img = np.full(U.shape, 60.0)
    for p, value in ((p1, 130.0), (p2, 200.0)):
        img[(U - p[0]) * n[0] + (V - p[1]) * n[1] > 0] = value
    image = np.round(img.reshape(h, sub, w, sub).mean(axis=(1, 3))).astype(np.uint8)
    return image, [p1, p2], d


def _distance(s: Snapped, p: np.ndarray, d: np.ndarray) -> float:
    """The snapped line's largest distance from the true edge through p along d, over 40 px of it."""
    return max(abs(s.line[:2] @ q + s.line[2]) for q in (p - 20 * d, p + 20 * d))


def test_a_stroke_along_either_of_two_parallel_edges_6_px_apart_picks_that_one():
    image, edges, d = _two_edges()
    for k, p in enumerate(edges):
        hand = np.array([0.8, -0.6]) * (1 if k else -1)  # a hand's stroke: a pixel off, a little turned
        got = snap_stroke("cam", image, p - 18 * d + hand, p + 18 * d - 0.5 * hand)
        assert isinstance(got, Snapped), got
        assert _distance(got, p, d) < 0.3, k
        other = edges[1 - k]
        assert abs(got.line[:2] @ other + got.line[2]) > 5.0


def test_a_stroke_across_an_edge_or_along_nothing_says_why_and_a_short_one_is_a_click():
    image, edges, d = _two_edges()
    n = np.array([-d[1], d[0]])
    across = snap_stroke("cam", image, edges[0] - 15 * n, edges[0] + 15 * n)  # at right angles to the edges
    assert isinstance(across, str) and "no edge with contrast" in across  # none runs the stroke's way
    c, s_ = np.cos(np.radians(20)), np.sin(np.radians(20))
    turned = np.array([[c, -s_], [s_, c]]) @ d  # 20 degrees off the edges: more than a stroke allows
    off = snap_stroke("cam", image, edges[1] - 15 * turned, edges[1] + 15 * turned)
    assert isinstance(off, str) and "degrees away from the direction given" in off, off
    blank = np.full((120, 160), 90, np.uint8)
    nothing = snap_stroke("cam", blank, np.array([40.0, 30.0]), np.array([45.0, 80.0]))
    assert isinstance(nothing, str) and "no edge with contrast" in nothing
    # under 5 px: a click at its start (there, between the two edges, a click is ambiguous; a stroke is not)
    short = snap_stroke("cam", image, edges[0] + [1.0, 0.0], edges[0] + [3.0, 2.0])
    assert short == snap("edge", "cam", image, edges[0] + [1.0, 0.0]) and "ambiguous" in short
    long = snap_stroke("cam", image, edges[0] + [1.0, 0.0] - 10 * d, edges[0] + [1.0, 0.0] + 10 * d)
    assert isinstance(long, Snapped)
    outside = snap_stroke("cam", image, np.array([150.0, 60.0]), np.array([190.0, 60.0]))
    assert isinstance(outside, str) and "outside the cam image" in outside


@pytest.mark.parametrize("seed", [1, 3, 104, 111])
def test_a_stroke_along_the_disk_s_leading_edge_picks_the_disk_not_the_slot_s_lip(seed):
    runner = ScriptedSession(Script(Path("<test>"), {**FLOPPY_WORLD, "seed": seed}, {"delay_s": 0.5}, []), log=print)
    try:
        eye = OperatorEye(runner.truth.world, runner.catalogue, seed)
        frames = runner.frames(RIGS["external"])
        s, g = runner.session, FloppyGuide()
        assert g.start(s, frames).ok
        lead, lip = "disk.edge.lead", "drive.slot.edge"
        for cam in RIGS["external"]:
            a, b = eye.click(lead, cam, 0.55), eye.click(lead, cam, 0.9)
            r = s.pick(cam, *a, frame=frames.index, type="edge", name=f"ld_{cam}", to=b)
            assert r.ok, r.text
            assert eye.sees(lead, cam, r.snapped), f"seed {seed} {cam}: the stroke did not pick the disk's lead"
            assert not eye.sees(lip, cam, r.snapped, 1.0)
            s.clear()
            assert g.start(s, frames).ok
    finally:
        runner.close()
