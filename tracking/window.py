"""Windows: image regions given by position, orientation, height and width (the paper's section 2.3).

A basic feature owns a window and keeps it in a fixed relation to the feature it tracks. Window
coordinates (x, y) have their origin at the window's centre; x runs along ``axes()[0]`` and y along
``axes()[1]``. Samples are bilinear, so a window at a fractional position or any angle is sampled
with sub-pixel accuracy.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from typing import NamedTuple

import cv2
import numba
import numpy as np


def to_grey(image: np.ndarray) -> np.ndarray:
    """Grey levels as float32, from a grey or an RGB image. A held image (``held``) is converted once:
    a pick snaps and matches on the same two images through a few hundred windows."""
    if image.ndim == 3:
        if _is_held(image):
            with _GREY_LOCK:
                hit = _GREY.get(id(image))
                if hit is not None and hit[0] is image:
                    _GREY.move_to_end(id(image))
                    return hit[1]
            grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)
            grey.flags.writeable = False
            with _GREY_LOCK:
                _GREY[id(image)] = (image, grey)  # the image kept with it: its id is not reused meanwhile
                while len(_GREY) > _GREY_KEPT:
                    _GREY.popitem(last=False)
            return grey
        image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    return image.astype(np.float32, copy=False)


def held(image: np.ndarray) -> np.ndarray:
    """``image`` as a held image: read-only and owning its pixels (a copy where it is not), so that
    nothing changes it while its grey levels are kept."""
    if _is_held(image):
        return image
    image = np.array(image, copy=True)
    image.flags.writeable = False
    return image


def _is_held(image: np.ndarray) -> bool:
    # its own pixels, read-only: a view or a buffer's array (a renderer's, reused) could change under it
    return image.base is None and not image.flags.writeable


_GREY: OrderedDict[int, tuple[np.ndarray, np.ndarray]] = OrderedDict()
_GREY_KEPT = 8  # the held pairs of a session and of a preview's model, with room
_GREY_LOCK = threading.Lock()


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

    def moved(self, centre: np.ndarray | None = None, angle: float | None = None) -> Window:
        return Window(
            self.centre if centre is None else np.asarray(centre, float),
            self.angle if angle is None else float(angle),
            self.width,
            self.height,
        )

    def bounds(self) -> np.ndarray:
        """(u0, v0, u1, v1): the image box its samples are read from, their bilinear neighbours included."""
        bu, bv = half_box(self.angle, self.width, self.height)
        u, v = float(self.centre[0]), float(self.centre[1])
        return np.array([u - bu - 1.0, v - bv - 1.0, u + bu + 1.0, v + bv + 1.0])

    def inside(self, shape: tuple[int, ...], margin: float = 0.0) -> bool:
        """True when every sample lies within the image (pixel centres 0..W-1, 0..H-1)."""
        h, w = shape[:2]
        return bool(inside_image(self.centre[0], self.centre[1], self.angle, self.width, self.height, w, h, margin))

    def sample(self, grey: np.ndarray) -> np.ndarray:
        """The window's image (height, width), float32."""
        return sample_windows(grey, [self])[0]


def half_box(angle, width: int, height: int):
    """Half the width and height of the image box around windows' sample centres at these angles."""
    c, s = np.abs(np.cos(angle)), np.abs(np.sin(angle))
    hx, hy = (width - 1) / 2, (height - 1) / 2
    return c * hx + s * hy, s * hx + c * hy


def inside_image(u, v, angle, width: int, height: int, image_w, image_h, margin: float = 0.0):
    """Whether windows centred at (u, v) at these angles lie wholly within images of these sizes:
    floats or arrays alike (a tracker checks all its windows at once)."""
    bu, bv = half_box(angle, width, height)
    return (u - bu >= margin) & (v - bv >= margin) & (u + bu <= image_w - 1 - margin) & (v + bv <= image_h - 1 - margin)


def window_geometry(windows: list[Window]) -> np.ndarray:
    """(n, 3) centre u, centre v and angle of each window: what the sampler needs of them."""
    return np.array([(w.centre[0], w.centre[1], w.angle) for w in windows])


# Reassociation lets the compiler vectorise sums; NaN and infinity stay IEEE (a lost window's NaN
# must not become undefined behaviour).
FAST_MATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
_OFF = 4096.0  # shifts coordinates positive so that truncation is the floor


@numba.njit(cache=True, nogil=True, fastmath=FAST_MATH)
def sample_into(grey: np.ndarray, geometry: np.ndarray, out: np.ndarray) -> None:
    """Bilinear samples of windows of one size into ``out`` (n, height, width); pixels beyond the
    image repeat its border. Exact in the sample position (OpenCV's remap rounds it to 1/32 px)."""
    n, height, width = out.shape
    rows, cols = grey.shape
    for i in range(n):
        u0, v0, angle = geometry[i, 0], geometry[i, 1], geometry[i, 2]
        if not (math.isfinite(u0) and math.isfinite(v0) and math.isfinite(angle)):
            out[i] = np.nan  # a window nowhere samples nothing (and never indexes the image with NaN)
            continue
        c, s = math.cos(angle), math.sin(angle)
        for r in range(height):
            y = r - (height - 1) / 2
            # the row starts at x = -(width - 1) / 2 and steps (c, s) a sample
            ur = u0 - (width - 1) / 2 * c - y * s + _OFF
            vr = v0 - (width - 1) / 2 * s + y * c + _OFF
            for j in range(width):
                u, v = ur + j * c, vr + j * s
                iu, iv = int(u), int(v)
                a, b = u - iu, v - iv
                iu -= int(_OFF)
                iv -= int(_OFF)
                if 0 <= iu < cols - 1 and 0 <= iv < rows - 1:
                    g00, g01 = grey[iv, iu], grey[iv, iu + 1]
                    g10, g11 = grey[iv + 1, iu], grey[iv + 1, iu + 1]
                else:
                    x0, x1 = min(max(iu, 0), cols - 1), min(max(iu + 1, 0), cols - 1)
                    y0, y1 = min(max(iv, 0), rows - 1), min(max(iv + 1, 0), rows - 1)
                    g00, g01, g10, g11 = grey[y0, x0], grey[y0, x1], grey[y1, x0], grey[y1, x1]
                top = g00 + a * (g01 - g00)
                bottom = g10 + a * (g11 - g10)
                out[i, r, j] = top + b * (bottom - top)


def sample_windows(grey: np.ndarray, windows: list[Window]) -> np.ndarray:
    """Samples of several windows of one size in one compiled call: (n, height, width) float32."""
    w0 = windows[0]
    out = np.empty((len(windows), w0.height, w0.width), np.float32)
    sample_into(np.ascontiguousarray(grey, np.float32), window_geometry(windows), out)
    return out
