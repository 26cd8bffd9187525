"""Windows: image regions given by position, orientation, height and width (the paper's section 2.3).

A basic feature owns a window and keeps it in a fixed relation to the feature it tracks. Window
coordinates (x, y) have their origin at the window's centre; x runs along ``axes()[0]`` and y along
``axes()[1]``. Samples are bilinear, so a window at a fractional position or any angle is sampled
with sub-pixel accuracy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np


def to_grey(image: np.ndarray) -> np.ndarray:
    """Grey levels as float32, from a grey or an RGB image."""
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    return image.astype(np.float32, copy=False)


@dataclass(frozen=True)
class Window:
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
        c, s = abs(math.cos(self.angle)), abs(math.sin(self.angle))
        hx, hy = (self.width - 1) / 2, (self.height - 1) / 2
        bu, bv = c * hx + s * hy, s * hx + c * hy  # half sizes of the bounding box
        u, v = float(self.centre[0]), float(self.centre[1])
        h, w = shape[:2]
        return u - bu >= margin and v - bv >= margin and u + bu <= w - 1 - margin and v + bv <= h - 1 - margin

    def sample(self, grey: np.ndarray) -> np.ndarray:
        """The window's image (height, width), float32."""
        return sample_windows(grey, [self])[0]


def window_maps(windows: list[Window]) -> tuple[np.ndarray, np.ndarray]:
    """Image coordinates of every sample of several windows of one size: two (n * height, width)
    float32 maps, the windows one below the other."""
    w0 = windows[0]
    x, y = (v.astype(np.float32) for v in w0.coordinates())
    geo = np.array([(w.centre[0], w.centre[1], w.angle) for w in windows])
    c, s = np.cos(geo[:, 2]).astype(np.float32), np.sin(geo[:, 2]).astype(np.float32)
    u0, v0 = geo[:, 0].astype(np.float32), geo[:, 1].astype(np.float32)
    # image = centre + x * (cos, sin) + y * (-sin, cos), built as two contiguous float32 maps (a
    # two-channel map makes remap convert it on every call: twice as slow here)
    xs, ys = x[None, None, :], y[None, :, None]
    mu = u0[:, None, None] + xs * c[:, None, None] - ys * s[:, None, None]
    mv = v0[:, None, None] + xs * s[:, None, None] + ys * c[:, None, None]
    shape = (len(windows) * w0.height, w0.width)
    return mu.reshape(shape), mv.reshape(shape)


def remap_into(grey: np.ndarray, mu: np.ndarray, mv: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Bilinear samples of the image at the maps' coordinates (into ``out``, rows of a larger array)."""
    return cv2.remap(grey, mu, mv, cv2.INTER_LINEAR, dst=out, borderMode=cv2.BORDER_REPLICATE)


def sample_windows(grey: np.ndarray, windows: list[Window]) -> np.ndarray:
    """Samples of several windows of one size in a single remap call: (n, height, width)."""
    w0 = windows[0]
    return remap_into(grey, *window_maps(windows)).reshape(len(windows), w0.height, w0.width)
