"""The operator session on rendered images: its prompts, picks, proposals, constructions and refusals.

Clicks are placed from the true cameras (a test knows where things are); the session sees only the
rendered images, the believed calibration and the nominal model.
"""

import cv2
import numpy as np
import pytest

from app.bench.session import epipolar_trials
from app.session import FrameSet, Session
from sim.calibration import CalibrationError, true_calibration
from sim.catalogue import load_catalogue
from sim.local import LocalModel
from sim.meters import feature_world
from sim.render import Renderer, mujoco_camera
from sim.site import SiteIO
from sim.world import World

RIG = ("ext_left", "ext_right")


class Scene:
    """One scene's held frame set, its true cameras, and a session on it."""

    def __init__(self, name: str, seed: int = 0) -> None:
        self.world = World()
        if name == "fixture":
            from sim.experiment import HEAD_TILT_DEG, SCENARIO, Experiment

            ex = Experiment()
            q, *_ = ex.start_pose(np.random.default_rng(seed))
            self.world, self.renderer = ex.world, ex.renderer
            ex.reset(q)
            local_scene, tilt = SCENARIO, HEAD_TILT_DEG
        else:
            self.world.reset(name)
            self.renderer = Renderer(self.world.model)
            local_scene, tilt = name, 0.0
        self.catalogue = load_catalogue()
        self.believed = CalibrationError.sample(seed).believed(true_calibration(self.world.model))
        site = SiteIO(self.world, self.renderer, self.believed)
        frames = site.capture(RIG)
        self.frames = FrameSet(frames[RIG[0]].index, 0.0, {c: frames[c].image for c in RIG}, site.encoders())
        self.local = LocalModel(self.believed, local_scene)
        for head in ("left", "right"):
            self.local.world.place_head(head, 0.0, np.radians(tilt))
        self.cams = {c: mujoco_camera(self.world.model, self.world.data, c) for c in RIG}

    def session(self, kind: str = "positioning") -> Session:
        s = Session(self.believed, self.catalogue, self.local)
        assert s.begin(kind, self.frames).ok
        return s

    def uv(self, label: str, cam: str = RIG[0]) -> np.ndarray:
        """The true projection of a catalogue feature (an edge: its two ends)."""
        P, _ = feature_world(self.world, self.catalogue[label])
        return self.cams[cam].project(P)

    def close(self) -> None:
        self.local.close()
        self.renderer.close()


@pytest.fixture(scope="module")
def fixture_scene():
    s = Scene("fixture")
    yield s
    s.close()


@pytest.fixture(scope="module")
def home():
    s = Scene("home")
    yield s
    s.close()


@pytest.fixture(scope="module")
def floppy():
    s = Scene("floppy")
    yield s
    s.close()


def off(uv: np.ndarray, k: int) -> np.ndarray:
    """A click 3 px from ``uv``, in one of eight directions."""
    a = k * np.pi / 4
    return uv + 3.0 * np.array([np.cos(a), np.sin(a)])


def test_the_approach_is_offered_only_once_a_goal_image_is_taught(fixture_scene):
    s = Session(fixture_scene.believed, fixture_scene.catalogue, fixture_scene.local)
    offers = {o.kind: o for o in s.offers()}
    assert offers["positioning"].available and offers["insertion"].available
    assert not offers["approach"].available and "teach" in offers["approach"].why
    refused = s.begin("approach", fixture_scene.frames)
    assert not refused.ok and "no taught goal image" in refused.text
    assert not s.begin("welding", fixture_scene.frames).ok


def test_the_prompts_walk_an_operation_pick_by_pick_and_undo_steps_back(fixture_scene):
    s = fixture_scene.session("positioning")
    p = s.prompt()
    assert (p.role, p.kind, p.camera, p.awaiting) == ("P", "point", "ext_left", "pick")
    assert "the hand's point (P)" in p.text
    r = s.pick("ext_left", *off(fixture_scene.uv("target.10")[0], 1), frame=fixture_scene.frames.index)
    assert r.ok and r.snapped.target_id == 10
    p = s.prompt()
    assert (p.awaiting, p.camera) == ("match", "ext_right")
    assert s.accept().ok and s.roles == {"P": "P"}
    assert s.prompt().role == "Q"
    # a helper named for a construction fills no slot; the construction named Q does
    for name, label in (("A", "target.13"), ("B", "target.14"), ("C", "target.15"), ("D", "target.16")):
        assert s.pick_label(label, name).ok
    assert "Q" not in s.roles
    assert s.construct("line-through", ["A", "B"], "L").ok
    assert s.construct("line-through", ["C", "D"], "M").ok
    assert s.construct("intersection", ["L", "M"], "Q").ok and s.roles["Q"] == "Q"
    assert s.prompt().awaiting == "checks"
    refused = s.undo()  # Q is a construction used by nothing: it goes, and its role with it
    assert refused.ok and "Q" not in s.roles
    assert not s.undo().ok or "M" not in s.features  # M goes next (L would be refused while M uses it)
    assert s.clear().ok and not s.features and s.spec() == "still to pick: P, Q"


def test_picks_a_few_pixels_off_land_on_the_rendered_feature(fixture_scene, home, floppy):
    s = fixture_scene.session()
    for k, tid in enumerate(range(10, 17)):
        true = fixture_scene.uv(f"target.{tid}")[0]
        r = s.pick("ext_left", *off(true, k), type="target")
        assert r.ok and r.snapped.target_id == tid
        assert np.linalg.norm(r.snapped.uv - true) < 0.05  # targets: a few hundredths of a pixel
        s.undo()
    s = home.session()
    for k, (label, cam) in enumerate(
        [
            ("oru.corner.top_back_left", "ext_left"),
            ("drive.corner.top_front_right", "ext_right"),
            ("oru.corner.top_back_right", "ext_right"),
        ]
    ):
        true = home.uv(label, cam)[0]
        r = s.pick(cam, *off(true, 2 * k + 1), type="corner")
        assert r.ok, r.text
        assert np.linalg.norm(r.snapped.uv - true) < 0.15  # the corner tracker's accuracy goal
        s.undo()
    s = floppy.session()  # the heads turned to the drive, whose edges stand clear there
    for k, label in enumerate(["drive.edge.side_front_right", "drive.slot.edge"]):
        a, b = floppy.uv(label)
        r = s.pick("ext_left", *off(a + 0.5 * (b - a), 2 * k), type="edge")
        assert r.ok, r.text
        true_line = np.cross([*a, 1.0], [*b, 1.0])
        true_line /= np.hypot(*true_line[:2])
        assert abs(true_line @ [*r.snapped.uv, 1.0]) < 0.15
        run = np.degrees(np.arctan2(*(b - a)[::-1]))
        assert abs((r.snapped.angle_deg - run + 90) % 180 - 90) < 0.5
        s.undo()


def test_a_click_between_two_similar_edges_is_a_choice_between_them_and_adds_nothing(floppy):
    """The marking's two sides 7 px apart: no edge stands alone at the click (ambiguous, as before), so
    the session offers each, tracked on its own, and takes none until the operator chooses."""
    s = floppy.session("alignment")
    a, b = floppy.uv("oru.marking.l1_edge", "ext_right")
    r = s.pick("ext_right", *(a + 0.5 * (b - a) + [0.0, 1.0]), type="edge")
    assert not r.ok and "ambiguous" in r.text and "second parallel edge" in r.text and "choose one" in r.text
    assert len(r.alternatives) >= 2
    n = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
    sides = sorted(float(n @ (alt.snapped.uv - a)) for alt in r.alternatives)
    assert any(abs(x) < 1.5 for x in sides) and sides[-1] - sides[0] > 5.0  # l1's edge, and the other side
    assert not s.features and s.prompt().awaiting == "pick"


def test_a_click_off_any_feature_is_refused_with_the_reasons_and_loses_nothing(fixture_scene):
    s = fixture_scene.session()
    assert s.pick_label("target.10", "P").ok
    grey = fixture_scene.frames.images["ext_left"].mean(axis=2)
    gy, gx = np.gradient(grey)
    flat = np.hypot(gx, gy) < 0.5
    # the centre of a 41 px square of flat wall, away from the border
    ok = cv2.erode(flat.astype(np.uint8), np.ones((41, 41), np.uint8)) > 0
    ok[:40], ok[-40:], ok[:, :40], ok[:, -40:] = False, False, False, False
    v, u = np.argwhere(ok)[0]
    r = s.pick("ext_left", float(u), float(v))
    assert not r.ok and "no target within 12 px" in r.text and "no corner within 12 px" in r.text
    assert list(s.features) == ["P"] and s.roles == {"P": "P"}
    r = s.pick("ext_left", 700.0, 20.0)
    assert not r.ok and "outside the ext_left image" in r.text
    r = s.pick("ext_left", float(u), float(v), frame=fixture_scene.frames.index + 1)
    assert not r.ok and "held at frame" in r.text


def test_constructions_are_checked_in_both_images_and_in_space(fixture_scene):
    s = fixture_scene.session("positioning")
    for name, label in (("A", "target.13"), ("B", "target.14"), ("C", "target.15"), ("D", "target.16")):
        assert s.pick_label(label, name).ok
    for name, label in (("E", "target.6"), ("F", "target.8")):
        assert s.pick_label(label, name).ok
    r = s.construct("line-through", ["A", "A"], "X")
    assert not r.ok and "px apart: the line through them is undefined" in r.text
    r = s.construct("intersection", ["A", "B"], "X")
    assert not r.ok and "built on line, line: A is a point" in r.text
    assert s.construct("line-through", ["A", "B"], "L").ok
    assert s.construct("line-through", ["C", "D"], "M").ok
    assert s.construct("line-through", ["E", "F"], "K").ok
    # the fixture's L and M cross in space (by design); L and a line between two targets on the floor do not
    assert s.construct("intersection", ["L", "M"], "Q").ok
    r = s.construct("intersection", ["L", "K"], "X")
    assert not r.ok and "do not meet in space" in r.text and "px off each other's epipolar lines" in r.text
    r = s.construct("midpoint", ["A", "B"], "Mid")
    assert r.ok and "not projectively invariant" in r.text


def test_a_goal_that_moves_with_the_hand_and_an_unsatisfiable_insertion_are_refused(fixture_scene):
    s = fixture_scene.session("positioning")
    assert s.pick_label("target.10", "P").ok and s.pick_label("target.11", "Q").ok
    refusals = [c.text for c in s.checks() if c.level == "refuse"]
    assert any("moves with the hand" in t for t in refusals)
    # the spec itself refuses P onto P, whatever the page or the script made of it
    same = s.spec()
    same = type(same)(same.kind, same.features, {"P": "P", "Q": "P"}, rig=same.rig)
    assert any("built on P, which moves with the hand" in p for p in same.problems())
    s = fixture_scene.session("insertion")
    for name, label in (
        ("P", "target.10"),
        ("R", "target.12"),
        ("S", "target.11"),
        ("A", "target.13"),
        ("B", "target.14"),
        ("C", "target.15"),
        ("D", "target.16"),
    ):
        assert s.pick_label(label, name).ok
    assert s.construct("line-through", ["A", "B"], "L").ok
    assert s.construct("line-through", ["A", "B"], "M").ok
    refusals = [c.text for c in s.checks() if c.level == "refuse"]
    assert any("no pose satisfies this task" in t and "the same line" in t for t in refusals)
    s.undo()
    assert s.construct("line-through", ["C", "D"], "M").ok
    checks = s.checks()
    assert not [c for c in checks if c.level == "refuse"] and any("well conditioned" in c.text for c in checks)


def test_registered_features_are_found_again_in_a_later_operation(fixture_scene):
    s = fixture_scene.session("positioning")
    r = s.pick("ext_left", *off(fixture_scene.uv("target.10")[0], 3), name="P")
    assert r.ok and s.accept().ok
    assert s.register("tool.point", "P").ok
    assert not s.register("nothing", "Z").ok
    assert s.begin("alignment", fixture_scene.frames).ok
    r = s.use("tool.point", "P")
    assert r.ok and s.roles.get("P") == "P" and s.features["P"].picks["ext_right"].target_id == 10
    assert not s.use("tool.tip").ok


def test_the_true_match_is_proposed_first_in_95_percent_of_picks():
    tally = epipolar_trials(scenes=("home", "floppy"), seeds=(0, 1), displaced=False)
    assert sum(tally.matchable.values()) >= 40
    assert tally.rate() >= 0.95, tally.misses
    assert tally.rate(("target",)) == 1.0


def test_a_stand_off_up_the_fixture_line_is_a_true_point_of_it(fixture_scene):
    """Targets 14 and 13 run up the fixture's line L; the stand-off 20 mm up from 14, built on the
    rendered images, triangulates with the true cameras onto the true line."""
    s = fixture_scene.session("alignment")
    for name, label in (("A", "target.14"), ("B", "target.13")):
        assert s.pick_label(label, name).ok
    assert s.construct("line-through", ["A", "B"], "L").ok
    r = s.construct("stand-off", ["L", "A"], "X", 20.0)
    assert r.ok, r.text
    P = [fixture_scene.cams[c].projection_matrix for c in RIG]
    uv = [r.feature.values[c].h[:2] / r.feature.values[c].h[2] for c in RIG]
    X = cv2.triangulatePoints(*P, uv[0][:, None], uv[1][:, None])
    X = (X[:3] / X[3]).ravel()
    a = feature_world(fixture_scene.world, fixture_scene.catalogue["target.14"])[0][0]
    b = feature_world(fixture_scene.world, fixture_scene.catalogue["target.13"])[0][0]
    u = (b - a) / np.linalg.norm(b - a)
    assert np.linalg.norm(np.cross(X - a, u)) < 3e-4  # on the true line, to the targets' own accuracy
    assert 0.013 < (X - a) @ u < 0.027  # 20 mm asked; the believed rig's scale decides the rest
    for name, label in (("P", "target.10"), ("R", "target.12")):
        assert s.pick_label(label, name).ok
    spec = s.spec()
    assert not isinstance(spec, str), spec
    assert any(f.name == "X" and abs(f.height_m - 0.020) < 1e-12 for f in spec.features)
    assert not s.construct("stand-off", ["L", "A"], "Y").ok  # no height given: refused


def test_positioning_onto_a_stand_off_ends_on_the_true_line():
    """The remote's executor builds the stand-off on its own images (F from the targets it sees) and
    servoes the plate's target 10 onto it: it ends on the true fixture line, 50 mm up from target 14
    give or take the believed rig's scale; asked to come in 30 mm higher first (via_mm), it does."""
    from servo.executor import Executor

    scene = Scene("fixture", seed=1)
    try:
        site = SiteIO(scene.world, scene.renderer, scene.believed)
        frames = site.capture(RIG)
        fs = FrameSet(frames[RIG[0]].index, 0.0, {c: frames[c].image for c in RIG}, site.encoders())
        s = Session(scene.believed, scene.catalogue, scene.local)
        assert s.begin("positioning", fs).ok
        for name, label in (("P", "target.10"), ("A", "target.14"), ("B", "target.13")):
            assert s.pick_label(label, name).ok
        assert s.construct("line-through", ["A", "B"], "L").ok
        assert s.construct("stand-off", ["L", "A"], "Q", 50.0).ok
        spec = s.spec(extra={"via_mm": 30.0})
        assert not isinstance(spec, str), spec
        a = feature_world(scene.world, scene.catalogue["target.14"])[0][0]
        b = feature_world(scene.world, scene.catalogue["target.13"])[0][0]
        u = (b - a) / np.linalg.norm(b - a)
        ex = Executor(site, rate_hz=12.5)
        res = ex.begin(spec, [frames])
        highest = -1.0
        while res is None:
            res = ex.cycle()
            highest = max(highest, (feature_world(scene.world, scene.catalogue["target.10"])[0][0] - a) @ u)
            if res is None:
                site.advance(ex.dt)
        assert res.status == "converged", res.reason
        P = feature_world(scene.world, scene.catalogue["target.10"])[0][0]
        assert highest > (P - a) @ u + 0.015  # up at the via (80 mm believed) before it came down to 50
        assert np.linalg.norm(np.cross(P - a, u)) < 3e-4  # on the line, as positioning on the line itself is
        assert 0.035 < (P - a) @ u < 0.065
    finally:
        scene.close()


def test_a_guarded_insertion_follows_on_with_the_scenes_features_only(floppy):
    s = Session(floppy.believed, floppy.catalogue, floppy.local)
    r = s.follow_on("guarded insertion", floppy.frames)
    assert not r.ok and "nothing was built" in r.text
    # the believed calibration's wide band: the hand's point, anywhere (it must not be kept)
    assert s.begin("positioning", floppy.frames, "believed").ok
    for cam in RIG:
        assert s.pick(cam, 320.0, 200.0, type="fixed", name="P", frame=floppy.frames.index).ok
    assert s.pick_label("drive.slot.end_right", "Q").ok and s.roles == {"P": "P", "Q": "Q"}
    refused = s.follow_on("approach", floppy.frames)
    assert not refused.ok and "same fixed cameras" in refused.text
    r = s.follow_on("guarded insertion", floppy.frames)
    assert r.ok, r.text
    q = s.features["Q"]
    # the corner stays where it was picked, as a fixed point of the drive (the disk may now stand beside it)
    assert set(s.features) == {"Q"} and q.type == "fixed" and q.label == "drive.slot.end_right"
    assert np.allclose(q.picks["ext_left"].uv, floppy.uv("drive.slot.end_right")[0], atol=1.0)
    assert s.roles == {"Q": "Q"} and "L" in s.prompt().text  # the axis is still to pick


def _detections(cam, centres: np.ndarray, rng) -> list:
    """Targets as the detector reports them: each centre and four corners 15 mm around it (in the
    world's x-y), projected, with a few hundredths of a pixel of noise."""
    from tracking.targets import TargetDetection

    out = []
    for i, c in enumerate(centres):
        pts = np.vstack([c, c + 0.015 * np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])])
        uv = cam.project(pts) + rng.normal(0.0, 0.03, (5, 2))
        out.append(TargetDetection(i, uv[0], uv[1:], 0.1))
    return out


def test_the_targets_give_the_epipolar_geometry_unless_they_lie_in_one_plane(floppy):
    """'auto' takes F from the targets both cameras see when they fix it: then the true match lies
    within a pixel of the line. Targets all in one plane leave F undetermined (a homography explains
    them): refused with that reason, and 'auto' falls back on the believed calibration."""
    from app.session.proposals import epipolar_rms_px, fundamental_targets

    rng = np.random.default_rng(4)
    c1, c2 = floppy.cams.values()
    spread = rng.uniform([-0.25, -0.25, 0.05], [0.25, 0.2, 0.45], (5, 3))
    F = fundamental_targets(_detections(c1, spread, rng), _detections(c2, spread, rng))
    assert not isinstance(F, str), F
    X = rng.uniform([-0.2, -0.2, 0.0], [0.2, 0.2, 0.4], (30, 3))
    assert epipolar_rms_px(F, c1.project(X), c2.project(X)) < 1.0
    flat = spread.copy()
    flat[:, 2] = 0.1
    why = fundamental_targets(_detections(c1, flat, rng), _detections(c2, flat, rng))
    assert isinstance(why, str) and "lie in one plane" in why, why

    s = floppy.session()
    assert s.epipolar == "auto"
    r = s.pick(RIG[0], *(floppy.uv("drive.slot.end_left")[0] + 1.0))
    assert r.ok, r.text
    assert r.proposal.source == "targets" and r.proposal.band_px <= 6.0
    assert np.linalg.norm(r.proposal.best.uv - floppy.uv("drive.slot.end_left", RIG[1])[0]) < 1.0


def test_edges_turned_40_degrees_between_the_cameras_are_matched_first():
    """The ORU scene of held-out seed 104 sees the drive's top edges (its front, its back and the slot's
    lip, parallel and a few pixels apart) 36-42 degrees turned in the right camera from the left. Their
    matches were dropped as "turned too far" (30 degrees), and a square patch around a crossing could
    not tell the three apart: each holds its neighbours. Ranked by the profile along the epipolar
    plane, every edge's true match is proposed first."""
    tally = epipolar_trials(scenes=("oru",), seeds=(104,), displaced=True)
    assert tally.matchable.get("edge", 0) >= 4
    assert tally.rate(("edge",)) == 1.0, tally.misses


def test_every_corner_s_match_is_proposed_first_on_held_out_scenes():
    """Held-out seeds 101 and 105 of the floppy and ORU scenes. Two of the corners' true matches were
    not offered at all: the ORU's far corner, whose meet of edges lies 3 px from its corner response
    (a blunt vertex the snap's 3 px missed), and the slot's end, which the believed cameras' depth
    segment put 65 px off a line the targets draw within a pixel."""
    tally = epipolar_trials(scenes=("floppy", "oru"), seeds=(101, 105), displaced=True)
    assert tally.matchable.get("corner", 0) >= 20
    assert tally.rate(("corner",)) == 1.0, tally.misses
