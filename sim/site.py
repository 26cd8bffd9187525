"""What a controller can reach of a site: camera images, joint encoders, sensors, the commands, and
the believed calibration. Nothing else: the :class:`servo.site.Site` protocol over a simulated world.

The world behind it (true calibration, true object poses) is held privately; the public surface of
this class is what tests/sim/test_truth_boundary.py walks to prove that no truth is reachable.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from servo.calibration import Calibration
from servo.site import CommandReport, Frame, LimitEvent, Region, Sensors
from sim.catalogue import load_catalogue
from sim.render import CAMERA_NAMES, Renderer
from sim.world import ARM_JOINTS, HEADS, World


class SiteIO:
    """A simulated world as a :class:`servo.site.Site`: the one way a controller reaches it."""

    __slots__ = ("_carried", "_frame_index", "_renderer", "_world", "believed")

    def __init__(self, world: World, renderer: Renderer, believed: Calibration) -> None:
        self._world = world
        self._renderer = renderer
        self._frame_index = 0
        self.believed = believed
        self._carried: dict[int, str] | None = None  # read from the catalogue when first asked

    @property
    def carried_targets(self) -> Mapping[int, str]:
        """The target ids the hand carries, by the body each is on: the robot's own build (the tool
        plate's), from the catalogue and the model's body tree (where a body hangs, not where it stands)."""
        if self._carried is None:
            self._carried = {
                f.target_id: f.body
                for f in load_catalogue().features.values()
                if f.kind == "target" and f.target_id is not None and self._world.moves_with_hand(f.body)
            }
        return dict(self._carried)

    @property
    def arm_joints(self) -> tuple[str, ...]:
        """The arm's joints, in the order joint-velocity commands take them."""
        return ARM_JOINTS

    @property
    def heads(self) -> tuple[str, ...]:
        """The pan-tilt camera heads ``aim_head`` takes."""
        return tuple(HEADS)

    @property
    def time(self) -> float:
        return self._world.time

    def capture(
        self,
        cameras: tuple[str, ...] = CAMERA_NAMES,
        regions: Mapping[str, Sequence[Region]] | None = None,
        fine: bool = True,
    ) -> dict[str, Frame]:
        """Render the named cameras now; all images of one capture share a frame index. A camera named
        in ``regions`` is rendered only there (black elsewhere). ``fine=False``: not supersampled
        (``Renderer.render``)."""
        self._frame_index += 1
        t, data, r = self._world.time, self._world.data, self._renderer
        out = {}
        for c in cameras:
            if regions is not None and c in regions:
                drawn = tuple(r.plan_regions(regions[c], fine))  # each asked for lies whole in one drawn
                out[c] = Frame(c, self._frame_index, t, r.render_regions(data, c, drawn, fine), drawn)
            else:
                out[c] = Frame(c, self._frame_index, t, r.render(data, c, fine))
        return out

    def encoders(self) -> dict[str, float]:
        """Joint positions of the arm, the fingers and the camera heads, by name."""
        names = self.believed.kinematics.joint_names
        return dict(zip(names, self._world.joint_positions(names).tolist(), strict=True))

    def sensors(self) -> Sensors:
        return self._world.sensors()

    def command_joint_velocity(self, qdot: np.ndarray) -> CommandReport:
        return self._world.command_joint_velocity(qdot)

    def stop(self) -> None:
        self._world.stop()

    def advance(self, seconds: float) -> None:
        """Let time pass on the site (in a headless run, step its physics) until the next control cycle."""
        self._world.step(max(1, round(seconds / self._world.timestep)))

    def set_gripper(self, opening_m: float) -> None:
        self._world.set_gripper(opening_m)

    def aim_head(self, head: str, pan_rad: float, tilt_rad: float) -> None:
        self._world.aim_head(head, pan_rad, tilt_rad)

    def limit_events(self) -> list[LimitEvent]:
        return list(self._world.events)
