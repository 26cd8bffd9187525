"""What the 3-D view adds to the local model's cell: where the ground believes the cameras are (their
frustums), the remote's last reported hand (a frame, a downlink delay old: the ghost of what the model
predicts), the picked features triangulated with the believed calibration, and the preview's path of the
tool. Each is sent only when it changed."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import viser
import viser.transforms as vtf

from servo.calibration import Calibration

CAMERAS = ("ext_left", "ext_right", "palm_left", "palm_right")


GHOST_OPACITY = 0.3


class Scene3D:
    def __init__(
        self, server: viser.ViserServer, believed: Calibration, arm_meshes: dict[str, object] | None = None
    ) -> None:
        self.server, self.believed = server, believed
        self._frustums: dict[str, viser.CameraFrustumHandle] = {}
        self._last: dict[str, object] = {}
        self._ghost = server.scene.add_frame("/remote/palm", axes_length=0.08, axes_radius=0.004, origin_radius=0.01)
        # the remote's arm as telemetry last reported it: translucent, over the model's opaque one
        kin = believed.kinematics
        self._ghost_bodies = {}
        for name, mesh in (arm_meshes or {}).items():
            if kin.model.existFrame(name, pin.FrameType.BODY):  # the arm's bodies (not the free disk)
                self._ghost_bodies[name] = server.scene.add_mesh_simple(
                    f"/remote/arm/{name}",
                    np.asarray(mesh.vertices),
                    np.asarray(mesh.faces),
                    color=(255, 120, 60),
                    opacity=GHOST_OPACITY,
                    cast_shadow=False,
                    receive_shadow=False,
                )
        self._markers: list = []

    def _changed(self, key: str, value) -> bool:
        last = self._last.get(key)
        same = last is not None and np.shape(last) == np.shape(value) and np.allclose(last, value, atol=1e-6)
        if not same:
            self._last[key] = np.array(value, dtype=float, copy=True)
        return not same

    def cameras(self, joints: dict[str, float]) -> None:
        for name in CAMERAS:
            cam = self.believed.camera(name, joints)
            pose = np.concatenate([cam.c, cam.R.ravel()])
            if not self._changed(f"cam:{name}", pose):
                continue
            wxyz = vtf.SO3.from_matrix(cam.R).wxyz
            fov = 2 * np.arctan(cam.height / 2 / cam.intrinsics.fy)
            if name not in self._frustums:
                self._frustums[name] = self.server.scene.add_camera_frustum(
                    f"/believed/{name}",
                    float(fov),
                    cam.width / cam.height,
                    scale=0.06,
                    color=(255, 60, 255),
                    wxyz=wxyz,
                    position=tuple(cam.c),
                    cast_shadow=False,
                    receive_shadow=False,
                )
            else:
                h = self._frustums[name]
                h.wxyz, h.position = wxyz, tuple(cam.c)

    def ghost(self, remote_joints: dict[str, float]) -> None:
        """The remote's arm where its last telemetry says (a downlink delay old), through the believed kinematics."""
        kin = self.believed.kinematics
        if not self._changed("ghost", np.array([remote_joints[j] for j in sorted(remote_joints)])):
            return
        q = kin.q(remote_joints)
        p, R = kin.frame_pose(q, "palm", body=True)
        with self.server.atomic():
            self._ghost.position, self._ghost.wxyz = tuple(p), vtf.SO3.from_matrix(R).wxyz
            for name, h in self._ghost_bodies.items():
                pb, Rb = kin.frame_pose(q, name, body=True)
                h.position, h.wxyz = tuple(pb), vtf.SO3.from_matrix(Rb).wxyz

    def markers(self, points: dict[str, np.ndarray]) -> None:
        flat = np.array([v for k in sorted(points) for v in points[k]]) if points else np.zeros(0)
        if not self._changed("markers", flat) and self._markers:
            return
        for h in self._markers:
            h.remove()
        self._markers = []
        for name, X in points.items():
            self._markers.append(
                self.server.scene.add_icosphere(
                    f"/picks/{name}",
                    radius=0.006,
                    color=(255, 230, 0),
                    position=tuple(X),
                    cast_shadow=False,
                    receive_shadow=False,
                )
            )
            self._markers.append(
                self.server.scene.add_label(f"/picks/{name}_label", name, position=tuple(X + [0, 0, 0.015]))
            )

    def path(self, points: list[list[float]]) -> None:
        if not points or not self._changed("path", np.asarray(points)):
            return
        pts = np.asarray(points, float)
        if len(pts) < 2:
            return
        segs = np.stack([pts[:-1], pts[1:]], axis=1)
        self.server.scene.add_line_segments(
            "/preview/path", segs, (60, 220, 255), thickness=3.0, thickness_units="screen"
        )
