"""Artificial targets: the workcell's ArUco markers, found with their identity and a sub-pixel centre.

OpenCV finds and decodes the markers; its corner refinement is not good enough for calibration-grade
centres (about 0.35 px median corner error on our renders), so each of the four sides of the black
square is re-measured as a contrast edge: the centroid of the gradient across the side, sampled along
it, fitted with a line. Adjacent sides meet at the corners and the diagonals meet at the centre, which
is the projection of the square's centre in any perspective view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numba
import numpy as np

from tracking.feature import Verdict
from tracking.network import cross3
from tracking.window import FAST_MATH

_DICTIONARY = cv2.aruco.DICT_4X4_50
_CELLS = 6  # marker side in cells: 4 data + 2 border
_PEAK_HALF_WIDTH_PX = 1.5
_SAME_SQUARE_PX = 1.5  # a detected square this close to a tracked marker's last corners is that marker


@dataclass(frozen=True)
class TargetDetection:
    target_id: int
    centre: np.ndarray  # (2,) pixels
    corners: np.ndarray  # (4, 2) pixels, in the marker's own order
    residual_px: float  # RMS distance of the edge samples from their fitted sides


def _line_through(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    return cross3((p[0], p[1], 1.0), (q[0], q[1], 1.0))


def _meet(l1: np.ndarray, l2: np.ndarray) -> np.ndarray | None:
    x = cross3(l1, l2)
    if abs(x[2]) < 1e-12 * np.linalg.norm(x):
        return None  # parallel: no finite meeting point
    return x[:2] / x[2]


class TargetDetector:
    """Finds every marker in a grey or RGB image."""

    def __init__(self, samples_per_side: int = 24, step_px: float = 0.2, max_residual_px: float = 0.3) -> None:
        # Sides that are not straight to this much mean a grazing or partial view: the centre of such a
        # quad was measured 2 px off (well-seen markers fit to 0.15 px or better).
        self.max_residual = max_residual_px
        dictionary = cv2.aruco.getPredefinedDictionary(_DICTIONARY)
        self._detectors = []
        # A marker seen obliquely yields two nested candidate squares (plate and black square) close
        # together, which the default spacing rule throws away; with the rule relaxed, near face-on
        # markers are lost instead. Both passes run and the better fit of each id is kept.
        for spacing in (None, 0.01):
            params = cv2.aruco.DetectorParameters()
            params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE
            if spacing is not None:
                params.minMarkerDistanceRate = spacing
            self._detectors.append(cv2.aruco.ArucoDetector(dictionary, params))
        self._n = samples_per_side
        self._step = step_px

    def detect(
        self, image: np.ndarray, only_id: int | None = None, prior: np.ndarray | None = None
    ) -> list[TargetDetection]:
        """Every marker in the image; or, with ``only_id``, that one marker. ``prior`` (its corners
        in the last frame) orders its candidates by nearness, and the first that fits is taken: a
        tracked marker is measured once, not once per nested candidate square."""
        grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
        g = grey.astype(np.float32)
        candidates = []
        for k, detector in enumerate(self._detectors):
            corners, ids, _ = detector.detectMarkers(grey)
            if ids is not None:
                candidates += [(c, t) for c, t in zip(corners, ids.ravel(), strict=True) if only_id in (None, t)]
            if prior is not None and k == 0:
                # A tracked marker found again where it was, by the first pass, needs no second: that
                # pass adds nested squares, which lie farther from the prior than this one.
                found = self._measure(g, candidates, prior)
                if found and found[0][1] < _SAME_SQUARE_PX:
                    return [found[0][0]]
        return [d for d, _ in self._measure(g, candidates, prior)]

    def _measure(
        self, g: np.ndarray, candidates: list[tuple[np.ndarray, int]], prior: np.ndarray | None
    ) -> list[tuple[TargetDetection, float]]:
        """The markers the candidate squares give, each with its square's distance from the prior."""
        if prior is not None:
            candidates = sorted(candidates, key=lambda c: float(np.abs(c[0].reshape(4, 2) - prior).max()))
        best: dict[int, tuple[TargetDetection, float]] = {}
        seen: list[tuple[int, np.ndarray]] = []
        for quad, tid in candidates:
            q0 = quad.reshape(4, 2).astype(float)
            # Both passes usually find the same square: measure it once.
            if any(t == tid and np.max(np.abs(q - q0)) < 1.0 for t, q in seen):
                continue
            seen.append((tid, q0))
            # Two passes: the first centres the search bands on the sides, the second measures. A
            # tracked marker's last sub-pixel corners, moved as the detected quad moved, centre them
            # well enough already.
            refined = None
            away = float(np.abs(q0 - prior).max()) if prior is not None else np.inf
            if away < 3.0:
                # judged against the moved prior too: OpenCV's own corners of an oblique marker can
                # be more than 2 px off, which threw away a marker that had moved 1.6 px
                anchor = prior + (q0 - prior).mean(axis=0)
                refined = self._refine(g, anchor, anchor)
            if refined is None:
                first = self._refine(g, q0, q0)
                refined = None if first is None else self._refine(g, first[1], q0)
            if refined is None:
                continue
            d = TargetDetection(int(tid), *refined)
            if d.residual_px > self.max_residual:
                continue
            # One id, one marker: of several candidates keep the one whose sides are straightest.
            if d.target_id not in best or d.residual_px < best[d.target_id][0].residual_px:
                best[d.target_id] = (d, away)
            if prior is not None:
                break  # the candidate nearest the prior fits: that is the tracked marker
        return list(best.values())

    def _refine(
        self, g: np.ndarray, quad: np.ndarray, detected: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, float] | None:
        side_px = np.mean(np.linalg.norm(quad - np.roll(quad, -1, axis=0), axis=1))
        # Search no farther than half a cell, so the data cells inside the border never answer.
        half = max(1.0, 0.45 * side_px / _CELLS)
        offsets = np.arange(-half, half + 1e-9, self._step)
        t = np.linspace(0.2, 0.8, self._n)
        # all four sides at once: one remap of 4 x n profiles across the sides
        ends = np.roll(quad, -1, axis=0)
        along = ends - quad
        d = along / np.linalg.norm(along, axis=1, keepdims=True)
        normal = np.stack([-d[:, 1], d[:, 0]], axis=1)  # (4, 2)
        base = quad[:, None, :] + t[None, :, None] * along[:, None, :]  # (4, n, 2)
        pts = base[:, :, None, :] + offsets[None, None, :, None] * normal[:, None, None, :]  # (4, n, m, 2)
        m = len(offsets)
        prof = cv2.remap(
            g,
            pts[..., 0].reshape(-1, m).astype(np.float32),
            pts[..., 1].reshape(-1, m).astype(np.float32),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )
        # The edge is the centroid of the gradient within 1.5 px of its peak. A parabola through the
        # three samples at the peak is biased by the flat top that linear interpolation gives the
        # gradient (median 0.05 px, worst 0.29 px on our renders against 0.007 and 0.08 px); a wider
        # window reaches the next cell's edge on small markers.
        s = _gradient_centroids(prof, offsets[0] + 0.5 * self._step, self._step, _PEAK_HALF_WIDTH_PX).reshape(4, -1)
        edge = base + s[..., None] * normal[:, None, :]
        fit = _fit_lines(edge)
        if fit is None:
            return None
        sides, residuals = fit
        meets = [_meet(sides[i - 1], sides[i]) for i in range(4)]
        if any(m is None for m in meets):
            return None
        # The refined corner i sits between sides i-1 and i: the same order as OpenCV's quad.
        corners = np.array(meets)
        centre = _meet(_line_through(corners[0], corners[2]), _line_through(corners[1], corners[3]))
        if centre is None or np.max(np.linalg.norm(corners - detected, axis=1)) > 2.0:
            return None  # the refinement wandered off: keep no answer rather than a wrong one
        return centre, corners, float(np.sqrt(np.mean(np.square(residuals))))


@numba.njit(cache=True, nogil=True, fastmath=FAST_MATH)
def _gradient_centroids(prof: np.ndarray, first: float, step: float, half_width: float) -> np.ndarray:
    """Per profile: the centroid of |gradient| within ``half_width`` of its peak, as an offset
    (the gradient between samples j and j + 1 sits at ``first + j * step``)."""
    n, m = prof.shape
    out = np.empty(n)
    for i in range(n):
        k, best = 0, -1.0
        for j in range(m - 1):
            g = abs(prof[i, j + 1] - prof[i, j])
            if g > best:
                k, best = j, g
        reach = int((half_width + 1e-9) / step)
        moment, weight = 0.0, 0.0
        for j in range(max(k - reach, 0), min(k + reach, m - 2) + 1):
            g = abs(prof[i, j + 1] - prof[i, j])
            moment += g * (first + j * step)
            weight += g
        out[i] = moment / max(weight, 1e-9)
    return out


def _fit_lines(pts: np.ndarray, iterations: int = 2) -> tuple[np.ndarray, np.ndarray] | None:
    """Total-least-squares lines through S sets of points (S, n, 2), each dropping the points far
    from its median residual; (S, 3) lines and their RMS residuals, or None if a set runs short."""
    lines, rms = np.empty((len(pts), 3)), np.empty(len(pts))
    if not _fit_lines_into(np.ascontiguousarray(pts, np.float64), iterations, lines, rms):
        return None
    return lines, rms


@numba.njit(cache=True, nogil=True)
def _fit_lines_into(pts: np.ndarray, iterations: int, lines: np.ndarray, rms: np.ndarray) -> bool:
    S, n, _ = pts.shape
    keep = np.empty(n, np.bool_)
    r = np.empty(n)
    for s in range(S):
        keep[:] = True
        nx, ny, cx, cy = 0.0, 0.0, 0.0, 0.0
        for _ in range(iterations + 1):
            count = 0
            cx, cy = 0.0, 0.0
            for i in range(n):
                if keep[i]:
                    count += 1
                    cx += pts[s, i, 0]
                    cy += pts[s, i, 1]
            if count < 4:
                return False
            cx /= count
            cy /= count
            sxx, sxy, syy = 0.0, 0.0, 0.0
            for i in range(n):
                if keep[i]:
                    dx, dy = pts[s, i, 0] - cx, pts[s, i, 1] - cy
                    sxx += dx * dx
                    sxy += dx * dy
                    syy += dy * dy
            # the direction of least spread: the eigenvector of the smaller eigenvalue, in closed form
            lam = 0.5 * (sxx + syy) - math.sqrt(0.25 * (sxx - syy) ** 2 + sxy * sxy)
            if abs(sxx - lam) >= abs(syy - lam):
                nx, ny = -sxy, sxx - lam
            else:
                nx, ny = syy - lam, -sxy
            norm = math.hypot(nx, ny)
            if norm == 0.0:  # no spread across any direction: the points coincide
                return False
            nx /= norm
            ny /= norm
            kept = np.empty(count)
            c = 0
            for i in range(n):
                r[i] = (pts[s, i, 0] - cx) * nx + (pts[s, i, 1] - cy) * ny
                if keep[i]:
                    kept[c] = abs(r[i])
                    c += 1
            limit = 3.0 * 1.4826 * (np.median(kept) + 1e-6) + 0.05
            for i in range(n):
                keep[i] = abs(r[i]) < limit
        ss, count = 0.0, 0
        for i in range(n):
            if keep[i]:
                ss += r[i] * r[i]
                count += 1
        lines[s, 0], lines[s, 1], lines[s, 2] = nx, ny, -(nx * cx + ny * cy)
        rms[s] = math.sqrt(ss / max(count, 1))
    return True


@dataclass(frozen=True)
class TargetState:
    target_id: int
    centre: np.ndarray
    corners: np.ndarray
    residual_px: float
    lost: bool = False
    reason: str = ""


class Target:
    """One marker as a tracked basic feature: picked by a click, re-detected each frame near where it was.

    Only a window around the last position is searched (the marker's extent plus ``search_px``), so
    tracking costs a fraction of a full-image detection and a marker elsewhere never answers.
    """

    def __init__(self, detector: TargetDetector | None = None, search_px: float = 30.0, name: str = "target") -> None:
        self.detector = detector or TargetDetector()
        self.search = search_px
        self.name = name
        self.state: TargetState | None = None

    def initialise(self, image: np.ndarray, click: np.ndarray, radius_px: float = 12.0) -> Verdict:
        found = self.detector.detect(image)
        click = np.asarray(click, float)
        near = [d for d in found if np.linalg.norm(d.centre - click) <= radius_px]
        if not near:
            return Verdict.reject(f"{self.name}: no target within {radius_px:.0f} px of the click")
        self.start(min(near, key=lambda d: np.linalg.norm(d.centre - click)))
        return Verdict.accept()

    def start(self, d: TargetDetection) -> None:
        """Track from a detection already made (a whole-image search shared by several targets)."""
        self.name = f"target {d.target_id}"
        self.state = TargetState(d.target_id, d.centre, d.corners, d.residual_px)

    def footprint(self) -> np.ndarray | None:
        """(u0, v0, u1, v1): the window its next track searches, the marker's extent and the search."""
        if self.state is None:
            return None
        c = self.state.corners
        return np.r_[np.floor(c.min(0) - self.search), np.ceil(c.max(0) + self.search)]

    def track(self, image: np.ndarray) -> TargetState:
        if self.state is None:
            raise RuntimeError(f"{self.name} is not initialised")
        if self.state.lost:
            return self.state
        want_lo = np.floor(self.state.corners.min(0) - self.search).astype(int)
        want_hi = np.ceil(self.state.corners.max(0) + self.search).astype(int)
        h, w = image.shape[:2]
        lo = np.maximum(want_lo, 0)
        hi = np.minimum(want_hi, [w - 1, h - 1])
        crop = image[lo[1] : hi[1] + 1, lo[0] : hi[0] + 1]
        # Where the window runs off the image, give it back its margin (edge pixels repeated): the
        # marker detector misses a marker that sits this close to its image's border, though the
        # same marker is found in the whole frame.
        before, after = lo - want_lo, want_hi - hi
        if np.any(before > 0) or np.any(after > 0):
            crop = cv2.copyMakeBorder(
                crop, int(before[1]), int(after[1]), int(before[0]), int(after[0]), cv2.BORDER_REPLICATE
            )
            lo = want_lo
        match = self.detector.detect(crop, only_id=self.state.target_id, prior=self.state.corners - lo)
        if not match:
            self.state = TargetState(
                self.state.target_id,
                self.state.centre,
                self.state.corners,
                self.state.residual_px,
                True,
                f"{self.name}: lost: not found within {self.search:.0f} px of where it was",
            )
            return self.state
        d = match[0]
        self.state = TargetState(d.target_id, d.centre + lo, d.corners + lo, d.residual_px)
        return self.state
