"""The eye-in-hand approach: a hand camera brings targets around the object onto the image positions
they have when the hand is where it should be (a taught goal image), the paper's fig. 5 task.

Image-based: the goal is an image, so the hand ends where the image says whatever the camera's
calibration; the believed intrinsics, hand-camera pose and the rangefinders' depth only shape the
Jacobian. Four points spread over the image fix all six directions, well conditioned.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from servo.eye_in_hand import ImageLine, ImagePoint, camera_to_frame_twist, depth_from_rangefinders
from servo.operation import EdgeLine, OperationSpec, TargetPoint
from servo.site import TWIST_FRAME, Frame, Site
from tracking.edges import EdgeGeometry, EdgeSegment, track_edges
from tracking.network import RigidGroup
from tracking.targets import Target, TargetDetector
from tracking.window import to_grey

# An edge window on a marking: 30 rows along it; across, +-3 px and a 5 px mask, because the ORU's
# markings are 12 px wide stripes that run 5 px from the plate's border in the palm images.
EDGE_ROWS = 30
EDGE_GEOMETRY = EdgeGeometry(length=EDGE_ROWS, search=3, mask=5)


class Approach:
    def __init__(self, site: Site, spec: OperationSpec) -> None:
        self.site = site
        self.spec = spec
        self.camera = spec.rig[0]
        goal = spec.extra["goal"]
        self.points = [f for f in spec.features if isinstance(f, TargetPoint) and f.name in goal]
        self.lines = [f for f in spec.features if isinstance(f, EdgeLine) and f.name in goal]
        self.goal = {f.name: np.asarray(goal[f.name], float) for f in (*self.points, *self.lines)}
        self.trackers: list[Target] = []
        self.edges: list[EdgeSegment] = []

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
        for f in self.lines:
            e = EdgeSegment(EDGE_GEOMETRY, name=f.name)
            u, v, angle = f.click(self.camera)
            verdict = e.initialise(image, np.array([u, v]), np.radians(angle))
            if not verdict:
                return verdict.reason
            self.edges.append(e)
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
        before = [t.state.centre for t in self.trackers]
        for f, t in zip(self.points, self.trackers, strict=True):
            s = t.track(image)
            if s.lost:
                return f"{f.name}: {s.reason} in {self.camera}"
            u, v = s.centre
            x, y = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
            L = ImagePoint(x, y, Z).interaction() * np.array([[K[0, 0]], [K[1, 1]]])
            errors.append(s.centre - self.goal[f.name])
            rows.append(L @ M)
        if self.edges:
            self._predict_edges(before, [t.state.centre for t in self.trackers])
        for f, st in zip(self.lines, track_edges(to_grey(image), self.edges), strict=True):
            if st.lost:
                return f"{f.name}: {st.reason} in {self.camera}"
            e, L = self._line_row(st.line, self.goal[f.name], K, Z)
            errors.append(e)
            rows.append(L @ M)
        return np.concatenate(errors), np.vstack(rows), None

    def _predict_edges(self, before: list[np.ndarray], now: list[np.ndarray]) -> None:
        """The down-link: the targets' image motion since the last frame, as an affine map, moves the
        edge windows before they search. Their search is +-3 px across (the markings lie close to
        other edges), less than the hand's rotation moves them in a frame early on."""
        group = RigidGroup({str(i): p for i, p in enumerate(before)})
        _, why = group.predict({str(i): p for i, p in enumerate(now)})
        if why:
            return
        A = group.affine
        for e in self.edges:
            c = e.window.centre
            d = np.array([np.cos(e.state.angle), np.sin(e.state.angle)]) @ A[:2]
            e.predict(np.array([*c, 1.0]) @ A, float(np.arctan2(d[1], d[0])))

    @staticmethod
    def _line_row(line_px: np.ndarray, goal_px: np.ndarray, K: np.ndarray, Z: float) -> tuple[np.ndarray, np.ndarray]:
        """A line's error and interaction in pixels: rho as the line's offset, theta as the offset it
        makes at the end of a window's half length, so both weigh like the points' pixels.

        The lines go to normalised coordinates with the believed K (l_n = K^T l_px), the same map for
        the goal and the present, so the error is zero exactly when the two pixel lines coincide.
        """
        l, g = K.T @ line_px, K.T @ goal_px
        l, g = l / np.hypot(l[0], l[1]), g / np.hypot(g[0], g[1])
        if l[:2] @ g[:2] < 0:
            l = -l  # the same line either way round: face it like the goal
        theta, rho = np.arctan2(l[1], l[0]), -l[2]
        theta_g, rho_g = np.arctan2(g[1], g[0]), -g[2]
        f = K[0, 0]
        lever = EDGE_ROWS / 2 / f  # normalised half length of the edge window
        scale = np.array([[f], [f * lever]])
        e = np.array([rho - rho_g, np.angle(np.exp(1j * (theta - theta_g)))]) * scale[:, 0]
        return e, ImageLine(rho, theta, (0.0, 0.0, 1.0, -Z)).interaction() * scale
