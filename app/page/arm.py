"""The page's direct controls of the remote: the arm's joints, the gripper and the camera heads.

Each slider sends its command up the link as it moves. They start where the remote is: nothing is sent
until the first telemetry has put them there, so a page that opens does not command the arm to zero.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
import viser

from app.station import Station
from servo.site import ARM_JOINTS


class ArmControls:
    """``heads``: each camera head's pan and tilt joints, by name."""

    def __init__(
        self, gui: viser.GuiApi, station: Station, guard: Callable, heads: Mapping[str, tuple[str, str]]
    ) -> None:
        self.station = station
        self.heads = heads
        self.synced = False
        kin = station.believed.kinematics
        cols = kin.columns(ARM_JOINTS)
        lower, upper = kin.model.lowerPositionLimit[cols], kin.model.upperPositionLimit[cols]
        self.joint_sliders: list[viser.GuiSliderHandle] = []
        with gui.add_folder("Arm joints (deg)"):
            for i, j in enumerate(ARM_JOINTS):
                s = gui.add_slider(j, float(np.degrees(lower[i])), float(np.degrees(upper[i])), 0.5, 0.0)
                s.on_update(guard(lambda _: self._send_joints()))
                self.joint_sliders.append(s)
            g = gui.add_slider("gripper opening (mm)", 0.0, 40.0, 0.5, 30.0)
            g.on_update(guard(lambda _: station.gripper(g.value / 1000.0)))
        self.head_sliders: dict[str, list[viser.GuiSliderHandle]] = {}
        with gui.add_folder("Camera heads (deg)"):
            for head in heads:
                pan = gui.add_slider(f"{head} pan", -60.0, 60.0, 0.5, 0.0)
                tilt = gui.add_slider(f"{head} tilt", -45.0, 45.0, 0.5, 0.0)
                self.head_sliders[head] = [pan, tilt]
                for s in (pan, tilt):
                    s.on_update(guard(self._head_callback(head)))

    def _send_joints(self) -> None:
        if self.synced:
            self.station.joints(np.radians([s.value for s in self.joint_sliders]))

    def _head_callback(self, head: str) -> Callable[[viser.GuiEvent], None]:
        def cb(_: viser.GuiEvent) -> None:
            if self.synced:
                pan, tilt = self.head_sliders[head]
                self.station.aim(head, np.radians(pan.value), np.radians(tilt.value))

        return cb

    def sync(self, joints: dict[str, float]) -> None:
        """Once, at the first telemetry: the sliders start where the remote is, not at zero."""
        for s, j in zip(self.joint_sliders, ARM_JOINTS, strict=True):
            s.value = float(np.degrees(joints[j]))
        for head, (pan, tilt) in self.heads.items():
            self.head_sliders[head][0].value = float(np.degrees(joints[pan]))
            self.head_sliders[head][1].value = float(np.degrees(joints[tilt]))
        self.synced = True
