"""SSD patterns: a grey-level template tracked by inverse-compositional Gauss-Newton (Baker & Matthews).

The warp maps template coordinates (centred on the pattern) to the image: translation, rotation and
scale (``similarity``, the default), ``translation`` alone, or a full ``affine``. Inverse
compositional puts the template's gradients and the Gauss-Newton Hessian in the set-up, so each
iteration is one warped sample of the image, one product and one small solve. For motion beyond a
few pixels a local pyramid (only the region around the pattern is reduced) finds the translation
coarse to fine before the full warp is refined at full resolution. The RMS residual is the quality;
a residual that will not come down is a loss, never a wrong lock.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from tracking.feature import Verdict
from tracking.window import to_grey

_WARPS = ("translation", "similarity", "affine")


def _jacobian(x: np.ndarray, y: np.ndarray, warp: str) -> np.ndarray:
    """dW/dp at the identity, (n, 2, k), for template points (x, y)."""
    one, zero = np.ones_like(x), np.zeros_like(x)
    if warp == "translation":
        cols = [[one, zero], [zero, one]]
    elif warp == "similarity":
        cols = [[one, zero], [zero, one], [x, y], [-y, x]]
    else:
        cols = [[one, zero], [zero, one], [x, zero], [zero, x], [y, zero], [zero, y]]
    return np.stack([np.stack(c, axis=-1) for c in cols], axis=-1)


def _warp_matrix(p: np.ndarray, warp: str) -> np.ndarray:
    """3 x 3 affine matrix of a parameter increment."""
    M = np.eye(3)
    M[:2, 2] = p[:2]
    if warp == "similarity":
        M[:2, :2] += [[p[2], -p[3]], [p[3], p[2]]]
    elif warp == "affine":
        M[:2, :2] += [[p[2], p[4]], [p[3], p[5]]]
    return M


@dataclass(frozen=True)
class SSDState:
    centre: np.ndarray  # (2,) image position of the template's centre
    matrix: np.ndarray  # (3, 3) template -> image
    residual: float  # RMS grey-level difference after convergence
    iterations: int
    lost: bool = False
    reason: str = ""

    @property
    def angle_deg(self) -> float:
        return float(np.degrees(np.arctan2(self.matrix[1, 0], self.matrix[0, 0])))

    @property
    def scale(self) -> float:
        return float(np.sqrt(abs(np.linalg.det(self.matrix[:2, :2]))))


class _Level:
    """The template at one resolution, with everything inverse compositional precomputes."""

    def __init__(self, template: np.ndarray, warp: str) -> None:
        n = template.shape[0]
        self.n = n
        self.template = template
        c = (n - 1) / 2
        ys, xs = np.mgrid[0:n, 0:n].astype(float)
        gx = cv2.Sobel(template, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE) / 8
        gy = cv2.Sobel(template, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE) / 8
        J = _jacobian((xs - c).ravel(), (ys - c).ravel(), warp)  # (n*n, 2, k)
        sd = gx.ravel()[:, None] * J[:, 0, :] + gy.ravel()[:, None] * J[:, 1, :]
        # The border rows of the Sobel are one-sided: leave them out of the fit.
        inner = np.zeros((n, n), bool)
        inner[1:-1, 1:-1] = True
        self.mask = inner.ravel()
        self.flat = template.ravel().astype(np.float32)
        self.sd = sd[self.mask]
        H = self.sd.T @ self.sd
        self.min_eig = float(np.linalg.eigvalsh(H[:2, :2]).min()) / self.mask.sum()
        # pinv: a flat patch is rejected, not a crash; zero weight on the border samples, so the
        # update needs no gather of the inner ones
        self.Hinv_sdT = np.zeros((H.shape[0], n * n), np.float32)
        self.Hinv_sdT[:, self.mask] = np.linalg.pinv(H) @ self.sd.T
        self.offset = np.array([[1, 0, -c], [0, 1, -c], [0, 0, 1]], float)  # pixel index -> template coords


class SSDPattern:
    """A template of ``size`` x ``size`` px (paper: 20 x 20) tracked with a parametric warp."""

    def __init__(
        self,
        size: int = 20,
        warp: str = "similarity",
        levels: int = 3,
        max_iterations: int = 15,
        min_texture: float = 4.0,
        max_residual: float = 20.0,
        eps_px: float = 0.01,
        name: str = "pattern",
    ) -> None:
        self.eps = eps_px  # stop when an update moves the pattern less than this
        if warp not in _WARPS:
            raise ValueError(f"warp must be one of {', '.join(_WARPS)}, got {warp!r}")
        self.size = size
        self.warp = warp
        self.levels = levels
        self.max_iterations = max_iterations
        self.min_texture = min_texture
        self.max_residual = max_residual
        self.name = name
        self._pyramid: list[_Level] = []
        self._full: _Level | None = None
        self.matrix = np.eye(3)
        self.state: SSDState | None = None

    def initialise(self, image: np.ndarray, centre: np.ndarray) -> Verdict:
        grey = to_grey(image)
        centre = np.asarray(centre, float)
        h = (self.size * 2 ** (self.levels - 1)) / 2 + 2
        if not (h <= centre[0] <= grey.shape[1] - 1 - h and h <= centre[1] <= grey.shape[0] - 1 - h):
            return Verdict.reject(f"{self.name}: too close to the image border to hold a {self.size} px pattern")
        full = _Level(cv2.getRectSubPix(grey, (self.size, self.size), (float(centre[0]), float(centre[1]))), self.warp)
        if full.min_eig < self.min_texture:
            return Verdict.reject(
                f"{self.name}: too little texture to lock onto (gradient strength {np.sqrt(full.min_eig):.1f} "
                f"grey levels/px in its weakest direction, needs {np.sqrt(self.min_texture):.1f})"
            )
        self._full = full
        self._pyramid = []
        for k in range(1, self.levels):
            s = 2**k
            region = cv2.getRectSubPix(grey, (self.size * s, self.size * s), (float(centre[0]), float(centre[1])))
            self._pyramid.append(
                _Level(cv2.resize(region, (self.size, self.size), interpolation=cv2.INTER_AREA), "translation")
            )
        self.matrix = np.eye(3)
        self.matrix[:2, 2] = centre
        self.state = SSDState(centre.copy(), self.matrix.copy(), 0.0, 0)
        return Verdict.accept()

    def _solve(
        self, grey: np.ndarray, level: _Level, M: np.ndarray, warp: str, iterations: int
    ) -> tuple[np.ndarray, float, int]:
        """Inverse-compositional iterations at one level; M maps template coords to ``grey``."""
        n = level.n
        M = M.copy()
        done = 0
        if warp == "translation" and M[0, 0] == 1.0 and M[1, 1] == 1.0 and M[0, 1] == 0.0 and M[1, 0] == 0.0:
            # The common case written out: a pure shift has an exact, trivially inverted increment.
            A = np.array([[1.0, 0.0, M[0, 2] - (n - 1) / 2], [0.0, 1.0, M[1, 2] - (n - 1) / 2]], np.float32)
            flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
            while done < iterations:
                done += 1
                e = cv2.warpAffine(grey, A, (n, n), flags=flags, borderMode=cv2.BORDER_REPLICATE).ravel() - level.flat
                dp = level.Hinv_sdT @ e
                A[:, 2] -= dp
                if dp[0] * dp[0] + dp[1] * dp[1] < self.eps**2:
                    break
            M[:2, 2] = A[:, 2] + (n - 1) / 2
            inner = e[level.mask]
            return M, float(np.sqrt(inner @ inner / len(inner))), done
        while done < iterations:
            done += 1
            A = M @ level.offset
            warped = cv2.warpAffine(
                grey, A[:2], (n, n), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE
            )
            e = warped.ravel() - level.flat
            dp = (level.Hinv_sdT @ e).astype(float)
            # M <- M W(dp)^-1, with the inverse of the small affine increment written out
            D = _warp_matrix(dp, warp)
            a, b, c, d = D[0, 0], D[0, 1], D[1, 0], D[1, 1]
            Ainv = np.array([[d, -b], [-c, a]]) / (a * d - b * c)
            M[:2, 2] -= M[:2, :2] @ (Ainv @ D[:2, 2])
            M[:2, :2] = M[:2, :2] @ Ainv
            if dp[0] * dp[0] + dp[1] * dp[1] < self.eps**2:
                break
        inner = e[level.mask]
        r = float(np.sqrt(inner @ inner / len(inner)))
        return M, r, done

    def footprint(self) -> np.ndarray | None:
        """(u0, v0, u1, v1): what its next track reads: the coarsest level's region around the pattern,
        or at one level the warped template, turned and scaled up to twice."""
        if self.state is None:
            return None
        h = self.size * 2 ** (self.levels - 1) if self.levels > 1 else 1.5 * self.size
        u, v = self.matrix[:2, 2]
        return np.array([u - h - 2, v - h - 2, u + h + 2, v + h + 2])

    def track(self, image: np.ndarray) -> SSDState:
        if self._full is None:
            raise RuntimeError(f"{self.name} is not initialised")
        if self.state.lost:
            return self.state
        grey = to_grey(image)
        M = self.matrix.copy()
        iterations = 0
        # Coarse to fine on translation: only the region around the pattern is reduced.
        for k in range(self.levels - 1, 0, -1):
            s = 2**k
            side = self.size * s * 2
            c = M[:2, 2]
            region = cv2.getRectSubPix(grey, (side, side), (float(c[0]), float(c[1])))
            small = cv2.resize(region, (side // s, side // s), interpolation=cv2.INTER_AREA)
            # the template at this level sits, unscaled by the warp, around the small region's centre
            Mk = np.eye(3)
            Mk[:2, 2] = (side // s - 1) / 2
            Mk, _, it = self._solve(small, self._pyramid[k - 1], Mk, "translation", 6)
            iterations += it
            M[:2, 2] = c + (Mk[:2, 2] - (side // s - 1) / 2) * s
        M, r, it = self._solve(grey, self._full, M, self.warp, self.max_iterations)
        iterations += it
        scale = np.sqrt(abs(np.linalg.det(M[:2, :2])))
        reason = ""
        if not np.all(np.isfinite(M)):
            reason = f"{self.name}: lost: the fit diverged"
        elif r > self.max_residual:
            reason = f"{self.name}: lost: the pattern no longer matches (residual {r:.0f} grey levels)"
        elif not 0.5 < scale < 2.0:
            reason = f"{self.name}: lost: the fitted scale {scale:.2f} is not credible"
        elif not (0 <= M[0, 2] <= grey.shape[1] - 1 and 0 <= M[1, 2] <= grey.shape[0] - 1):
            reason = f"{self.name}: lost: the pattern left the image"
        if reason:
            self.state = SSDState(self.state.centre, self.state.matrix, r, iterations, True, reason)
            return self.state
        self.matrix = M
        self.state = SSDState(M[:2, 2].copy(), M.copy(), r, iterations)
        return self.state
