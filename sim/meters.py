"""Error meters and ground truth for reports and tests: where catalogue features really are.

Reads the true world. Only reports, tests and people's calibration checks call this; controllers
cannot (see tests/sim/test_truth_boundary.py).
"""

from __future__ import annotations

import numpy as np

from sim.catalogue import Feature
from sim.mj import mujoco
from sim.world import World

# A ray that grazes the corner it aims at may clip the corner's own faces a hair early.
_VISIBILITY_TOL_M = 0.002


def feature_world(world: World, feature: Feature) -> tuple[np.ndarray, np.ndarray | None]:
    """True world points (n, 3) and direction of a catalogue feature."""
    return feature.in_world(*world.body_pose(feature.body))


def visible_from(world: World, origin: np.ndarray, point: np.ndarray) -> bool:
    """True when nothing in the world lies between ``origin`` (a camera centre) and ``point``."""
    v = np.asarray(point, float) - np.asarray(origin, float)
    dist = float(np.linalg.norm(v))
    geom = np.array([-1], dtype=np.int32)
    hit = mujoco.mj_ray(world.model, world.data, np.asarray(origin, float), v / dist, None, 1, -1, geom)
    return hit < 0 or hit >= dist - _VISIBILITY_TOL_M


def point_line_distance(p: np.ndarray, ld: np.ndarray, lv: np.ndarray) -> float:
    """Distance (m) from a 3-D point to the line through ld along lv."""
    lv = lv / np.linalg.norm(lv)
    r = np.asarray(p, float) - ld
    return float(np.linalg.norm(r - (r @ lv) * lv))
