"""Artificial targets found in rendered images, against the true camera's projection."""

import numpy as np
import pytest

from sim.meters import feature_world, target_detectable
from sim.render import CAMERA_NAMES, RIGS, mujoco_camera
from tracking.targets import TargetDetector

# Measured over the three scenarios' 12 views (80 detections, 71 wholly visible): median 0.007 px,
# 90th percentile 0.017 px, worst 0.042 px. Issue 3 asks 0.1 px of every target centre.
MAX_PX = 0.1
P90_MAX_PX = 0.05
MEDIAN_MAX_PX = 0.02


@pytest.fixture(scope="module")
def detections(world, renderer, catalogue):
    det = TargetDetector()
    rows = []
    for scenario in ("home", "floppy", "oru"):
        world.reset(scenario)
        for cam_name in CAMERA_NAMES:
            cam = mujoco_camera(world.model, world.data, cam_name)
            found = {d.target_id: d for d in det.detect(renderer.render(world.data, cam_name))}
            for f in catalogue.of_kind("target"):
                P, _ = feature_world(world, f)
                whole = target_detectable(world, cam, f)
                d = found.pop(f.target_id, None)
                err = None if d is None else float(np.linalg.norm(d.centre - cam.project(P[0])))
                rows.append((scenario, cam_name, f.target_id, whole, err))
            assert not found, f"ids detected that are not in the catalogue: {list(found)}"
    return rows


def test_target_centres_lie_on_their_true_projection(detections):
    # Markers partly hidden by something in front are left out: one hidden at a corner by another
    # marker was measured 1.05 px off (the detector takes the occluder's edge for its own side).
    errs = [r[4] for r in detections if r[4] is not None and r[3]]
    assert len(errs) >= 50
    assert np.median(errs) <= MEDIAN_MAX_PX
    assert np.percentile(errs, 90) <= P90_MAX_PX
    for scenario, cam, tid, whole, err in detections:
        if err is not None and whole:
            assert err <= MAX_PX, f"target {tid} in {cam} ({scenario}): {err:.3f} px"


def test_wholly_visible_targets_are_found(detections):
    expected = [r for r in detections if r[3]]
    missed = [r[:3] for r in expected if r[4] is None]
    assert len(expected) >= 20
    assert not missed, missed


def test_external_pair_sees_six_targets_in_common(detections):
    for scenario in ("home", "floppy", "oru"):
        seen = [
            {r[2] for r in detections if r[0] == scenario and r[1] == cam and r[4] is not None}
            for cam in RIGS["external"]
        ]
        # with their corners, six targets give 30 correspondences for the fundamental matrix (3.1); the
        # floppy's heads turn to the drive and share four (20, still over the eight the matrix needs)
        assert len(seen[0] & seen[1]) >= (4 if scenario == "floppy" else 6), (scenario, seen)


def test_occluded_target_is_not_reported(world, renderer):
    world.reset("home")
    img = renderer.render(world.data, "ext_left").copy()
    det = TargetDetector()
    before = {d.target_id: d for d in det.detect(img)}
    tid, d = next(iter(before.items()))
    u, v = d.centre.astype(int)
    img[v - 6 : v + 7, u - 30 : u + 31] = 128  # a bar across the marker's middle
    assert tid not in {x.target_id for x in det.detect(img)}


def test_target_feature_is_picked_by_a_click_and_tracked_in_a_window(world, renderer, catalogue):
    from tracking.targets import Target

    world.reset("home")
    cam = mujoco_camera(world.model, world.data, "ext_left")
    f = catalogue.target(0)
    p = cam.project(feature_world(world, f)[0])[0]
    t = Target()
    assert t.initialise(renderer.render(world.data, "ext_left"), p + [5.0, -4.0])
    assert t.state.target_id == 0
    world.aim_head("left", np.radians(1.5), 0.0)
    world.step(300)
    s = t.track(renderer.render(world.data, "ext_left"))
    q = mujoco_camera(world.model, world.data, "ext_left").project(feature_world(world, f)[0])[0]
    assert not s.lost and np.linalg.norm(q - p) > 5.0 and np.linalg.norm(s.centre - q) < 0.1
    img = renderer.render(world.data, "ext_left").copy()
    u, v = s.centre.astype(int)
    img[v - 20 : v + 21, u - 20 : u + 21] = 128
    s = t.track(img)
    assert s.lost and "target 0: lost" in s.reason
    world.reset("home")


def test_a_click_away_from_any_target_is_rejected(world, renderer):
    from tracking.targets import Target

    world.reset("home")
    v = Target().initialise(renderer.render(world.data, "ext_left"), np.array([5.0, 5.0]))
    assert not v and "no target within 12 px of the click" in v.reason


@pytest.mark.parametrize("side", ["top", "left"])
def test_a_marker_at_the_image_border_is_tracked_where_it_was_found(world, renderer, catalogue, side):
    """A window that runs off the image still finds its marker (it once lost one 23 px from the top
    edge in the frame it had just been detected in)."""
    import cv2

    from tracking.targets import Target

    world.reset("home")
    img = renderer.render(world.data, "ext_left")
    d = next(x for x in TargetDetector().detect(img) if x.target_id == 4)
    # move the image so the marker's nearest corner sits 10 px from the border
    gap = d.corners.min(0) - 10.0
    shift = np.array([0.0, -gap[1]]) if side == "top" else np.array([-gap[0], 0.0])
    M = np.float32([[1, 0, shift[0]], [0, 1, shift[1]]])
    moved = cv2.warpAffine(img, M, (img.shape[1], img.shape[0]), flags=cv2.INTER_LINEAR)
    found = next(x for x in TargetDetector().detect(moved) if x.target_id == 4)
    t = Target()
    assert t.initialise(moved, found.centre)
    s = t.track(moved)
    assert not s.lost, s.reason
    assert np.linalg.norm(s.centre - found.centre) < 0.1  # one refinement pass from the last corners
