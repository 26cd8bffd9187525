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


def texture(size: tuple[int, int] = (160, 120), warp: np.ndarray | None = None, seed: int = 0) -> np.ndarray:
    """A smooth random texture, float32, exactly sampled under an affine warp (image -> texture coords).

    Sums of sinusoids (wavelengths 8 to 40 px), so a shifted, rotated or scaled copy is exact to the
    last bit rather than interpolated.
    """
    rng = np.random.default_rng(seed)
    w, h = size
    v, u = np.mgrid[0:h, 0:w].astype(float)
    if warp is not None:
        u, v = (warp[0, 0] * u + warp[0, 1] * v + warp[0, 2], warp[1, 0] * u + warp[1, 1] * v + warp[1, 2])
    img = np.full(u.shape, 128.0)
    for _ in range(24):
        k = 2 * np.pi / rng.uniform(8, 40)
        a = rng.uniform(0, 2 * np.pi)
        img += rng.uniform(6, 14) * np.sin(k * (np.cos(a) * u + np.sin(a) * v) + rng.uniform(0, 2 * np.pi))
    return img.astype(np.float32)
