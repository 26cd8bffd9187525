"""`teleservo cameras --out DIR`: every camera's image with the catalogue drawn on top.

Green is where the true camera projects each feature (it should sit on the rendered edges and
corners); magenta, when a believed calibration is given, is where the ground station thinks they are.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from servo.camera import PinholeCamera
from sim.calibration import CalibrationError, CalibrationErrorMagnitudes, true_calibration
from sim.catalogue import Catalogue, load_catalogue
from sim.meters import feature_world
from sim.render import CAMERA_NAMES, Renderer, mujoco_camera
from sim.world import World

TRUE_BGR = (60, 220, 60)
BELIEVED_BGR = (220, 60, 220)
_SHIFT = 4  # cv2 drawing with 1/16 px precision


def _pt(uv: np.ndarray) -> tuple[int, int]:
    return round(uv[0] * (1 << _SHIFT)), round(uv[1] * (1 << _SHIFT))


def draw_catalogue(img: np.ndarray, cam: PinholeCamera, world: World, cat: Catalogue, colour, labels: bool) -> None:
    for f in cat:
        pts, d = feature_world(world, f)
        if np.any(cam.depth(pts) <= 0.01):
            continue
        uv = cam.project(pts)
        if f.kind == "line":
            l = cam.project_line(pts[0], d)
            _draw_image_line(img, l, colour)
        elif f.kind == "edge":
            cv2.line(img, _pt(uv[0]), _pt(uv[1]), colour, 1, cv2.LINE_AA, _SHIFT)
        elif cam.in_image(uv[0]):
            r = 6 if f.kind == "target" else 3
            cv2.circle(img, _pt(uv[0]), r << _SHIFT, colour, 1, cv2.LINE_AA, _SHIFT)
        if labels and f.kind in ("corner", "target", "point") and cam.in_image(uv[0]):
            cv2.putText(
                img,
                f.label,
                (int(uv[0][0]) + 5, int(uv[0][1]) - 4),
                cv2.FONT_HERSHEY_PLAIN,
                0.7,
                colour,
                1,
                cv2.LINE_AA,
            )


def _draw_image_line(img: np.ndarray, l: np.ndarray, colour) -> None:
    h, w = img.shape[:2]
    a, b, c = l
    pts = []
    for x in (0.0, w - 1.0):
        if abs(b) > 1e-9:
            pts.append((x, -(a * x + c) / b))
    for y in (0.0, h - 1.0):
        if abs(a) > 1e-9:
            pts.append((-(b * y + c) / a, y))
    inside = [p for p in pts if -1 <= p[0] <= w and -1 <= p[1] <= h]
    if len(inside) >= 2:
        cv2.line(img, _pt(np.array(inside[0])), _pt(np.array(inside[1])), colour, 1, cv2.LINE_AA, _SHIFT)


def write_camera_check(out: Path, scenario: str = "floppy", believed_seed: int | None = None) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    world = World()
    world.reset(scenario)
    renderer = Renderer(world.model)
    cat = load_catalogue()
    believed = None
    if believed_seed is not None:
        truth = true_calibration(world.model)
        believed = CalibrationError.sample(believed_seed, CalibrationErrorMagnitudes()).believed(truth)
        joints = dict(
            zip(truth.kinematics.joint_names, world.joint_positions(truth.kinematics.joint_names), strict=True)
        )
    written = []
    for name in CAMERA_NAMES:
        img = cv2.cvtColor(renderer.render(world.data, name), cv2.COLOR_RGB2BGR)
        if believed is not None:
            draw_catalogue(img, believed.camera(name, joints), world, cat, BELIEVED_BGR, labels=False)
        draw_catalogue(img, mujoco_camera(world.model, world.data, name), world, cat, TRUE_BGR, labels=True)
        path = out / f"{scenario}_{name}.png"
        cv2.imwrite(str(path), img)
        written.append(path)
    renderer.close()
    return written
