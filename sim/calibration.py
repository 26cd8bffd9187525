"""Calibration, true and believed: building the truth and drawing the errors the ground believes.

The true calibration is the workcell as MuJoCo renders it. The believed calibration is what was
measured before launch: the truth plus a :class:`CalibrationError` of stated magnitudes. Every error
has exactly its stated size, in a direction or with a sign drawn from the seed, so a sweep over
magnitudes is a sweep over one number.

The servo and the ground station use the believed calibration only (a :class:`servo.calibration.Calibration`);
the true one renders and measures.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace

import numpy as np
import pinocchio as pin

from servo.calibration import Calibration
from sim.draws import random_sign, random_unit
from sim.kinematics import kinematics_from_mjcf
from sim.mj import mujoco
from sim.render import CAMERA_NAMES, DEFAULT_SIZE, RIGS, mujoco_intrinsics
from sim.world import ARM_JOINTS

# The translations whose lengths are the arm's links (parent joint to joint).
LINKS: tuple[str, ...] = ("j2", "j3", "j4", "j5", "j6")
# The joints that carry each rig: the external heads' mounts move together, the palm cameras together.
_RIG_MOUNT_JOINTS: dict[str, tuple[str, str]] = {"external": ("head_l_pan", "head_r_pan")}


def true_calibration(model: mujoco.MjModel, size: tuple[int, int] = DEFAULT_SIZE) -> Calibration:
    """The calibration that the renderer embodies. For rendering and error meters only."""
    return Calibration({c: mujoco_intrinsics(model, c, *size) for c in CAMERA_NAMES}, kinematics_from_mjcf(model))


@dataclass(frozen=True)
class CalibrationErrorMagnitudes:
    """Sizes of the believed-calibration errors (the servo experiment's defaults)."""

    focal_pct: float = 10.0
    principal_px: float = 10.0
    camera_rot_deg: float = 3.0
    camera_trans_mm: float = 30.0
    rig_rot_deg: float = 0.0
    rig_trans_mm: float = 0.0
    joint_zero_deg: float = 1.0
    link_length_mm: float = 0.0

    def scaled(self, factor: float) -> CalibrationErrorMagnitudes:
        return CalibrationErrorMagnitudes(**{k: v * factor for k, v in asdict(self).items()})

    @classmethod
    def zero(cls) -> CalibrationErrorMagnitudes:
        return cls().scaled(0.0)


@dataclass(frozen=True)
class CameraError:
    focal_scale: float  # believed f = true f * focal_scale
    principal_shift_px: np.ndarray  # (2,)
    rotation: np.ndarray  # rotation vector (rad), in the camera's own frame
    translation: np.ndarray  # metres, in the camera's own frame


@dataclass(frozen=True)
class RigError:
    rotation: np.ndarray  # rotation vector (rad) about the rig's centre, in the mount's frame
    translation: np.ndarray  # metres


@dataclass(frozen=True)
class CalibrationError:
    magnitudes: CalibrationErrorMagnitudes
    seed: int
    cameras: dict[str, CameraError] = field(default_factory=dict)
    rigs: dict[str, RigError] = field(default_factory=dict)
    joint_zero: dict[str, float] = field(default_factory=dict)
    link_length: dict[str, float] = field(default_factory=dict)

    @classmethod
    def sample(cls, seed: int, magnitudes: CalibrationErrorMagnitudes | None = None) -> CalibrationError:
        mag = magnitudes if magnitudes is not None else CalibrationErrorMagnitudes()
        rng = np.random.default_rng(seed)
        cams = {
            c: CameraError(
                focal_scale=1.0 + random_sign(rng) * mag.focal_pct / 100.0,
                principal_shift_px=random_unit(rng, 2) * mag.principal_px,
                rotation=random_unit(rng, 3) * np.radians(mag.camera_rot_deg),
                translation=random_unit(rng, 3) * mag.camera_trans_mm / 1000.0,
            )
            for c in CAMERA_NAMES
        }
        rigs = {
            r: RigError(
                random_unit(rng, 3) * np.radians(mag.rig_rot_deg), random_unit(rng, 3) * mag.rig_trans_mm / 1000.0
            )
            for r in RIGS
        }
        zero = {j: random_sign(rng) * np.radians(mag.joint_zero_deg) for j in ARM_JOINTS}
        links = {j: random_sign(rng) * mag.link_length_mm / 1000.0 for j in LINKS}
        return cls(mag, seed, cams, rigs, zero, links)

    def believed(self, truth: Calibration) -> Calibration:
        """The calibration a ground station would hold if it had measured ``truth`` with these errors."""
        kin = truth.kinematics
        model = kin.model
        intr = {
            c: replace(
                i,
                fx=i.fx * self.cameras[c].focal_scale,
                fy=i.fy * self.cameras[c].focal_scale,
                cx=i.cx + float(self.cameras[c].principal_shift_px[0]),
                cy=i.cy + float(self.cameras[c].principal_shift_px[1]),
            )
            for c, i in truth.intrinsics.items()
        }
        frame_offsets = {c: _se3(e.rotation, e.translation) for c, e in self.cameras.items()}
        joint_offsets: dict[str, pin.SE3] = {}
        for rig, (a, b) in RIGS.items():
            err = self.rigs.get(rig)
            if err is None:
                continue
            delta = _se3(err.rotation, err.translation)
            if rig in _RIG_MOUNT_JOINTS:
                # The heads sit on one bar: move both mounts as one body about their midpoint.
                mounts = _RIG_MOUNT_JOINTS[rig]
                centre = np.mean([model.jointPlacements[model.getJointId(j)].translation for j in mounts], axis=0)
                about = _about(delta, centre)
                for j in mounts:
                    joint_offsets[j] = about
            else:
                # Cameras on one bracket: move both as one body about their midpoint, in their
                # parent joint's frame, then express that as an offset in each camera's own frame.
                P = {c: model.frames[model.getFrameId(c)].placement for c in (a, b)}
                about = _about(delta, 0.5 * (P[a].translation + P[b].translation))
                for c in (a, b):
                    frame_offsets[c] = (P[c].inverse() * about * P[c]) * frame_offsets[c]
        believed_kin = kin.perturbed(
            joint_zero=self.joint_zero,
            link_length=self.link_length,
            frame_offsets=frame_offsets,
            joint_offsets=joint_offsets,
        )
        return Calibration(intr, believed_kin)

    def summary(self) -> dict:
        """The sampled errors in people's units, for reports."""
        return {
            "seed": self.seed,
            "magnitudes": asdict(self.magnitudes),
            "cameras": {
                c: {
                    "focal_pct": 100.0 * (e.focal_scale - 1.0),
                    "principal_shift_px": e.principal_shift_px.tolist(),
                    "rotation_deg": np.degrees(e.rotation).tolist(),
                    "translation_mm": (1000.0 * e.translation).tolist(),
                }
                for c, e in self.cameras.items()
            },
            "rigs": {
                r: {
                    "rotation_deg": np.degrees(e.rotation).tolist(),
                    "translation_mm": (1000.0 * e.translation).tolist(),
                }
                for r, e in self.rigs.items()
            },
            "joint_zero_deg": {j: float(np.degrees(v)) for j, v in self.joint_zero.items()},
            "link_length_mm": {j: 1000.0 * v for j, v in self.link_length.items()},
        }


def _se3(rotvec: np.ndarray, translation: np.ndarray) -> pin.SE3:
    return pin.SE3(pin.exp3(np.asarray(rotvec, dtype=float)), np.asarray(translation, dtype=float))


def _about(delta: pin.SE3, centre: np.ndarray) -> pin.SE3:
    """The rigid motion ``delta`` applied about ``centre`` instead of the origin."""
    to = pin.SE3(np.eye(3), centre)
    return to * delta * to.inverse()


def believed_calibration(seed: int, scale: float = 1.0, size: tuple[int, int] = DEFAULT_SIZE) -> Calibration:
    """The calibration both sites were handed before launch: the workcell measured with the default
    errors times ``scale``, drawn from ``seed``. The ground station and the remote derive the same one."""
    from sim.assets import load_model

    mags = CalibrationErrorMagnitudes().scaled(scale)
    return CalibrationError.sample(seed, mags).believed(true_calibration(load_model(), size))
