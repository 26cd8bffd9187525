"""The pinhole camera of the paper's section 2.1, in pixels.

Conventions (DESIGN.md): OpenCV camera frame (+z forward, +x right, +y down), pixel centres on
integers. ``R`` holds the camera axes in world coordinates (world-from-camera), so the paper's
Sigma, which takes world vectors into the camera frame, is ``R.T``; ``c`` is the optical centre.

Lines are homogeneous 3-vectors scaled so that (a, b) has unit norm: ``p . l`` is then the signed
distance in pixels from pixel p to the line.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tracking.network import normalise_line


@dataclass(frozen=True)
class Intrinsics:
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_fovy(cls, fovy_deg: float, width: int, height: int) -> Intrinsics:
        """A MuJoCo camera's intrinsics: f = (H/2) / tan(fovy/2), principal point at the image centre."""
        f = 0.5 * height / np.tan(0.5 * np.radians(fovy_deg))
        return cls(f, f, width / 2 - 0.5, height / 2 - 0.5, width, height)


def look_at(centre: np.ndarray, target: np.ndarray, up: tuple[float, float, float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """World-from-camera rotation (OpenCV axes) of a camera at ``centre`` looking at ``target``."""
    z = np.asarray(target, float) - np.asarray(centre, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


@dataclass(frozen=True)
class PinholeCamera:
    intrinsics: Intrinsics
    R: np.ndarray  # world-from-camera rotation: columns are the camera's x, y, z axes in the world
    c: np.ndarray  # optical centre in the world

    @property
    def K(self) -> np.ndarray:
        return self.intrinsics.K

    @property
    def Sigma(self) -> np.ndarray:
        """The paper's Sigma_i: rotates world vectors into the camera frame."""
        return self.R.T

    @property
    def width(self) -> int:
        return self.intrinsics.width

    @property
    def height(self) -> int:
        return self.intrinsics.height

    @property
    def projection_matrix(self) -> np.ndarray:
        """3 x 4 matrix K [Sigma | -Sigma c]."""
        S = self.Sigma
        return self.K @ np.hstack([S, (-S @ self.c)[:, None]])

    def to_camera(self, P: np.ndarray) -> np.ndarray:
        """World points (..., 3) into the camera frame: P' = Sigma (P - c)."""
        return (np.asarray(P, dtype=float) - self.c) @ self.R

    def project_h(self, P: np.ndarray) -> np.ndarray:
        """Eq. (2) in pixels: homogeneous image points (u, v, 1) of world points (..., 3)."""
        Pc = self.to_camera(P)
        p = Pc / Pc[..., 2:3]
        return p @ self.K.T

    def project(self, P: np.ndarray) -> np.ndarray:
        """Pixel coordinates (..., 2) of world points (..., 3)."""
        return self.project_h(P)[..., :2]

    def depth(self, P: np.ndarray) -> np.ndarray:
        """Distance of world points along the optical axis (negative: behind the camera)."""
        return self.to_camera(P)[..., 2]

    def project_line(self, Ld: np.ndarray, Lv: np.ndarray) -> np.ndarray:
        """Eq. (3) in pixels: the normalised homogeneous image line of the 3-D line (Ld, Lv).

        In normalised coordinates l = Sigma (Lv x (Ld - c)); a line maps by the inverse transpose of
        the point map, so in pixels it is K^-T l.
        """
        l_norm = (np.cross(np.asarray(Lv, float), np.asarray(Ld, float) - self.c)) @ self.R
        l_pix = np.linalg.solve(self.K.T, l_norm.T).T
        return normalise_line(l_pix)

    def backproject(self, uv: np.ndarray) -> np.ndarray:
        """Unit ray directions in the world (..., 3) through pixels (..., 2); rays start at c."""
        uv = np.asarray(uv, dtype=float)
        h = np.concatenate([uv, np.ones((*uv.shape[:-1], 1))], axis=-1)
        d_cam = np.linalg.solve(self.K, h.reshape(-1, 3).T).T.reshape(h.shape)
        d = d_cam @ self.R.T
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def in_image(self, uv: np.ndarray, margin: float = 0.0) -> np.ndarray:
        uv = np.asarray(uv, dtype=float)
        return (
            (uv[..., 0] >= -0.5 + margin)
            & (uv[..., 0] <= self.width - 0.5 - margin)
            & (uv[..., 1] >= -0.5 + margin)
            & (uv[..., 1] <= self.height - 0.5 - margin)
        )
