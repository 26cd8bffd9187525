"""The contact guard: motion stops when the wrist force changes by more than a limit.

The force is taken in world axes (the sensor's frame turned by the believed kinematics), so the hand's
own weight stays one constant vector as the wrist turns, and its change since the motion began is what
the hand meets. An operation's servo and the operator's joint targets stop on the same limit.
"""

from __future__ import annotations

import numpy as np

from servo.site import Site

WRIST_SENSOR = "ft"  # the force-torque sensor's frame
# Free motion moves the force by under 0.1 N (measured over the fixture tasks); a finger brushing the
# ORU's handle on one bench path reads 9 N and passes; the arm pressing on, as a task no pose satisfies
# does, passes 12 N and stops the cycle it does.
CONTACT_LIMIT_N = 12.0


def wrist_force(site: Site, enc: dict[str, float]) -> np.ndarray:
    """The wrist force in world axes: the sensor reads it in its own frame, which turns with the hand."""
    kin = site.believed.kinematics
    _, R = kin.frame_pose(kin.q(enc), WRIST_SENSOR)
    return R @ np.asarray(site.sensors().wrist_force, float)


class ContactGuard:
    """The wrist force at the start of a motion, and whether it has since risen past ``limit_n``."""

    def __init__(self, site: Site, limit_n: float = CONTACT_LIMIT_N) -> None:
        self.site = site
        self.limit_n = limit_n
        self.force0 = np.zeros(3)

    def start(self, enc: dict[str, float]) -> None:
        self.force0 = wrist_force(self.site, enc)

    def from_start(self, enc: dict[str, float]) -> np.ndarray:
        """The wrist force's change since the start (world axes)."""
        return wrist_force(self.site, enc) - self.force0

    def met(self, enc: dict[str, float]) -> str:
        """Why the motion stops, or "": the wrist force rose past the limit."""
        push = float(np.linalg.norm(self.from_start(enc)))
        if push <= self.limit_n:
            return ""
        return (
            f"the hand met an obstacle (the wrist force rose by {push:.0f} N, over the "
            f"{self.limit_n:.0f} N contact limit)"
        )
