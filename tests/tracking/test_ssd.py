"""SSD patterns on exactly warped synthetic textures and on rendered images, beside OpenCV's KLT."""

import cv2
import numpy as np
import pytest
from synthetic import texture

from sim.accuracy import rendered_ssd_errors
from tracking.ssd import SSDPattern

SIZE = (320, 240)
C = np.array([160.0, 120.0])


def moved(dx, dy, angle_deg=0.0, scale=1.0, seed=0):
    """The texture after the image motion x -> C + s R (x - C) + d, and that motion."""
    t = np.radians(angle_deg)
    A = np.eye(3)
    A[:2, :2] = scale * np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    A[:2, 2] = C + [dx, dy] - A[:2, :2] @ C
    return texture(SIZE, warp=np.linalg.inv(A), seed=seed), A


@pytest.mark.parametrize("warp", ["translation", "similarity", "affine"])
def test_subpixel_shifts_are_recovered(warp, rng):
    errs = []
    for seed in range(5):
        s = SSDPattern(warp=warp)
        assert s.initialise(texture(SIZE, seed=seed), C)
        for _ in range(4):
            d = rng.uniform(-3, 3, 2)
            st = s.track(moved(*d, seed=seed)[0])
            assert not st.lost, st.reason
            errs.append(np.linalg.norm(st.centre - (C + d)))
            s.initialise(texture(SIZE, seed=seed), C)
    assert max(errs) <= 0.03  # the issue asks for 0.1 px


def test_rotation_and_scale_are_tracked_by_the_similarity_warp():
    s = SSDPattern(warp="similarity")
    assert s.initialise(texture(SIZE), C)
    img, _ = moved(1.3, -0.8, angle_deg=6.0, scale=1.05)
    st = s.track(img)
    assert np.linalg.norm(st.centre - (C + [1.3, -0.8])) < 0.02
    assert st.angle_deg == pytest.approx(6.0, abs=0.1)
    assert st.scale == pytest.approx(1.05, abs=0.002)


def test_large_motion_is_found_through_the_pyramid():
    s = SSDPattern()
    assert s.initialise(texture(SIZE), C)
    st = s.track(moved(12.0, -9.0)[0])
    assert not st.lost and np.linalg.norm(st.centre - (C + [12.0, -9.0])) < 0.02
    s1 = SSDPattern(levels=1)
    assert s1.initialise(texture(SIZE), C)
    st1 = s1.track(moved(12.0, -9.0)[0])
    assert st1.lost or np.linalg.norm(st1.centre - (C + [12.0, -9.0])) > 1.0  # without it: no lock


def test_flat_patch_is_rejected_with_its_texture_figure():
    v = SSDPattern().initialise(np.full(SIZE[::-1], 90, np.uint8), C)
    assert not v and "too little texture" in v.reason


def test_occlusion_is_a_loss_not_a_wrong_lock():
    s = SSDPattern()
    assert s.initialise(texture(SIZE), C)
    img = moved(0.5, 0.5)[0].copy()
    img[100:140, 140:180] = 30.0 + 200.0 * (np.indices((40, 40)).sum(0) % 2)  # a checkered occluder
    st = s.track(img)
    assert st.lost and "no longer matches" in st.reason


def test_as_accurate_as_opencv_klt_on_the_same_patches(rng):
    ours, klt = [], []
    for seed in range(8):
        ref = texture(SIZE, seed=seed)
        d = rng.uniform(-3, 3, 2)
        img, _ = moved(*d, seed=seed)
        s = SSDPattern(warp="translation")
        assert s.initialise(ref, C)
        ours.append(np.linalg.norm(s.track(img).centre - (C + d)))
        p, st, _ = cv2.calcOpticalFlowPyrLK(
            ref.astype(np.uint8), img.astype(np.uint8), C[None].astype(np.float32), None, winSize=(21, 21), maxLevel=2
        )
        assert st[0, 0] == 1
        klt.append(np.linalg.norm(p[0] - (C + d)))
    assert np.median(ours) <= np.median(klt)


def test_rendered_target_patch_follows_a_panning_camera(world, renderer, catalogue):
    errs, motion = rendered_ssd_errors(world, renderer, catalogue)
    assert motion > 10.0  # the target really moved across the image
    assert max(errs) <= 0.1, errs
