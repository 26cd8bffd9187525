"""Offscreen rendering of the workcell's cameras on the CPU, and MuJoCo cameras as pinhole cameras.

Shadows and reflections are off: on Mesa llvmpipe they cost about five times the frame, and the
workcell is lit to give contrast edges without them.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from servo.camera import Intrinsics, PinholeCamera
from servo.site import Region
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


# The remote site's cameras: each pixel the mean of a 2 x 2 block of multisampled pixels. With the
# multisampling alone, a straight edge's rows step by its few coverage levels and a 14-row window put the
# floppy slot's ends 0.08-0.13 px off along the lip (rms, both cameras and ends of the default world's
# views), 0.04 px drawn so; at the slot's mouth the servo turns the disk 2.5-5 degrees a pixel of S off M.
CAMERA_SUPERSAMPLE = 2


def _contexts(r: mujoco.Renderer) -> tuple[mujoco.MjrContext, object]:
    """The renderer's MjrContext and its GL context: the one place this module reaches into
    ``mujoco.Renderer``. Its public API renders the whole viewport only; a region is drawn with
    ``mjr_render`` into a viewport of its own size, which needs the context that Renderer keeps
    private (MuJoCo 3-4 have no accessor). Making our own GL context, MjrContext and MjvScene instead
    would copy Renderer's setup of the offscreen buffer and its multisampling, which the whole-frame
    path must share sample for sample with the regions."""
    return r._mjr_context, r._gl_context


def camera_renderer(model: mujoco.MjModel) -> Renderer:
    """The renderer of the remote site's (the true world's) cameras."""
    return Renderer(model, supersample=CAMERA_SUPERSAMPLE)


# What a region costs in software (llvmpipe, measured here): each is a pass over the whole scene's
# geometry, about 1.2 ms, as much as shading some 25,000 pixels (the whole frame, 307,200 pixels, is
# about 15 ms; a quarter of it in 1, 2, 4, 8 and 16 regions took 6.2, 8.4, 9.6, 14.0 and 23.9 ms).
PASS_PX = 25_000


def region_cost(r: Region, supersample: int = 1) -> float:
    """What drawing one region costs, in pixels' worth of time: its pass, and its pixels (k x k
    samples of each when supersampled)."""
    return PASS_PX + supersample**2 * r[2] * r[3]


def plan_regions(regions: Sequence[Region], size: tuple[int, int], supersample: int = 1) -> list[Region]:
    """How to draw ``regions`` cheapest, each kept whole inside one drawn: any two merged while one
    pass over their union costs less than two, and the whole frame when that is cheaper still."""
    w, h = size
    cost = lambda r: region_cost(r, supersample)  # noqa: E731
    rects = [(u0, v0, u0 + rw, v0 + rh) for u0, v0, rw, rh in regions]
    while len(rects) > 1:
        best, pair = 0.0, None
        for i in range(len(rects)):
            for j in range(i + 1, len(rects)):
                a, b = rects[i], rects[j]
                u = (min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3]))
                saved = cost(_wh(a)) + cost(_wh(b)) - cost(_wh(u))
                if saved > best:
                    best, pair = saved, (i, j, u)
        if pair is None:
            break
        i, j, u = pair
        rects = [r for k, r in enumerate(rects) if k not in (i, j)] + [u]
    out = [_wh(r) for r in rects]
    if sum(cost(r) for r in out) >= cost((0, 0, w, h)):
        return [(0, 0, w, h)]
    return out


def _downsampled(img: np.ndarray, k: int) -> np.ndarray:
    """Each k x k block of a supersampled image averaged into its pixel (an integer factor: the area
    filter is exactly the block's mean), so a region's pixels are the whole frame's."""
    if k == 1:
        return img
    return cv2.resize(img, (img.shape[1] // k, img.shape[0] // k), interpolation=cv2.INTER_AREA)


def _wh(r: tuple[int, int, int, int]) -> Region:
    return r[0], r[1], r[2] - r[0], r[3] - r[1]


class Renderer:
    """Renders RGB images (H x W x 3, uint8) of named cameras from a model's data.

    Edges are antialiased by the offscreen buffer's multisampling (the model's ``offsamples``; on this
    EGL/llvmpipe stack any non-zero count gives the same images, 1434 colours in a frame of the cell
    against 670 without): aliased edges bias sub-pixel measurements by tenths of a pixel. It is half
    the cost of a frame in software (17 ms against 8 for 640 x 480), so ``multisample=False`` is for
    images nothing is measured on to that precision (the local model's prediction). ``supersample``
    renders k times larger and box-filters down, which keeps pixel centres where the pinhole model
    puts them (the k-pixel block of pixel i is centred on k*i + (k-1)/2): a pixel then integrates k^2
    times the multisampling's samples, as a real sensor's area does; the multisampling alone steps each
    row of a straight edge by its few coverage levels, a tenth of a pixel and more off the edge.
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
        # elsewhere is the centred image translated by the difference (the pinhole is u = f x/z + c):
        # drawn through a frustum shifted by as much, exactly, or (supersampled) warped after
        self.principal_shift = {c: (float(dx), float(dy)) for c, (dx, dy) in (principal_shift or {}).items()}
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

    def render(self, data: mujoco.MjData, camera: str, fine: bool = True) -> np.ndarray:
        """The camera's whole image; ``fine=False``: one multisampled pixel a pixel, not supersampled
        (half the cost or less, for images nothing is measured on to hundredths of a pixel)."""
        if camera in self.principal_shift or (not fine and self.supersample > 1):
            return self.render_regions(data, camera, [(0, 0, *self.size)], fine)
        self._renderer.update_scene(data, camera=camera, scene_option=self._option)
        return _downsampled(self._renderer.render(), self.supersample)

    def plan_regions(self, regions: Sequence[Region], fine: bool = True) -> list[Region]:
        """What :meth:`render_regions` should be given to draw ``regions`` cheapest (``plan_regions``)."""
        return plan_regions(regions, self.size, self.supersample if fine else 1)

    def render_regions(
        self, data: mujoco.MjData, camera: str, regions: Sequence[Region], fine: bool = True
    ) -> np.ndarray:
        """The camera's image with only ``regions`` (u0, v0, width, height in pixels) drawn, black
        elsewhere: what a tracker reads next, at a fraction of the frame's cost (software rendering is
        paid per pixel: a quarter of the frame in a third of the time here).

        Each region is rendered through its own off-axis frustum, the full image's cut to that
        rectangle, into a viewport of its size, so its pixels are the full render's own, sample for
        sample but for the frustum's single-precision rounding: an edge pixel here and there (a few in
        ten thousand) where one of its samples falls the other way (tests/sim/test_render_regions.py).
        A shifted principal point shifts the frustum. A renderer that supersamples draws each region k
        times larger, through the same frustum, and averages its blocks as the whole frame's are (unless
        not ``fine``: then at one multisampled pixel a pixel)."""
        w, h = self.size
        k = self.supersample if fine else 1
        out = np.zeros((h, w, 3), np.uint8)
        if not regions:
            return out
        r = self._renderer
        r.update_scene(data, camera=camera, scene_option=self._option)
        scene, (context, gl) = r.scene, _contexts(r)
        # the whole image's frustum, as mjv_updateScene set it (its half-width follows the aspect)
        cams = [scene.camera[i] for i in range(2)]
        whole = [(c.frustum_top, c.frustum_bottom) for c in cams]
        dx, dy = self.principal_shift.get(camera, (0.0, 0.0))
        gl.make_current()
        for u0, v0, rw, rh in regions:
            if rw <= 0 or rh <= 0:
                continue
            a, b = u0 - dx, v0 - dy  # where the region starts in the centred image
            for c, (top, bottom) in zip(cams, whole, strict=True):
                span = top - bottom
                half = 0.5 * span * w / h
                left, right = -half + 2 * half * a / w, -half + 2 * half * (a + rw) / w
                c.frustum_center, c.frustum_width = 0.5 * (left + right), 0.5 * (right - left)
                c.frustum_top, c.frustum_bottom = top - span * b / h, top - span * (b + rh) / h
            rect = mujoco.MjrRect(0, 0, k * rw, k * rh)
            mujoco.mjr_render(rect, scene, context)
            part = np.empty((k * rh, k * rw, 3), np.uint8)
            mujoco.mjr_readPixels(part, None, rect, context)
            out[v0 : v0 + rh, u0 : u0 + rw] = _downsampled(part[::-1], k)  # GL's rows run bottom up
        return out

    def close(self) -> None:
        self._renderer.close()
