"""The site as a controller sees it: what the executor may hold of the robot it runs on.

A :class:`Site` is a protocol: camera images, joint encoders, sensors, joint-velocity commands, and
the believed calibration. ``sim.site.SiteIO`` implements it over a simulated world, keeping the world
itself private; nothing here knows of MuJoCo or of the truth. The data types below are what a site
hands back: frames, sensor readings, and what became of a command at the limits.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np

from servo.calibration import Calibration

TWIST_FRAME = "palm"  # the frame whose twist controllers command: its origin and world-aligned axes
ARM_JOINTS: tuple[str, ...] = ("j1", "j2", "j3", "j4", "j5", "j6")  # the arm, in joint-velocity command order
Region = tuple[int, int, int, int]  # u0, v0, width, height: a rectangle of whole pixels of an image


@dataclass(frozen=True)
class Frame:
    """One camera image with the id and time it was taken at. ``regions`` says which rectangles of
    the image were drawn when only those were asked for (black elsewhere); None: all of it."""

    camera: str
    index: int
    time: float
    image: np.ndarray
    regions: tuple[Region, ...] | None = None


@dataclass(frozen=True)
class LimitEvent:
    """A joint command that the limits changed."""

    time: float
    joint: str
    kind: Literal["position", "speed"]
    requested: float
    applied: float
    limit: float

    @property
    def message(self) -> str:
        if self.kind == "speed":
            return (
                f"{self.joint}: commanded {self.requested:+.3f} rad/s exceeds its speed limit "
                f"{self.limit:.2f} rad/s; applied {self.applied:+.3f} rad/s"
            )
        side = "upper" if self.requested > 0 else "lower"
        return f"{self.joint} at its {side} position limit {np.degrees(self.limit):+.1f} deg: motion toward it stopped"


@dataclass(frozen=True)
class CommandReport:
    """What a joint-velocity command became once speed limits were applied."""

    requested: np.ndarray
    applied: np.ndarray
    events: tuple[LimitEvent, ...]

    @property
    def limited(self) -> bool:
        return bool(self.events)


@dataclass(frozen=True)
class Sensors:
    """Wrist force-torque (in the sensor site frame) and the four fingertip rangefinders (m, -1: no hit)."""

    wrist_force: np.ndarray
    wrist_torque: np.ndarray
    ranges: dict[str, float]


class Site(Protocol):
    """What the executor holds of the site it runs on (the remote's true world, or the local model)."""

    believed: Calibration

    @property
    def arm_joints(self) -> tuple[str, ...]:
        """The arm's joints, in the order joint-velocity commands take them."""
        ...

    @property
    def heads(self) -> tuple[str, ...]:
        """The pan-tilt camera heads ``aim_head`` takes."""
        ...

    @property
    def time(self) -> float: ...

    @property
    def carried_targets(self) -> Mapping[int, str]:
        """The target ids the hand carries (its tool plate's), by the body each is on: the robot's own
        build, so a goal on one is refused on board as it is by the session."""
        ...

    def capture(
        self,
        cameras: tuple[str, ...] = ...,
        regions: Mapping[str, Sequence[Region]] | None = None,
        fine: bool = True,
    ) -> dict[str, Frame]:
        """Images of the named cameras now; all images of one capture share a frame index. A camera
        named in ``regions`` is drawn only there (a site may draw more, and says what in the frame).
        ``fine=False``: images nothing is measured on to hundredths of a pixel, which a site may draw
        cheaper."""
        ...

    def encoders(self) -> dict[str, float]:
        """Joint positions of the arm, the fingers and the camera heads, by name."""
        ...

    def sensors(self) -> Sensors: ...

    def command_joint_velocity(self, qdot: np.ndarray) -> CommandReport: ...

    def stop(self) -> None: ...

    def advance(self, seconds: float) -> None:
        """Let time pass on the site until the next control cycle (a headless run steps its physics)."""
        ...

    def set_gripper(self, opening_m: float) -> None: ...

    def aim_head(self, head: str, pan_rad: float, tilt_rad: float) -> None: ...

    def limit_events(self) -> list[LimitEvent]: ...
