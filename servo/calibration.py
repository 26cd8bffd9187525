"""The calibration a controller works from: camera intrinsics and the kinematics that place the cameras.

On either site this is the *believed* calibration (what was measured before launch); building the true
one and drawing its errors belongs to the simulator (``sim.calibration``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from servo.camera import Intrinsics, PinholeCamera
from servo.kinematics import Kinematics


@dataclass(frozen=True)
class Calibration:
    """Camera intrinsics and the kinematics that place the cameras and the arm."""

    intrinsics: Mapping[str, Intrinsics]
    kinematics: Kinematics

    @property
    def cameras(self) -> tuple[str, ...]:
        return tuple(self.intrinsics)

    def camera(self, name: str, joints: Mapping[str, float]) -> PinholeCamera:
        """The pinhole camera ``name`` with the arm and heads at the given joint positions (encoders)."""
        c, R = self.kinematics.frame_pose(self.kinematics.q(joints), name)
        return PinholeCamera(self.intrinsics[name], R, c)
