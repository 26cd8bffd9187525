"""Epipolar geometry against OpenCV, and correspondence ranking on rendered stereo pairs."""

import cv2
import numpy as np
import pytest

from sim.calibration import CalibrationError, true_calibration
from sim.meters import feature_world, target_detectable, visible_from
from sim.render import mujoco_camera
from tracking.corners import Corner
from tracking.stereo import (
    EpipolarMatcher,
    eight_point,
    fundamental_from_projections,
    fundamental_from_targets,
)
from tracking.targets import TargetDetector


def epipolar_distance(F: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Symmetric distance (px) of correspondences from each other's epipolar lines."""
    a = np.c_[x1, np.ones(len(x1))]
    b = np.c_[x2, np.ones(len(x2))]
    l2 = a @ F.T
    l1 = b @ F
    d2 = np.abs(np.sum(l2 * b, 1)) / np.hypot(l2[:, 0], l2[:, 1])
    d1 = np.abs(np.sum(l1 * a, 1)) / np.hypot(l1[:, 0], l1[:, 1])
    return (d1 + d2) / 2


def same_up_to_scale(A, B):
    A = A / np.linalg.norm(A)
    B = B / np.linalg.norm(B)
    return min(np.abs(A - B).max(), np.abs(A + B).max())


@pytest.fixture(scope="module")
def pair(world):
    world.reset("floppy")
    return mujoco_camera(world.model, world.data, "ext_left"), mujoco_camera(world.model, world.data, "ext_right")


def test_fundamental_from_projections_agrees_with_opencv(pair, rng):
    c1, c2 = pair
    X = rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.25, 0.3], (40, 3))
    x1, x2 = c1.project(X), c2.project(X)
    F = fundamental_from_projections(c1.projection_matrix, c2.projection_matrix)
    assert epipolar_distance(F, x1, x2).max() < 1e-6
    Fcv, _ = cv2.findFundamentalMat(x1, x2, cv2.FM_8POINT)
    assert same_up_to_scale(F, Fcv) < 1e-6


def test_eight_point_equals_opencv_and_rejects_too_few_or_degenerate_points(pair, rng):
    c1, c2 = pair
    X = rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.25, 0.3], (12, 3))
    x1, x2 = c1.project(X), c2.project(X)
    Fcv, _ = cv2.findFundamentalMat(x1, x2, cv2.FM_8POINT)
    assert same_up_to_scale(eight_point(x1, x2), Fcv) < 1e-6
    with pytest.raises(ValueError, match="at least 8 correspondences, got 7"):
        eight_point(x1[:7], x2[:7])
    flat = X.copy()
    flat[:, 2] = 0.0  # all on the floor: a plane does not determine F
    with pytest.raises(ValueError, match="degenerate"):
        eight_point(c1.project(flat), c2.project(flat))


@pytest.fixture(scope="module")
def views(world, renderer):
    out = []
    det = TargetDetector()
    for scenario in ("home", "floppy", "oru"):
        world.reset(scenario)
        cams = [mujoco_camera(world.model, world.data, n) for n in ("ext_left", "ext_right")]
        imgs = [renderer.render(world.data, n) for n in ("ext_left", "ext_right")]
        out.append((scenario, cams, imgs, [det.detect(i) for i in imgs]))
    return out


def test_fundamental_from_targets_puts_true_matches_on_their_lines(world, catalogue, views):
    for scenario, (c1, c2), _, (t1, t2) in views:
        world.reset(scenario)
        F = fundamental_from_targets(t1, t2)
        X = np.array([feature_world(world, f)[0][0] for f in catalogue.of_kind("corner")])
        assert np.median(epipolar_distance(F, c1.project(X), c2.project(X))) < 0.5, scenario


def test_too_few_common_targets_is_a_sentence():
    with pytest.raises(ValueError, match="only 0 targets are seen by both cameras"):
        fundamental_from_targets([], [])


def test_right_match_ranks_first_for_targets_and_trackable_corners(world, catalogue, views):
    """Corners: those the corner tracker accepts in both images (the others cannot be servoed on).

    Measured: 51 of 52 picks ranked first (the corners with F from the targets; targets with both F). With a
    believed calibration (focal 10 %, rotation 3 deg, position 30 mm) the line is up to 56 px off,
    so targets are matched by identity in an 80 px band.
    """
    truth = true_calibration(world.model)
    picks, right = 0, 0
    for scenario, (c1, c2), (i1, i2), (t1, t2) in views:
        world.reset(scenario)
        names = truth.kinematics.joint_names
        enc = dict(zip(names, world.joint_positions(names), strict=True))
        believed = CalibrationError.sample(3).believed(truth)
        b1, b2 = believed.camera("ext_left", enc), believed.camera("ext_right", enc)
        weak = EpipolarMatcher(fundamental_from_targets(t1, t2), band_px=2.0)
        calibrated = EpipolarMatcher(fundamental_from_projections(b1.projection_matrix, b2.projection_matrix), 80.0)
        for f in catalogue.of_kind("corner", "target"):
            P = feature_world(world, f)[0]
            if not all(c.depth(P[0]) > 0 and visible_from(world, c.c, P[0]) for c in (c1, c2)):
                continue
            p1, p2 = c1.project(P)[0], c2.project(P)[0]
            if not (c1.in_image(p1[None], 20)[0] and c2.in_image(p2[None], 20)[0]):
                continue
            if f.kind == "target":
                if not (target_detectable(world, c1, f) and target_detectable(world, c2, f)):
                    continue
                results = [m.targets(p1, t1, t2) for m in (weak, calibrated)]
            else:
                a, b = Corner(), Corner()
                if not (a.initialise(i1, p1) and b.initialise(i2, p2)):
                    continue
                results = [weak.corners(i1, i2, a.state.point)]
            for r in results:
                picks += 1
                right += r.best is not None and np.linalg.norm(r.best.point - p2) < 1.0
    assert picks >= 45
    assert right >= 0.95 * picks
