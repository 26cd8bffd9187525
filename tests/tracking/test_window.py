"""Window sampling against OpenCV's remap, and the window bounds check."""

from __future__ import annotations

import cv2
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tracking.window import Window, held, inside_image, sample_windows, to_grey


def _texture(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.uniform(0, 255, (120, 160)).astype(np.float32), (0, 0), 1.5)


def _remap(grey: np.ndarray, w: Window) -> np.ndarray:
    x, y = w.coordinates()
    ex, ey = w.axes()
    X, Y = np.meshgrid(x, y)
    mu = (w.centre[0] + X * ex[0] + Y * ey[0]).astype(np.float32)
    mv = (w.centre[1] + X * ex[1] + Y * ey[1]).astype(np.float32)
    return cv2.remap(grey, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


@settings(max_examples=40, deadline=None)
@given(
    u=st.integers(20 * 32, 140 * 32),
    v=st.integers(20 * 32, 100 * 32),
    quarter=st.integers(0, 3),
)
def test_samples_match_remap_on_its_grid(u: int, v: int, quarter: int) -> None:
    # At positions on a 1/32 px grid and quarter-turn angles, OpenCV's fixed-point remap is exact.
    grey = _texture()
    w = Window(np.array([u / 32, v / 32]), quarter * np.pi / 2, 21, 14)
    ours = sample_windows(grey, [w])[0]
    assert np.abs(ours - _remap(grey, w)).max() < 0.01


def test_samples_off_the_grid_and_past_the_border() -> None:
    grey = _texture(1)
    rng = np.random.default_rng(2)
    wins = [Window(rng.uniform([0, 0], [160, 120]), float(rng.uniform(-np.pi, np.pi)), 25, 16) for _ in range(30)]
    ours = sample_windows(grey, wins)
    # remap rounds positions to 1/32 px; the texture's gradient is under 20 grey levels/px
    for w, s in zip(wins, ours, strict=True):
        assert np.abs(s - _remap(grey, w)).max() < 20 / 32 + 0.01
    # a window wholly beyond the top-left corner repeats the corner pixel
    far = sample_windows(grey, [Window(np.array([-40.0, -30.0]), 0.3, 9, 9)])[0]
    assert np.allclose(far, grey[0, 0])


def test_inside_arrays_agree_with_windows() -> None:
    rng = np.random.default_rng(3)
    centres = rng.uniform([-10, -10], [170, 130], (200, 2))
    angles = rng.uniform(-np.pi, np.pi, 200)
    together = inside_image(centres[:, 0], centres[:, 1], angles, 35, 20, 160, 120)
    one_by_one = [Window(c, a, 35, 20).inside((120, 160)) for c, a in zip(centres, angles, strict=True)]
    assert together.tolist() == one_by_one
    assert 20 < sum(one_by_one) < 180  # both answers occur
    # a window whose corner sample sits exactly on the last pixel centre is inside; 0.01 px more is not
    assert Window(np.array([17.0, 9.5]), 0.0, 35, 20).inside((120, 160))
    assert not Window(np.array([16.99, 9.5]), 0.0, 35, 20).inside((120, 160))


def test_a_window_at_nan_samples_nan_and_reads_nothing() -> None:
    grey = _texture(4)
    out = sample_windows(grey, [Window(np.array([np.nan, 30.0]), 0.0, 7, 5), Window(np.array([40.0, 30.0]), 0.0, 7, 5)])
    assert np.isnan(out[0]).all()
    assert np.isfinite(out[1]).all()


def test_a_held_image_is_grey_once_and_a_live_one_as_it_is_now():
    """A held image (read-only, its own pixels) gives OpenCV's grey levels, converted once and kept read-only;
    an image that can change, or a view that can change under it, is converted as it is at each call."""
    rng = np.random.default_rng(3)
    live = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
    image = held(live)
    assert image is not live and not image.flags.writeable and held(image) is image
    g = to_grey(image)
    assert np.array_equal(g, cv2.cvtColor(live, cv2.COLOR_RGB2GRAY).astype(np.float32))
    assert to_grey(image) is g and not g.flags.writeable
    live[:] = 0  # the held copy is not the live image
    assert np.array_equal(to_grey(image), g)
    assert not to_grey(live).any()
    live[0, 0] = 255
    assert to_grey(live)[0, 0] > 0  # a live image's change is seen
    view = live[:, :]
    view.flags.writeable = False  # read-only, but its base can change under it
    live[1, 1] = 255
    assert to_grey(view)[1, 1] > 0 and to_grey(view) is not to_grey(view)
