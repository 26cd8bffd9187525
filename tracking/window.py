"""Windows: image regions given by position, orientation, height and width (the paper's section 2.3).

A basic feature owns a window and keeps it in a fixed relation to the feature it tracks. Window
coordinates (x, y) have their origin at the window's centre; x runs along ``axes()[0]`` and y along
``axes()[1]``. Samples are bilinear, so a window at a fractional position or any angle is sampled
with sub-pixel accuracy.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np


def to_grey(image: np.ndarray) -> np.ndarray:
    """Grey levels as float32, from a grey or an RGB image."""
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    return image.astype(np.float32, copy=False)


class Window(NamedTuple):
    """An immutable value; a tuple because a tracker makes one for every feature in every frame."""

    centre: np.ndarray  # (2,) pixels, OpenCV convention
    angle: float  # radians: direction of the window's x axis in the image
    width: int  # samples along x
    height: int  # samples along y

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        c, s = np.cos(self.angle), np.sin(self.angle)
        return np.array([c, s]), np.array([-s, c])

    def coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        """Window coordinates of the sample centres along x (width,) and y (height,)."""
        return np.arange(self.width) - (self.width - 1) / 2, np.arange(self.height) - (self.height - 1) / 2

    def to_image(self, xy: np.ndarray) -> np.ndarray:
        ex, ey = self.axes()
        xy = np.asarray(xy, float)
        return self.centre + xy[..., :1] * ex + xy[..., 1:2] * ey

    def to_window(self, uv: np.ndarray) -> np.ndarray:
        ex, ey = self.axes()
        d = np.asarray(uv, float) - self.centre
        return np.stack([d @ ex, d @ ey], axis=-1)

    def moved(self, centre: np.ndarray | None = None, angle: float | None = None) -> Window:
        return Window(
            self.centre if centre is None else np.asarray(centre, float),
            self.angle if angle is None else float(angle),
            self.width,
            self.height,
        )

    def inside(self, shape: tuple[int, ...], margin: float = 0.0) -> bool:
        """True when every sample lies within the image (pixel centres 0..W-1, 0..H-1)."""
        h, w = shape[:2]
        return bool(inside_image(self.centre[0], self.centre[1], self.angle, self.width, self.height, w, h, margin))

    def sample(self, grey: np.ndarray) -> np.ndarray:
        """The window's image (height, width), float32."""
        return sample_windows(grey, [self])[0]


def inside_image(u, v, angle, width: int, height: int, image_w, image_h, margin: float = 0.0):
    """Whether windows centred at (u, v) at these angles lie wholly within images of these sizes:
    floats or arrays alike (a tracker checks all its windows at once)."""
    c, s = np.abs(np.cos(angle)), np.abs(np.sin(angle))
    hx, hy = (width - 1) / 2, (height - 1) / 2
    bu, bv = c * hx + s * hy, s * hx + c * hy  # half sizes of the bounding box
    return (u - bu >= margin) & (v - bv >= margin) & (u + bu <= image_w - 1 - margin) & (v + bv <= image_h - 1 - margin)


_BASES: dict[tuple[int, int], np.ndarray] = {}


def window_maps(windows: list[Window]) -> tuple[np.ndarray, np.ndarray]:
    """Image coordinates of every sample of several windows of one size: two (n * height, width)
    float32 maps, the windows one below the other."""
    w0 = windows[0]
    basis = _BASES.get((w0.width, w0.height))
    if basis is None:
        x, y = w0.coordinates()
        yy, xx = np.meshgrid(y, x, indexing="ij")
        basis = _BASES[w0.width, w0.height] = np.stack([np.ones(xx.size), xx.ravel(), yy.ravel()]).astype(np.float32)
    n = len(windows)
    # image = centre + x (cos, sin) + y (-sin, cos): affine in (1, x, y), so both maps of every
    # window are one matrix product, as two contiguous float32 maps (a two-channel map makes remap
    # convert it on every call: twice as slow here)
    geo = np.array([(w.centre[0], w.centre[1], w.angle) for w in windows])
    c, s = np.cos(geo[:, 2]), np.sin(geo[:, 2])
    coef = np.empty((2, n, 3), np.float32)
    coef[0, :, 0], coef[0, :, 1], coef[0, :, 2] = geo[:, 0], c, -s
    coef[1, :, 0], coef[1, :, 1], coef[1, :, 2] = geo[:, 1], s, c
    maps = (coef.reshape(2 * n, 3) @ basis).reshape(2, n * w0.height, w0.width)
    return maps[0], maps[1]


def remap_into(grey: np.ndarray, mu: np.ndarray, mv: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Bilinear samples of the image at the maps' coordinates (into ``out``, rows of a larger array)."""
    return cv2.remap(grey, mu, mv, cv2.INTER_LINEAR, dst=out, borderMode=cv2.BORDER_REPLICATE)


def sample_windows(grey: np.ndarray, windows: list[Window]) -> np.ndarray:
    """Samples of several windows of one size in a single remap call: (n, height, width)."""
    w0 = windows[0]
    return remap_into(grey, *window_maps(windows)).reshape(len(windows), w0.height, w0.width)
