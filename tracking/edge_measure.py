"""The edge measurement: every row of every window convolved with a derivative mask across the edge,
its peak located to sub-pixel precision, and a robust line through the rows (``EdgeSegment`` in
``tracking.edges`` tracks with it).

It is one compiled loop over all the windows of one geometry (``measure_samples``), the windows of both
images of a stereo pair included: in Python, or in numpy calls of 20 rows, per-call overhead rather than
arithmetic would be the cost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from tracking.window import FAST_MATH, Window, sample_windows


@dataclass(frozen=True)
class EdgeGeometry:
    length: int = 20  # rows along the edge
    search: int = 10  # +- px across the edge
    mask: int = 7  # derivative mask width across the edge, px (odd)

    def __post_init__(self) -> None:
        if self.mask < 3 or self.mask % 2 == 0:
            raise ValueError(f"mask width must be an odd number >= 3, got {self.mask}")
        if self.length < 4 or self.search < 2:
            raise ValueError("an edge window needs at least 4 rows and a search of at least 2 px")

    @property
    def sigma(self) -> float:
        return self.mask / 6.0

    def window(self, point: np.ndarray, direction_angle: float) -> Window:
        # The window's x axis is the edge normal, its y axis runs along the edge.
        return Window(np.asarray(point, float), direction_angle - np.pi / 2, 2 * self.search + self.mask, self.length)

    def kernel(self) -> np.ndarray:
        """The derivative mask across the edge, (mask,): a derivative of a Gaussian."""
        h = self.mask // 2
        k = np.arange(-h, h + 1, dtype=float)
        kernel = k * np.exp(-0.5 * (k / self.sigma) ** 2)
        return kernel / kernel[k > 0].sum()  # a unit dark-to-bright step gives a peak response of 1


@dataclass(frozen=True)
class EdgeMeasurement:
    """Vectorised result of measuring n windows: line x = offset + slope * y in window coordinates."""

    offset: np.ndarray  # (n,) px
    slope: np.ndarray  # (n,)
    contrast: np.ndarray  # (n,) grey levels across the edge (signed: + is dark to bright along x)
    inliers: np.ndarray  # (n,) fraction of rows kept
    residual: np.ndarray  # (n,) RMS row residual, px
    at_border: np.ndarray  # (n,) fraction of inlier rows whose peak sits at the end of the search
    along: np.ndarray  # (n,) mean place of the rows kept along the edge, px from the window's centre row
    response: np.ndarray  # (n, rows, offsets) signed mask response


_KERNELS: dict[EdgeGeometry, np.ndarray] = {}


def measure_edges(
    grey: np.ndarray, geometry: EdgeGeometry, windows: list[Window], polarity: np.ndarray
) -> EdgeMeasurement:
    """Locate the edge in each window; polarity +1/-1 keeps that sign, 0 takes the stronger one."""
    return measure_samples(sample_windows(grey, windows), geometry, polarity)


def measure_samples(samples: np.ndarray, geometry: EdgeGeometry, polarity: np.ndarray) -> EdgeMeasurement:
    """``measure_edges`` on windows already sampled, (n, rows, columns): windows from several images
    are measured together."""
    kernel = _KERNELS.get(geometry)
    if kernel is None:
        kernel = _KERNELS[geometry] = geometry.kernel()
    n, L = len(samples), geometry.length
    out = np.empty((7, n))
    response = np.empty((n, L, 2 * geometry.search + 1), np.float32)
    _measure(
        np.ascontiguousarray(samples, np.float32),
        kernel,
        geometry.search,
        np.asarray(polarity, np.float64),
        out,
        response,
    )
    return EdgeMeasurement(*out, response)


@numba.njit(cache=True, nogil=True, fastmath=FAST_MATH)
def _row_peak(row, kernel, N, pol, response_row):
    """One row: the mask's response at each offset (into ``response_row``), the offset of its peak of
    the polarity kept, and the peak's sub-pixel position across the row (window coordinates)."""
    mask = kernel.shape[0]
    h = mask // 2
    best, k = -1e300, 0
    for o in range(2 * N + 1):
        acc = 0.0
        for t in range(mask):
            acc += row[o + t] * kernel[t]
        response_row[o] = acc
        score = abs(acc) if pol == 0 else acc * pol
        if score > best:
            best, k = score, o
    p = response_row[k]
    sign = 1.0 if p > 0 else (-1.0 if p < 0 else 0.0)
    moment, weight = 0.0, 0.0
    for t in range(2 * h):
        d = sign * (row[k + t + 1] - row[k + t])
        if d > 0:
            moment += t * d
            weight += d
    return k + moment / max(weight, 1e-9) + 0.5 - (N + h), k


@numba.njit(cache=True, nogil=True, fastmath=FAST_MATH)
def _robust_line(x, keep, r2, y0, eps):
    """The line x = a + b (y - y0) through the rows kept, three times over without the rows farther
    from it than 2.5 RMS (at least 0.2 px); ``keep`` and ``r2`` (squared residuals) left as at the end."""
    L = x.shape[0]
    a, b = 0.0, 0.0
    for _ in range(3):
        s0, s1, s2, sx, sxy = 0.0, 0.0, 0.0, 0.0, 0.0
        for r in range(L):
            if keep[r]:
                y = r - y0
                s0 += 1.0
                s1 += y
                s2 += y * y
                sx += x[r]
                sxy += x[r] * y
        sw = max(s0, 1.0)
        b = (sxy - s1 * sx / sw) / max(s2 - s1 * s1 / sw, eps)
        a = (sx - b * s1) / sw
        ss = 0.0
        for r in range(L):
            e = x[r] - a - b * (r - y0)
            r2[r] = e * e
            if keep[r]:
                ss += e * e
        limit = max(6.25 * ss / sw, 0.04)  # |r| < max(2.5 rms, 0.2 px)
        for r in range(L):
            keep[r] = keep[r] and r2[r] < limit
    return a, b


@numba.njit(cache=True, nogil=True, fastmath=FAST_MATH)
def _measure(samples, kernel, N, polarity, out, response):
    """Every window, row by row: the mask's response at each offset, its peak (of the polarity
    kept), the peak's sub-pixel position; then a robust line x = a + b y through the rows.

    Sub-pixel: the centroid of the image derivative across the mask's span around the peak. For a
    step blurred by any symmetric spread, area sampling included, that centroid is the edge itself
    (the mask response's own shape is not Gaussian enough for a peak fit to be that exact). The
    derivative between samples j and j+1 sits at x = j + 0.5 - (N + h).

    The line: rows with weak peaks go first (a broken edge), then, three times over, rows farther
    from the fit than 2.5 RMS (at least 0.2 px). ``out`` rows: offset, slope, contrast (signed,
    over the rows kept), fraction of rows kept, their RMS residual, the fraction of them whose
    peak sits at the end of the search, and their mean place along the edge.
    """
    n, L, _ = samples.shape
    x = np.empty(L)
    strength = np.empty(L)
    peak = np.empty(L)
    border = np.empty(L, np.bool_)
    keep = np.empty(L, np.bool_)
    r2 = np.empty(L)
    y0 = (L - 1) / 2
    syy = 0.0
    for r in range(L):
        syy += (r - y0) ** 2
    eps = 1e-9 * syy
    for i in range(n):
        total_strength = 0.0
        for r in range(L):
            x[r], k = _row_peak(samples[i, r], kernel, N, polarity[i], response[i, r])
            peak[r] = response[i, r, k]
            strength[r] = abs(peak[r])
            total_strength += strength[r]
            border[r] = k == 0 or k == 2 * N
        for r in range(L):
            keep[r] = strength[r] > 0.35 * total_strength / L
        a, b = _robust_line(x, keep, r2, y0, eps)
        nk, ss, contrast, at_border, along = 0, 0.0, 0.0, 0, 0.0
        for r in range(L):
            if keep[r]:
                nk += 1
                ss += r2[r]
                contrast += peak[r]
                at_border += border[r]
                along += r - y0
        d = max(nk, 1)
        out[0, i] = a
        out[1, i] = b
        out[2, i] = contrast / d
        out[3, i] = nk / L
        out[4, i] = math.sqrt(ss / d)
        out[5, i] = at_border / d
        out[6, i] = along / d
