"""Offscreen rendering of the workcell's cameras on the CPU, and MuJoCo cameras as pinhole cameras.

Shadows and reflections are off: on Mesa llvmpipe they cost about five times the frame, and the
workcell is lit to give contrast edges without them.
"""

from __future__ import annotations

import cv2
import numpy as np

from servo.camera import Intrinsics, PinholeCamera
from sim.mj import mujoco

# MuJoCo cameras look along -z with +y up; OpenCV's look along +z with +y down.
MJ_TO_CV = np.diag([1.0, -1.0, -1.0])

DEFAULT_SIZE = (640, 480)

CAMERA_NAMES: tuple[str, ...] = ("ext_left", "ext_right", "palm_left", "palm_right")
RIGS: dict[str, tuple[str, str]] = {"external": ("ext_left", "ext_right"), "palm": ("palm_left", "palm_right")}


def mujoco_intrinsics(model: mujoco.MjModel, camera: str, width: int, height: int) -> Intrinsics:
    return Intrinsics.from_fovy(float(model.camera(camera).fovy[0]), width, height)


def mujoco_camera(
    model: mujoco.MjModel, data: mujoco.MjData, camera: str, size: tuple[int, int] = DEFAULT_SIZE
) -> PinholeCamera:
    """The true pinhole camera of a MuJoCo camera in its current pose (data must be forwarded)."""
    cam = data.camera(camera)
    R = cam.xmat.reshape(3, 3) @ MJ_TO_CV
    return PinholeCamera(mujoco_intrinsics(model, camera, *size), R, cam.xpos.copy())


class Renderer:
    """Renders RGB images (H x W x 3, uint8) of named cameras from a model's data.

    Edges are antialiased by the offscreen buffer's multisampling (the model's ``offsamples``; on this
    EGL/llvmpipe stack any non-zero count gives the same images, 1434 colours in a frame of the cell
    against 670 without): aliased edges bias sub-pixel measurements by tenths of a pixel. It is half
    the cost of a frame in software (17 ms against 8 for 640 x 480), so ``multisample=False`` is for
    images nothing is measured on to that precision (the local model's prediction). ``supersample``
    renders k times larger and box-filters down, which keeps pixel centres where the pinhole model
    puts them (the k-pixel block of pixel i is centred on k*i + (k-1)/2).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        size: tuple[int, int] = DEFAULT_SIZE,
        supersample: int = 1,
        principal_shift: dict[str, tuple[float, float]] | None = None,
        multisample: bool = True,
    ) -> None:
        width, height = size
        vis = model.vis.global_
        k = int(supersample)
        if k < 1:
            raise ValueError("supersample must be a positive integer")
        if width * k > vis.offwidth or height * k > vis.offheight:
            raise ValueError(
                f"render size {width}x{height} x{k} exceeds the model's offscreen buffer {vis.offwidth}x{vis.offheight}"
            )
        self.size = size
        self.supersample = k
        # MuJoCo puts the principal point at the image centre; a camera whose principal point sits
        # elsewhere is the centred image translated by the difference (the pinhole is u = f x/z + c).
        self.principal_shift = {
            c: np.array([[1.0, 0.0, dx], [0.0, 1.0, dy]]) for c, (dx, dy) in (principal_shift or {}).items()
        }
        # the context takes its sample count from the model when it is made; the model keeps its own
        samples = model.vis.quality.offsamples
        if not multisample:
            model.vis.quality.offsamples = 0
        try:
            self._renderer = mujoco.Renderer(model, height=height * k, width=width * k)
        finally:
            model.vis.quality.offsamples = samples
        # Sensor and contact decorations are for people, not for the cameras the trackers look through.
        self._option = mujoco.MjvOption()
        self._option.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = 0
        self._option.sitegroup[:] = 0  # sites (tool point, sensor frames) are bookkeeping, not things
        self._scene_flags()

    def _scene_flags(self) -> None:
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0

    def render(self, data: mujoco.MjData, camera: str) -> np.ndarray:
        self._renderer.update_scene(data, camera=camera, scene_option=self._option)
        img = self._renderer.render()
        if self.supersample != 1:
            img = cv2.resize(img, self.size, interpolation=cv2.INTER_AREA)
        shift = self.principal_shift.get(camera)
        if shift is not None:
            img = cv2.warpAffine(img, shift, self.size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return img

    def render_many(self, data: mujoco.MjData, cameras: tuple[str, ...] = CAMERA_NAMES) -> dict[str, np.ndarray]:
        return {c: self.render(data, c) for c in cameras}

    def close(self) -> None:
        self._renderer.close()
