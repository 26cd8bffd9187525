"""Look-then-move, the peer the servo is measured against (paper section 1): the features triangulated
once with the believed rig, the hand's goal pose solved in that believed space, and the arm sent there
open loop through the believed kinematics. It is as accurate as the calibration and no more, where the
servo's accuracy does not depend on it.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from servo.geometry import pose_onto_lines
from servo.kinematics import Kinematics, solve_ik
from servo.site import TWIST_FRAME
from servo.tasks import Measurement, Rig


def insertion_goal(
    rig: Rig,
    m: Measurement,
    roles: Mapping[str, str],
    kin: Kinematics,
    joints: tuple[str, ...],
    enc: Mapping[str, float],
) -> np.ndarray | str:
    """The arm's joints (order ``joints``) that put the hand's P and R on L and S on M as the believed rig
    triangulates them from the images of ``m``, taken with the arm at ``enc``; or why there are none."""
    try:
        hand = [rig.point(m, roles[k]) for k in "PRS"]
        lines = []
        for k in ("L", "M"):
            a, b = rig.line_points(m, roles[k])
            lines.append((a, (b - a) / np.linalg.norm(b - a)))
    except (KeyError, ValueError) as e:
        return f"look-then-move cannot triangulate the features: {e}"
    p0, R0 = kin.frame_pose(kin.q(dict(enc)), TWIST_FRAME)
    local = np.array([R0.T @ (X - p0) for X in hand])
    pos, R = pose_onto_lines((p0, R0), local, [lines[0], lines[0], lines[1]])
    q = solve_ik(kin, np.array([enc[j] for j in joints]), TWIST_FRAME, pos, R, joints)
    if q is None:
        return "the believed goal pose is out of the arm's reach"
    return q
