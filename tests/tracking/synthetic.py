"""Synthetic images with exactly known geometry, antialiased by area sampling.

Each pixel is the mean of a 16 x 16 grid of point samples over its square (centre on the integer
pixel coordinate, as the pinhole convention wants), so an edge's sub-pixel position is exact to
about 1/16 px / sqrt(16) -- far below the accuracies the trackers are held to.
"""

from __future__ import annotations

import numpy as np

_SUB = 16


def _samples(size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    w, h = size
    o = (np.arange(_SUB) + 0.5) / _SUB - 0.5
    u = (np.arange(w)[:, None] + o[None, :]).ravel()
    v = (np.arange(h)[:, None] + o[None, :]).ravel()
    return np.meshgrid(u, v)


def convex_image(
    regions: list[list[tuple[np.ndarray, float]]],
    size: tuple[int, int] = (160, 120),
    values: list[float] | None = None,
    background: float = 60.0,
) -> np.ndarray:
    """uint8 grey image; each region is the intersection of half-planes (point, angle): the bright
    side of a directed line is its left in the image (v down), i.e. n = (sin a, -cos a)."""
    U, V = _samples(size)
    img = np.full(U.shape, background, float)
    for i, halfplanes in enumerate(regions):
        inside = np.ones(U.shape, bool)
        for p, a in halfplanes:
            inside &= (U - p[0]) * np.sin(a) - (V - p[1]) * np.cos(a) > 0
        img[inside] = 200.0 if values is None else values[i]
    w, h = size
    img = img.reshape(h, _SUB, w, _SUB).mean(axis=(1, 3))
    return np.round(img).astype(np.uint8)


def half_plane(point: np.ndarray, angle: float, size: tuple[int, int] = (160, 120), **kw) -> np.ndarray:
    return convex_image([[(np.asarray(point, float), angle)]], size, **kw)
