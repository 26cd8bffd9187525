"""Error meters and ground truth for reports and tests: where catalogue features really are.

Reads the true world. Only reports, tests and people's calibration checks call this; controllers
cannot (see tests/sim/test_truth_boundary.py).
"""

from __future__ import annotations

import numpy as np

from sim.catalogue import Feature
from sim.mj import mujoco
from sim.render import mujoco_camera
from sim.world import World

# A ray that grazes the corner it aims at may clip the corner's own faces a hair early.
_VISIBILITY_TOL_M = 0.002
_HOUSING_M = 0.01


def feature_world(world: World, feature: Feature) -> tuple[np.ndarray, np.ndarray | None]:
    """True world points (n, 3) and direction of a catalogue feature."""
    return feature.in_world(*world.body_pose(feature.body))


def visible_from(world: World, origin: np.ndarray, point: np.ndarray) -> bool:
    """True when nothing in the world lies between ``origin`` (a camera centre) and ``point``.

    The ray starts 1 cm out, past the camera's own housing (its lens geom holds the centre).
    """
    v = np.asarray(point, float) - np.asarray(origin, float)
    dist = float(np.linalg.norm(v))
    u = v / dist
    start = np.asarray(origin, float) + _HOUSING_M * u
    geom = np.array([-1], dtype=np.int32)
    hit = mujoco.mj_ray(world.model, world.data, start, u, None, 1, -1, geom)
    return hit < 0 or hit >= dist - _HOUSING_M - _VISIBILITY_TOL_M


def point_line_distance(p: np.ndarray, ld: np.ndarray, lv: np.ndarray) -> float:
    """Distance (m) from a 3-D point to the line through ld along lv."""
    lv = lv / np.linalg.norm(lv)
    r = np.asarray(p, float) - ld
    return float(np.linalg.norm(r - (r @ lv) * lv))


def target_square(world: World, feature: Feature, scale: float = 1.0) -> np.ndarray:
    """World corners (4, 3) of a target's black square (scale 1/0.75: with its white quiet zone)."""
    P, _ = feature_world(world, feature)
    R = world.body_pose(feature.body)[1]
    h = feature.size * scale / 2
    return np.array([P[0] + R @ np.array([x * h, y * h, 0.0]) for x, y in [(-1, -1), (1, -1), (1, 1), (-1, 1)]])


def target_detectable(world: World, camera, feature: Feature) -> bool:
    """Whether a camera sees a target well enough that a detector must find it.

    Whole in the image with its quiet zone, unoccluded at nine points of the square, within 60
    degrees of face-on, and at least 15 px a side.
    """
    P, _ = feature_world(world, feature)
    if camera.depth(P[0]) <= 0:
        return False
    C = target_square(world, feature)
    if not np.all(camera.in_image(camera.project(target_square(world, feature, 1 / 0.75)), 2)):
        return False
    grid = [C[0] + a * (C[1] - C[0]) + b * (C[3] - C[0]) for a in (0.0, 0.5, 1.0) for b in (0.0, 0.5, 1.0)]
    if not all(visible_from(world, camera.c, p) for p in grid):
        return False
    normal = world.body_pose(feature.body)[1] @ feature.normal
    view = (camera.c - P[0]) / np.linalg.norm(camera.c - P[0])
    uv = camera.project(C)
    return bool(normal @ view > 0.5 and np.min(np.linalg.norm(uv - np.roll(uv, 1, axis=0), axis=1)) >= 15)


def targets_in_view(world: World, renderer, catalogue, cameras, ids, detector) -> bool:
    """Every target of ``ids`` wholly visible to each camera (``target_detectable``: a marker half
    behind something is found, then lost) and found by the detector in its rendered image: the check
    an operator makes before picking them."""
    ids = set(ids)
    for name in cameras:
        cam = mujoco_camera(world.model, world.data, name)
        if not all(target_detectable(world, cam, catalogue.target(i)) for i in ids):
            return False
        if not ids <= {d.target_id for d in detector.detect(renderer.render(world.data, name))}:
            return False
    return True
