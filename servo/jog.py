"""The operator's motion between operations: a twist held until a deadline, or joint targets.

This is a controller, so it lives with the others: the remote site only wires the commands that came
up the link to it and lets it command the arm once per cycle. A twist goes through the same damped
least squares and joint limits as an operation's; joint targets build their speed up gradually and stop
on the same contact limit as an operation does.
"""

from __future__ import annotations

import numpy as np

from servo.contact import ContactGuard
from servo.control import twist_to_joints
from servo.site import TWIST_FRAME, Site


class Jog:
    """``gain``: joint speed per radian still to go (1/s); ``accel``: how fast a joint target's speed
    builds up (rad/s^2: a step to the full speed put 94 N of the hand's own inertia on the wrist
    sensor, which reads like a collision)."""

    def __init__(
        self, site: Site, limits: tuple[np.ndarray, np.ndarray], gain: float = 3.0, accel: float = 1.5
    ) -> None:
        self.site = site
        self.limits = limits
        self.gain = gain
        self.accel = accel
        self.guard = ContactGuard(site)
        self.twist: np.ndarray | None = None  # the operator's twist, held until ``until``
        self.until = 0.0
        self.target: np.ndarray | None = None  # joint targets
        self._qdot = np.zeros(len(site.arm_joints))  # the joint speeds a joint-target move last commanded

    @property
    def moving(self) -> bool:
        return self.twist is not None or self.target is not None

    def move(self, twist: np.ndarray, until: float) -> None:
        """The hand moves at ``twist`` (world axes at the palm) until the site time ``until``."""
        self.twist, self.until = twist, until

    def go_to(self, q: np.ndarray) -> None:
        """The arm goes to the joint positions ``q`` from rest."""
        self.twist = None
        self.target = q
        self.guard.start(self.site.encoders())
        self._qdot = np.zeros(len(q))

    def clear(self) -> None:
        self.twist = self.target = None

    def held_twist(self, now: float) -> np.ndarray | None:
        """The operator's twist while it is held (an operation's free DOF take it); None once it lapsed."""
        if self.twist is not None and now > self.until:
            self.twist = None
        return self.twist

    def step(self, now: float, dt: float) -> str:
        """One cycle's command, held for ``dt``; a sentence when the motion stopped for a reason."""
        if self.target is not None and self.twist is None:
            return self._to_target(dt)
        if self.twist is None or now > self.until:
            if self.twist is not None:
                self.site.stop()
            self.twist = None
            return ""
        kin = self.site.believed.kinematics
        enc = self.site.encoders()
        q_arm = np.array([enc[j] for j in self.site.arm_joints])
        J = kin.jacobian(kin.q(enc), TWIST_FRAME, self.site.arm_joints)
        self.site.command_joint_velocity(twist_to_joints(J, self.twist, q_arm, *self.limits))
        return ""

    def _to_target(self, dt: float) -> str:
        # joint targets go through the same speed and position limits as any controller's command, and
        # stop as an operation does when the wrist force changes by the contact limit (so also,
        # cautiously, when they pull the hand off something it was pressed against)
        enc = self.site.encoders()
        met = self.guard.met(enc)
        if met:
            self.target = None
            self.site.stop()
            return f"joint targets stopped: {met}"
        q = np.array([enc[j] for j in self.site.arm_joints])
        gap = self.target - q
        if np.abs(gap).max() < 1e-4:
            self.target = None
            self.site.stop()
            return ""
        # speeding up is limited, slowing down is not (the speed falls with the gap, smoothly)
        top = np.abs(self._qdot) + self.accel * dt
        want = np.clip(self.gain * gap, -top, top)
        self._qdot = self.site.command_joint_velocity(want).applied
        return ""
