"""Box vertices the corner's own start refuses (a third edge not through the vertex, an arm beside a
parallel edge, a short arm): picked by a pair of the vertex's arms, offered as a choice where the pairs
meet at different points, and found again by the remote's tracker with the arms the pick chose."""

import numpy as np
import pytest

from app.bench.session import SCENE_ERRORS, epipolar_trials
from app.page import overlays
from app.session import FrameSet, Session
from servo.measure import initialise_picked
from servo.operation import OperationSpec
from sim.calibration import CalibrationError, true_calibration
from sim.catalogue import load_catalogue
from sim.local import LocalModel
from sim.meters import feature_world
from sim.render import Renderer, mujoco_camera
from sim.site import SiteIO
from sim.world import World
from sim.world_error import WorldError, WorldErrorMagnitudes
from tracking.corners import Corner

RIG = ("ext_left", "ext_right")


def test_box_vertices_their_own_arms_refuse_are_picked_on_held_out_scenes():
    """Held-out seeds 105 and 106 of the floppy and ORU scenes: 11 of their corner clicks were refused
    when a corner had to be its two strongest arms (the drive's and the ORU's box vertices: three faces
    meeting, an arm with the slot's lip or a bevel beside it). Now none is, and every corner's match is
    still proposed first."""
    tally = epipolar_trials(scenes=("floppy", "oru"), seeds=(105, 106), displaced=True)
    assert tally.refused.get("corner", 0) == 0, tally.misses
    assert tally.matchable.get("corner", 0) >= 30
    assert tally.rate(("corner",)) == 1.0, tally.misses


@pytest.fixture(scope="module")
def floppy_102():
    """The floppy scene of held-out seed 102 (its objects displaced, the calibration believed wrong)."""
    world = World(error=WorldError.sample(102, WorldErrorMagnitudes(*SCENE_ERRORS["floppy"])))
    world.reset("floppy")
    renderer = Renderer(world.model)
    cams = {c: mujoco_camera(world.model, world.data, c) for c in RIG}
    believed = CalibrationError.sample(102).believed(true_calibration(world.model))
    site = SiteIO(world, renderer, believed)
    frames = site.capture(RIG)
    fs = FrameSet(frames[RIG[0]].index, 0.0, {c: frames[c].image for c in RIG}, site.encoders())
    local = LocalModel(believed, "floppy")
    cat = load_catalogue()
    yield Session(believed, cat, local, "floppy"), fs, cams, world, cat
    local.close()
    renderer.close()


def test_two_vertices_close_together_are_a_choice_and_the_remote_finds_the_one_taken(floppy_102):
    """The disk's leading corner sits beside the slot's vertex: the edges near the click do not meet in
    one point, so the corner's own start refuses it. The pick offers the pairs of arms there instead,
    ranked with a reason each; taking the one on the disk's corner builds a feature whose spec carries
    the arms, and the remote's tracker, started from the spec as it crosses the link, finds the same
    point on the same image."""
    s, fs, cams, world, cat = floppy_102
    f = next(f for f in cat if f.label == "disk.corner.lead_a")
    P, _ = feature_world(world, f)
    left, right = (cams[c].project(P.mean(axis=0)[None])[0] for c in RIG)
    assert s.begin("positioning", fs).ok
    click = left + np.array([2.0, -2.0])
    assert not Corner().initialise(fs.images[RIG[0]], click)  # what the pick had before
    r = s.pick(RIG[0], *click, type="corner")
    assert not r.ok and len(r.alternatives) >= 2 and "choose one" in r.text, r.text
    assert all("corner" in a.reason and "deg" in a.reason for a in r.alternatives)
    # the page draws each offered corner numbered, with its two arms, so pairs on one point differ
    segs, labels = overlays.alternatives(s, RIG[0])
    assert [t for _, t in labels] == [f"alt {n}" for n in range(1, len(r.alternatives) + 1)]
    for a in r.alternatives:
        for deg in a.snapped.arms[:2]:
            d = np.array([np.cos(np.radians(deg)), np.sin(np.radians(deg))])
            assert any(
                np.allclose(p0, a.snapped.uv + 3.0 * d) and np.allclose(p1, a.snapped.uv + 16.0 * d)
                for p0, p1, _ in segs
            )
    assert "alternative 9 does not exist" in s.choose(9).text
    off = [float(np.linalg.norm(a.snapped.uv - left)) for a in r.alternatives]
    k = int(np.argmin(off))
    assert off[k] < 1.0 and sorted(off)[1] > 1.5  # one is the disk's corner, the others other vertices
    took = s.choose(k + 1)
    assert took.ok and took.proposal.best is not None, took.text
    assert np.linalg.norm(took.proposal.best.uv - right) < 1.0  # its match proposed first
    assert s.accept().ok
    q = s.pick(RIG[0], *s.detections(RIG[0])[0].centre, type="target")
    assert q.ok and s.accept().ok, q.text
    spec = s.spec()
    assert isinstance(spec, OperationSpec), spec
    spec = OperationSpec.from_message(spec.to_message())  # as the remote reads it
    corner = next(x for x in spec.features if type(x).__name__ == "CornerPoint")
    assert corner.arms_in(RIG[0]) is not None
    for cam in RIG:
        tracker, verdict = initialise_picked(corner, cam, fs.images[cam])
        assert verdict, verdict.reason
        truth = left if cam == RIG[0] else right
        assert np.linalg.norm(tracker.state.point - np.asarray(corner.click(cam)[:2])) < 0.2
        assert np.linalg.norm(tracker.state.point - truth) < 1.0
    s.clear()
