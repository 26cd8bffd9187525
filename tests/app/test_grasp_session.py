"""The ORU grasp built in the operator session: edges clicked in the left palm image only, their meets,
the roles, and the spec that crosses the link; refusals with their reasons."""

import numpy as np
import pytest

from app.session import FrameSet, Session
from sim.calibration import CalibrationError, true_calibration
from sim.catalogue import load_catalogue
from sim.local import LocalModel
from sim.meters import feature_world
from sim.render import Renderer, mujoco_camera
from sim.site import SiteIO
from sim.world import World

PALM = ("palm_left", "palm_right")
EDGES = {
    "h": ("gripper.finger_l.tip_edge", 0.45),
    "f": ("gripper.finger_l.inner_edge", 0.3),  # lower down: target 2 stands beside the edge near the tip
    "l1": ("oru.marking.l1_edge", 0.32),
    "l2": ("oru.marking.l2_edge", 0.2),
}


@pytest.fixture(scope="module")
def oru():
    world = World()
    world.reset("oru")
    renderer = Renderer(world.model)
    believed = CalibrationError.sample(1).believed(true_calibration(world.model))
    site = SiteIO(world, renderer, believed)
    frames = site.capture(PALM)
    fs = FrameSet(frames[PALM[0]].index, 0.0, {c: frames[c].image for c in PALM}, site.encoders())
    cam = mujoco_camera(world.model, world.data, PALM[0])

    def click(name: str) -> np.ndarray:
        label, t = EDGES[name]
        uv = cam.project(feature_world(world, load_catalogue()[label])[0])
        return uv[0] + t * (uv[1] - uv[0]) + np.array([0.8, -0.6])

    yield believed, fs, click
    renderer.close()


def session(oru) -> Session:
    believed, fs, _ = oru
    s = Session(believed, load_catalogue(), LocalModel(believed, "oru"), "oru")
    assert s.begin("grasp", fs).ok
    return s


def test_the_grasp_is_picked_in_one_camera_and_becomes_the_spec_that_crosses_the_link(oru):
    _, fs, click = oru
    s = session(oru)
    assert "in the palm left image" in s.prompt().text and s.prompt().role == "H"
    for name in EDGES:
        r = s.pick("palm_left", *click(name), frame=fs.index, type="edge", name=name)
        assert r.ok and "in the palm left image" in r.text, r.text
        assert s.pending is None  # no match is asked for in the other camera
    for r in (
        s.construct("intersection", ["h", "f"], "P2"),
        s.construct("intersection", ["l1", "l2"], "P1"),
        s.assign("H", "h"),
        s.assign("P", "P2"),
        s.assign("L", "l1"),
        s.assign("Q", "P1"),
    ):
        assert r.ok, r.text
    spec = s.spec(timeout_s=60.0)
    assert spec.kind == "grasp" and spec.problems() == []
    edges = [f for f in spec.features if type(f).__name__ == "EdgeLine"]
    assert len(edges) == 4 and all(len(f.at) == 1 and f.at[0][0] == "palm_left" for f in edges)
    checks = s.checks()
    assert not [c for c in checks if c.level == "refuse"], checks
    assert checks[-1].text.startswith("ready: the grasp")


def test_a_click_in_the_other_camera_or_off_any_edge_is_refused_and_loses_nothing(oru):
    _, fs, click = oru
    s = session(oru)
    assert s.pick("palm_left", *click("h"), frame=fs.index, type="edge", name="h").ok
    r = s.pick("palm_right", *click("f"), frame=fs.index, type="edge", name="f")
    assert not r.ok and "picked in the palm left image only" in r.text
    r = s.pick("palm_left", 60.0, 20.0, frame=fs.index, type="edge", name="f")  # the cell's bare wall
    assert not r.ok and "no edge" in r.text
    assert list(s.features) == ["h"]
    assert "still to pick" in s.spec()
