"""How the true world differs from the nominal model the ground station believes in.

Objects sit displaced on the floor (translation in the floor plane, rotation about the vertical) and
the disk sits offset in the gripper (slipped within its own plane). Each error has exactly its stated
size, in a direction drawn from the seed. Applied only to the true world's model.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from sim.draws import random_sign
from sim.mj import mujoco

DISPLACEABLE: tuple[str, ...] = ("drive", "oru")
GRASP_WELD = "disk_in_gripper"


@dataclass(frozen=True)
class WorldErrorMagnitudes:
    object_mm: float = 0.0
    object_deg: float = 0.0
    grasp_mm: float = 0.0
    grasp_deg: float = 0.0

    @classmethod
    def parse(cls, text: str) -> WorldErrorMagnitudes:
        """From "OBJECT_MM,OBJECT_DEG,GRASP_MM,GRASP_DEG" (the command line's form); ValueError says why not."""
        try:
            values = [float(x) for x in text.split(",")]
        except ValueError:
            values = []
        if len(values) != 4 or min(values) < 0:
            raise ValueError(
                f"world errors are four numbers >= 0, OBJECT_MM,OBJECT_DEG,GRASP_MM,GRASP_DEG: not {text!r}"
            )
        return cls(*values)

    def __str__(self) -> str:
        return f"{self.object_mm:g},{self.object_deg:g},{self.grasp_mm:g},{self.grasp_deg:g}"


@dataclass(frozen=True)
class ObjectDisplacement:
    translation: np.ndarray  # metres, world frame, horizontal
    yaw: float  # radians about the world vertical through the body origin


@dataclass(frozen=True)
class WorldError:
    magnitudes: WorldErrorMagnitudes
    seed: int
    displacements: dict[str, ObjectDisplacement] = field(default_factory=dict)
    grasp_translation: np.ndarray = field(default_factory=lambda: np.zeros(3))  # palm frame
    grasp_rotation: float = 0.0  # radians about the palm x axis (the disk's normal)

    @classmethod
    def sample(cls, seed: int, magnitudes: WorldErrorMagnitudes, objects: tuple[str, ...] = DISPLACEABLE) -> WorldError:
        rng = np.random.default_rng(seed)
        disp = {}
        for name in objects:
            a = rng.uniform(0, 2 * np.pi)
            t = np.array([np.cos(a), np.sin(a), 0.0]) * magnitudes.object_mm / 1000.0
            disp[name] = ObjectDisplacement(t, random_sign(rng) * np.radians(magnitudes.object_deg))
        a = rng.uniform(0, 2 * np.pi)
        grasp_t = np.array([0.0, np.cos(a), np.sin(a)]) * magnitudes.grasp_mm / 1000.0
        grasp_r = random_sign(rng) * np.radians(magnitudes.grasp_deg)
        return cls(magnitudes, seed, disp, grasp_t, grasp_r)

    def apply(self, model: mujoco.MjModel) -> None:
        """Move the objects and the grasp in ``model`` (the true world's own copy)."""
        for name, d in self.displacements.items():
            b = model.body(name).id
            model.body_pos[b] += d.translation
            model.body_quat[b] = _quat_mul(_quat_z(d.yaw), model.body_quat[b])
            j = model.body_jntadr[b]
            if j >= 0 and model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                # a free body (the ORU, which a grasp can lift) is placed by its joint, not its body
                # pose: move it in the default pose and in every keyframe the world resets to
                a = model.jnt_qposadr[j]
                for qpos in (model.qpos0, *model.key_qpos):
                    qpos[a : a + 3] += d.translation
                    qpos[a + 3 : a + 7] = _quat_mul(_quat_z(d.yaw), qpos[a + 3 : a + 7])
        eq = model.equality(GRASP_WELD).id
        model.eq_data[eq, 3:6] += self.grasp_translation
        model.eq_data[eq, 6:10] = _quat_mul(_quat_x(self.grasp_rotation), model.eq_data[eq, 6:10])

    def summary(self) -> dict:
        return {
            "seed": self.seed,
            "magnitudes": asdict(self.magnitudes),
            "objects": {
                n: {"translation_mm": (1000 * d.translation).tolist(), "yaw_deg": float(np.degrees(d.yaw))}
                for n, d in self.displacements.items()
            },
            "grasp": {
                "translation_mm": (1000 * self.grasp_translation).tolist(),
                "rotation_deg": float(np.degrees(self.grasp_rotation)),
            },
        }


def _quat_z(a: float) -> np.ndarray:
    return np.array([np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)])


def _quat_x(a: float) -> np.ndarray:
    return np.array([np.cos(a / 2), np.sin(a / 2), 0.0, 0.0])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    return out
