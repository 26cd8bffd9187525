"""The workcell in viser: MuJoCo geoms merged per body into one mesh once, then only poses updated.

Colours come from each geom's material or rgba; marker textures are left out of the 3-D view (the
camera images show them). The browser renders on demand (viser's canvas draws a frame when something
changed): with WebGL in software a frame of the cell costs tens of milliseconds of a core the sites
need, so shadows are off and a pose goes out only when its body has moved.
"""

from __future__ import annotations

import numpy as np
import trimesh
import viser

from sim.mj import mujoco

_T = mujoco.mjtGeom
MOVED = 1e-5  # metres, or quaternion components: below this a body is shown where it was


def _geom_mesh(model: mujoco.MjModel, g: int) -> trimesh.Trimesh | None:
    t, size = model.geom_type[g], model.geom_size[g]
    if t == _T.mjGEOM_BOX:
        mesh = trimesh.creation.box(extents=2 * size)
    elif t == _T.mjGEOM_CYLINDER:
        mesh = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=32)
    elif t == _T.mjGEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[16, 16])
    elif t == _T.mjGEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    elif t == _T.mjGEOM_PLANE:
        mesh = trimesh.creation.box(extents=[2 * size[0], 2 * size[1], 0.002])
    else:
        return None
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, model.geom_quat[g])
    T = np.eye(4)
    T[:3, :3] = R.reshape(3, 3)
    T[:3, 3] = model.geom_pos[g]
    mesh.apply_transform(T)
    mat = model.geom_matid[g]
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    if mat >= 0 and model.mat_texid[mat].max() >= 0:
        rgba = np.array([0.92, 0.92, 0.9, 1.0])
    mesh.visual.vertex_colors = np.tile((np.asarray(rgba) * 255).astype(np.uint8), (len(mesh.vertices), 1))
    return mesh


def body_meshes(model: mujoco.MjModel) -> dict[int, trimesh.Trimesh]:
    """One merged mesh per body, in the body's frame."""
    per_body: dict[int, list[trimesh.Trimesh]] = {}
    for g in range(model.ngeom):
        mesh = _geom_mesh(model, g)
        if mesh is not None:
            per_body.setdefault(int(model.geom_bodyid[g]), []).append(mesh)
    return {b: trimesh.util.concatenate(ms) for b, ms in per_body.items()}


class SceneView:
    """Shows one MuJoCo world in a viser scene under ``root``."""

    def __init__(self, server: viser.ViserServer, model: mujoco.MjModel, root: str = "/cell") -> None:
        self._server = server
        self._handles: dict[int, viser.MeshHandle] = {}
        meshes = body_meshes(model)
        for b, mesh in meshes.items():
            name = model.body(b).name or f"body{b}"
            self._handles[b] = server.scene.add_mesh_trimesh(
                f"{root}/{name}", mesh, cast_shadow=False, receive_shadow=False
            )
        # Only bodies that can move need updating; the rest are posed once.
        self._moving = [b for b in self._handles if model.body_weldid[b] != 0 or model.body_jntnum[b] > 0]
        self._static = [b for b in self._handles if b not in self._moving]
        self._sent: dict[int, np.ndarray] = {}  # the pose each body was last shown at
        self.meshes = {model.body(b).name: m for b, m in meshes.items() if b in self._moving}  # for a ghost

    def update(self, data: mujoco.MjData, everything: bool = False) -> int:
        """Send the poses of the bodies that moved (all of them with ``everything``); how many went."""
        bodies = self._moving + (self._static if everything else [])
        moved = []
        for b in bodies:
            pose = np.concatenate([data.xpos[b], data.xquat[b]])
            last = self._sent.get(b)
            if everything or last is None or np.abs(pose - last).max() > MOVED:
                moved.append((b, pose))
        if moved:
            with self._server.atomic():
                for b, pose in moved:
                    h = self._handles[b]
                    h.position = pose[:3]
                    h.wxyz = pose[3:]
                    self._sent[b] = pose
        return len(moved)
