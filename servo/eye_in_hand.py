"""Eye-in-hand features of one camera: image points and lines with their interaction matrices.

Written as ViSP (vpFeaturePoint, vpFeatureLine) and Corke's toolbox write them: in normalised image
coordinates, for the camera's own twist (v, omega) in the camera frame (OpenCV axes), so that
ds/dt = L (v, omega). Depth comes from a model or from the fingertip rangefinders, which look along
the approach axis as the palm cameras do (for the ORU approach).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class ImagePoint:
    """s = (x, y) = (X/Z, Y/Z) of a point at depth Z."""

    x: float
    y: float
    Z: float

    @property
    def s(self) -> np.ndarray:
        return np.array([self.x, self.y])

    def interaction(self) -> np.ndarray:
        x, y, Z = self.x, self.y, self.Z
        if Z <= 0:
            raise ValueError(f"a point needs a positive depth to servo on, got {Z}")
        return np.array(
            [
                [-1 / Z, 0.0, x / Z, x * y, -(1 + x * x), y],
                [0.0, -1 / Z, y / Z, 1 + y * y, -x * y, -x],
            ]
        )


@dataclass(frozen=True)
class ImageLine:
    """s = (rho, theta): x cos(theta) + y sin(theta) = rho, the line lying in the plane
    A X + B Y + C Z + D = 0 (camera frame; D != 0, i.e. the plane misses the optical centre)."""

    rho: float
    theta: float
    plane: tuple[float, float, float, float]

    @property
    def s(self) -> np.ndarray:
        return np.array([self.rho, self.theta])

    def interaction(self) -> np.ndarray:
        A, B, C, D = self.plane
        if abs(D) < 1e-12:
            raise ValueError("the line's plane passes through the optical centre: its depth is undefined")
        rho, th = self.rho, self.theta
        c, s = np.cos(th), np.sin(th)
        # ViSP's lambdas: lam_rho is -1/Z at the line's point nearest the principal point
        lam_rho = (A * rho * c + B * rho * s + C) / D
        lam_th = (A * s - B * c) / D
        return np.array(
            [
                [lam_rho * c, lam_rho * s, -lam_rho * rho, (1 + rho * rho) * s, -(1 + rho * rho) * c, 0.0],
                [lam_th * c, lam_th * s, -lam_th * rho, -rho * c, -rho * s, -1.0],
            ]
        )


def line_from_points(p1: np.ndarray, p2: np.ndarray) -> tuple[float, float]:
    """(rho, theta) of the normalised image line through two normalised image points."""
    d = p2 - p1
    n = np.array([-d[1], d[0]]) / np.linalg.norm(d)
    rho = float(n @ p1)
    if rho < 0:
        n, rho = -n, -rho
    return rho, float(np.arctan2(n[1], n[0]))


def depth_from_rangefinders(ranges: dict[str, float], max_range_m: float = 0.5) -> float | None:
    """Depth along the approach axis from the fingertip rangefinders (None when none sees anything)."""
    seen = [r for r in ranges.values() if 0 < r < max_range_m]
    return float(np.median(seen)) if seen else None


def camera_to_frame_twist(R_c: np.ndarray, c: np.ndarray, p: np.ndarray) -> np.ndarray:
    """M with u_camera = M u_frame: a frame's world-aligned twist (velocity of its point p, angular
    velocity) as the twist of a camera at c with rotation R_c rigidly attached to it."""
    r = c - p
    M = np.zeros((6, 6))
    M[:3, :3] = R_c.T
    M[:3, 3:] = -R_c.T @ pin.skew(r)
    M[3:, 3:] = R_c.T
    return M
