"""The rig's two camera images as clickable screens in the 3-D view, with overlays drawn by the browser.

viser's GUI images take no clicks, so each image is a plane in the scene (a "screen", 1 mm a pixel) well
away from the cell; a click on it comes back as a ray, and the ray meets the screen's plane at the pixel
clicked. The screen's own frame is the image's: +x along u, +y along v (down), +z away from the viewer,
pixel centres on integers. Overlays (the model's wireframe, the predicted hand, picks, epipolar lines,
candidates) are line segments and labels in that frame, a hair in front of the image, so the browser
draws them over each image as it arrives.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import viser

PX_M = 0.001  # one pixel is a millimetre on the screen
SIZE = (640, 480)
LIFT_M = 0.0005  # overlays this far in front of the image (towards the viewer)
# where the screens stand: beside each other, 2.5 m behind the cell, facing the viewer on -y
CENTRE = np.array([0.0, 2.5, 0.6])
GAP_M = 0.02
# the screen frame in the world: columns are its x (u), y (v, down) and z (into the screen)
R_SCREEN = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
_WXYZ = (np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0)  # the quaternion of R_SCREEN
VIEW_FOV_RAD = np.radians(50.0)
# the images view: at 1600 x 1000 both screens fill the 1200 px the panel leaves, about 0.9 px a pixel
VIEW_DISTANCE_M = 1.2
VIEW_SHIFT_M = 0.23  # the camera this far to the right of the screens' centre: they sit left of the panel


@dataclass(frozen=True)
class Click:
    camera: str
    frame: int | None
    u: float
    v: float
    client_id: int | None = None  # the browser it came from (the control lease decides)
    to: tuple[float, float] | None = None  # a drag along the image: where it ended (a stroke along an edge)


def clip_segments(
    a: np.ndarray, b: np.ndarray, size: tuple[int, int] = SIZE
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Segments a[i]-b[i] (n, 2) cut to the image's extent (Liang-Barsky, all at once): the kept ones'
    new ends and which were kept. An overlay drawn past its image would lie on the page around it."""
    a, b = np.asarray(a, float).reshape(-1, 2), np.asarray(b, float).reshape(-1, 2)
    w, h = size
    d = b - a
    p = np.stack([-d[:, 0], d[:, 0], -d[:, 1], d[:, 1]], 1)
    q = np.stack([a[:, 0] + 0.5, w - 0.5 - a[:, 0], a[:, 1] + 0.5, h - 0.5 - a[:, 1]], 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = q / p
    t0 = np.max(np.where(p < 0, t, 0.0), axis=1)
    t1 = np.min(np.where(p > 0, t, 1.0), axis=1)
    outside = np.any((p == 0) & (q < 0), axis=1)
    kept = ~outside & (t0 <= t1) & np.all(np.isfinite(a) & np.isfinite(b), axis=1)
    return a[kept] + t0[kept, None] * d[kept], a[kept] + t1[kept, None] * d[kept], kept


def inside(uv: np.ndarray, size: tuple[int, int] = SIZE, margin_px: float = 0.0) -> np.ndarray:
    """``uv`` moved into the image by at most what it lies outside (a label's anchor near the border)."""
    w, h = size
    return np.clip(np.asarray(uv, float), [margin_px - 0.5] * 2, [w - 0.5 - margin_px, h - 0.5 - margin_px])


def pixel_to_world(origin: np.ndarray, uv: np.ndarray, lift: float = 0.0) -> np.ndarray:
    """World points of pixels (..., 2) on the screen whose top-left pixel corner is at ``origin``."""
    uv = np.asarray(uv, float)
    local = np.stack([(uv[..., 0] + 0.5) * PX_M, (uv[..., 1] + 0.5) * PX_M, np.full(uv.shape[:-1], -lift)], -1)
    return origin + local @ R_SCREEN.T


def ray_to_pixel(origin: np.ndarray, ray_o: np.ndarray, ray_d: np.ndarray) -> np.ndarray | None:
    """Where a click's ray meets the screen, in pixels; None when it runs parallel to it or away."""
    n = R_SCREEN[:, 2]
    d = np.asarray(ray_d, float)
    den = float(d @ n)
    if abs(den) < 1e-9:
        return None
    t = float((origin - np.asarray(ray_o, float)) @ n) / den
    if t <= 0:
        return None
    local = (np.asarray(ray_o, float) + t * d - origin) @ R_SCREEN
    return np.array([local[0] / PX_M - 0.5, local[1] / PX_M - 0.5])


class Screens:
    """Two screens, one per camera of the rig shown; clicks go to ``on_click``."""

    @staticmethod
    def below(gap_m: float) -> np.ndarray:
        """A point ``gap_m`` under the screens' bottom edge, between them, a little in front of them."""
        # the screens' image axes: x across, y down, z away from the viewer
        return CENTRE + R_SCREEN[:, 1] * (SIZE[1] * PX_M / 2 + gap_m) - R_SCREEN[:, 2] * 0.05

    def __init__(self, server: viser.ViserServer, on_click: Callable[[Click], None]) -> None:
        self.server = server
        self.on_click = on_click
        self.cameras: tuple[str, str] = ("ext_left", "ext_right")
        self.frames: dict[str, int | None] = {}
        w, h = SIZE
        self.origins = {}
        self._images = {}
        self._layers: dict[tuple[int, str], list] = {}
        self._content: dict[tuple[int, str], tuple] = {}  # what each layer shows now
        blank = np.full((h, w, 3), 40, np.uint8)
        for k, side in enumerate(("left", "right")):
            centre = CENTRE + R_SCREEN[:, 0] * (k - 0.5) * (w * PX_M + GAP_M)
            # the screen's centre is its image's centre; the pixel grid starts at the top-left corner
            self.origins[k] = centre - R_SCREEN @ np.array([w * PX_M / 2, h * PX_M / 2, 0.0])
            img = server.scene.add_image(
                f"/screens/{side}",
                blank,
                w * PX_M,
                h * PX_M,
                format="jpeg",
                wxyz=_WXYZ,
                position=tuple(centre),
                cast_shadow=False,
                receive_shadow=False,
            )
            img.on_click(self._clicked(k))
            img.on_drag("left")(self._dragged(k))  # a stroke; the view holds still while it is drawn
            self._images[k] = img

    def view(self, client: viser.ClientHandle) -> None:
        """Put a browser's camera in front of the screens, both filling its view."""
        aim = CENTRE + R_SCREEN[:, 0] * VIEW_SHIFT_M
        with client.atomic():
            client.camera.fov = float(VIEW_FOV_RAD)
            client.camera.position = tuple(aim - R_SCREEN[:, 2] * VIEW_DISTANCE_M)
            client.camera.look_at = tuple(aim)
            client.camera.up_direction = (0.0, 0.0, 1.0)

    def show(self, cameras: tuple[str, str]) -> None:
        self.cameras = cameras
        self._content.clear()  # the other rig's overlays: everything is drawn anew

    def index(self, camera: str) -> int | None:
        return self.cameras.index(camera) if camera in self.cameras else None

    def _dragged(self, k: int):
        """A drag along a screen, as a stroke from where it was pressed to where it was let go. The
        pointer's end comes on a plane facing the browser's camera through the grab point: the ray from
        the camera through it meets the screen at the pixel under the pointer."""
        starts: dict[int, np.ndarray] = {}

        def cb(event: viser.SceneNodeDragEvent) -> None:
            cam_at = np.asarray(event.client.camera.position, float)
            if event.phase == "start":
                p = np.asarray(event.start_position, float)
                uv = ray_to_pixel(self.origins[k], cam_at, p - cam_at)
                if uv is not None:
                    starts[event.client_id] = uv
                return
            if event.phase != "end" or event.client_id not in starts:
                return
            a = starts.pop(event.client_id)
            b = ray_to_pixel(self.origins[k], cam_at, np.asarray(event.end_position, float) - cam_at)
            if b is not None:
                cam = self.cameras[k]
                to = (float(b[0]), float(b[1]))
                self.on_click(Click(cam, self.frames.get(cam), float(a[0]), float(a[1]), event.client_id, to))

        return cb

    def _clicked(self, k: int):
        def cb(event: viser.SceneNodePointerEvent) -> None:
            uv = ray_to_pixel(self.origins[k], np.array(event.ray_origin), np.array(event.ray_direction))
            if uv is not None:
                cam = self.cameras[k]
                self.on_click(Click(cam, self.frames.get(cam), float(uv[0]), float(uv[1]), event.client_id))

        return cb

    def caption(self, camera: str, text: str) -> None:
        """A line of text above the screen: which camera, which frame, how old."""
        k = self.index(camera)
        if k is None:
            return
        key = (k, "caption")
        p = pixel_to_world(self.origins[k], np.array([[0.0, -14.0]]), LIFT_M)[0]
        h = self._layers.get(key)
        if h and h[0].text == text:
            return
        if h:
            h[0].text = text
        else:
            side = ("left", "right")[k]
            self._layers[key] = [self.server.scene.add_label(f"/captions/{side}", text, position=tuple(p))]

    def layer(self, camera: str, layer: str) -> list:
        """The scene handles one overlay layer of ``camera``'s screen is drawn with (its lines first)."""
        k = self.index(camera)
        return list(self._layers.get((k, layer), [])) if k is not None else []

    def set_image(self, camera: str, image: np.ndarray, frame: int | None) -> None:
        k = self.index(camera)
        if k is not None:
            self._images[k].image = image
            self.frames[camera] = frame

    def draw(
        self,
        camera: str,
        layer: str,
        segments: list[tuple[np.ndarray, np.ndarray, tuple]],
        labels: list[tuple[np.ndarray, str]] = (),
    ) -> None:
        """Replace one overlay layer on a camera's screen: segments (uv0, uv1, rgb) and labels (uv, text)."""
        k = self.index(camera)
        if k is None:
            return
        # an overlay the browser already shows is not sent again (most layers change with few images)
        content = (
            np.array([[*a, *b, *c] for a, b, c in segments], float).tobytes(),
            tuple((tuple(np.round(np.asarray(uv, float), 2)), t) for uv, t in labels),
        )
        if self._content.get((k, layer)) == content:
            return
        self._content[(k, layer)] = content
        # nothing of an image's overlay outside it: segments cut at its border, labels kept on it
        if segments:
            a, b, kept = clip_segments([s[0] for s in segments], [s[1] for s in segments])
            rgb = [s[2] for s, k_ in zip(segments, kept, strict=True) if k_]
            segments = list(zip(a, b, rgb, strict=True))
        labels = [(inside(uv, margin_px=4.0), text) for uv, text in labels if np.all(np.isfinite(uv))]
        side = ("left", "right")[k]
        old = self._layers.pop((k, layer), [])
        world = colors = None
        if segments:
            pts = np.array([[a, b] for a, b, _ in segments], float)
            world = pixel_to_world(self.origins[k], pts, LIFT_M).astype(np.float32)
            colors = np.array([[c, c] for _, _, c in segments], np.uint8)
        # as many lines as the browser already has (the predicted hand, redrawn up to 14 times a second,
        # as it moves): moved in place, one message where a new node was three and a new object in the
        # browser; a layer whose count changes is made anew (its geometry has another size)
        lines = old[0] if old and isinstance(old[0], viser.LineSegmentsHandle) else None
        keep = lines is not None and world is not None and lines.points.shape == world.shape
        for h in old[1:] if keep else old:
            h.remove()
        handles = []
        if keep:
            lines.points = world
            if np.any(lines.colors != colors):
                lines.colors = colors
            handles.append(lines)
        elif world is not None:
            handles.append(
                self.server.scene.add_line_segments(
                    f"/overlays/{side}/{layer}", world, colors, thickness=2.0, thickness_units="screen"
                )
            )
        for n, (uv, text) in enumerate(labels):
            p = pixel_to_world(self.origins[k], np.asarray(uv, float)[None], LIFT_M)[0]
            handles.append(self.server.scene.add_label(f"/overlays/{side}/{layer}_label{n}", text, position=tuple(p)))
        self._layers[(k, layer)] = handles


def to_screen(
    p: np.ndarray, position, look_at, fov: float, size: tuple[float, float], up=(0.0, 0.0, 1.0)
) -> np.ndarray:
    """Where a world point appears in a browser's canvas of ``size`` (px), for its camera (three.js's
    perspective camera: vertical ``fov``, aspect from the canvas): to click it, and to test the clicks."""
    pos, at = np.asarray(position, float), np.asarray(look_at, float)
    f = (at - pos) / np.linalg.norm(at - pos)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = np.asarray(p, float) - pos
    t = np.tan(fov / 2)
    w, h = size
    x = (d @ r) / (d @ f) / (t * w / h)
    y = (d @ u) / (d @ f) / t
    return np.array([(x + 1) / 2 * w, (1 - y) / 2 * h])
