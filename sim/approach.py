"""The eye-in-hand approach: a hand camera brings targets around the object onto the image positions
they have when the hand is where it should be (a taught goal image), the paper's fig. 5 task.

Image-based: the goal is an image, so the hand ends where the image says whatever the camera's
calibration; the believed intrinsics, hand-camera pose and the rangefinders' depth only shape the
Jacobian. Four points spread over the image fix all six directions, well conditioned.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from servo.eye_in_hand import ImagePoint, camera_to_frame_twist, depth_from_rangefinders
from sim.operation import OperationSpec, TargetPoint
from sim.site import TWIST_FRAME, Frame, SiteIO
from tracking.targets import Target, TargetDetector


class Approach:
    def __init__(self, site: SiteIO, spec: OperationSpec) -> None:
        self.site = site
        self.spec = spec
        self.camera = spec.rig[0]
        goal = spec.extra["goal"]
        self.points = [f for f in spec.features if isinstance(f, TargetPoint) and f.name in goal]
        self.goal = {f.name: np.asarray(goal[f.name], float) for f in self.points}
        self.trackers: list[Target] = []

    def initialise(self) -> str:
        """Find each target in the camera's image now; a sentence when one is not there."""
        image = self.site.capture((self.camera,))[self.camera].image
        found = {d.target_id: d.centre for d in TargetDetector().detect(image)}
        for f in self.points:
            if f.target_id not in found:
                return f"{f.name} (target {f.target_id}) is not seen by {self.camera}"
            t = Target()
            t.initialise(image, found[f.target_id])
            self.trackers.append(t)
        if depth_from_rangefinders(self.site.sensors().ranges) is None:
            return "the fingertip rangefinders see nothing within 0.5 m: no depth for the approach"
        return ""

    def measure(self, frames: Mapping[str, Frame], enc: dict[str, float]) -> tuple | str:
        """Error (px) and its Jacobian with respect to the palm's twist; or why not."""
        if self.camera not in frames:  # the remote's cycle renders its external pair; this one is ours
            frames = self.site.capture((self.camera,))
        image = frames[self.camera].image
        Z = depth_from_rangefinders(self.site.sensors().ranges)
        if Z is None:
            return "the fingertip rangefinders lost the object: approach stopped"
        b = self.site.believed
        kin = b.kinematics
        cam = b.camera(self.camera, enc)
        p, _ = kin.frame_pose(kin.q(enc), TWIST_FRAME)
        M = camera_to_frame_twist(cam.R, cam.c, p)
        K = cam.K
        errors, rows = [], []
        for f, t in zip(self.points, self.trackers, strict=True):
            s = t.track(image)
            if s.lost:
                return f"{f.name}: {s.reason} in {self.camera}"
            u, v = s.centre
            x, y = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
            L = ImagePoint(x, y, Z).interaction() * np.array([[K[0, 0]], [K[1, 1]]])
            errors.append(s.centre - self.goal[f.name])
            rows.append(L @ M)
        return np.concatenate(errors), np.vstack(rows), None
