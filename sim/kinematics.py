"""Robot and camera-head kinematics with pinocchio, built from the workcell's MJCF.

Like pinocchio itself: the model is immutable, the scratch data separate, and the functions work on the
pair. A believed model is a copy with its joint placements perturbed (joint zero offsets, link lengths,
camera mounts); the true model is the MJCF as MuJoCo compiles it.

Two things the parser does not give us are put back here: the pose of the root body under
<worldbody> (dropped by pinocchio's MJCF parser) and the cameras (not parsed at all), which become
frames in OpenCV axes.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin

from sim.assets import WORKCELL_XML
from sim.mj import mujoco
from sim.render import MJ_TO_CV


def _se3(pos: np.ndarray, quat_wxyz: np.ndarray) -> pin.SE3:
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(quat_wxyz, dtype=float))
    return pin.SE3(R.reshape(3, 3), np.asarray(pos, dtype=float).copy())


def _mj_world_pose(model: mujoco.MjModel, body: int) -> pin.SE3:
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return pin.SE3(data.xmat[body].reshape(3, 3).copy(), data.xpos[body].copy())


class Kinematics:
    """Forward kinematics and Jacobians of points on the arm and of the cameras, for one parameter set."""

    def __init__(self, model: pin.Model) -> None:
        self.model = model
        self.data = model.createData()
        self.joint_names: tuple[str, ...] = tuple(model.names[1:])
        self._idx_q = {n: model.joints[model.getJointId(n)].idx_q for n in self.joint_names}
        self._idx_v = {n: model.joints[model.getJointId(n)].idx_v for n in self.joint_names}

    # --- construction ----------------------------------------------------------------------------
    @classmethod
    def from_mjcf(cls, mj_model: mujoco.MjModel, path: str = str(WORKCELL_XML)) -> Kinematics:
        """The kinematics of the MJCF at ``path``, with cameras and root pose taken from ``mj_model``."""
        model = _parse_mjcf(path)
        root = mj_model.body(int(np.flatnonzero(mj_model.body_parentid == 0)[1])).id
        root_pose = _mj_world_pose(mj_model, root)
        for j in range(1, model.njoints):
            if model.parents[j] == 0:
                model.jointPlacements[j] = root_pose * model.jointPlacements[j]
        for f in model.frames:
            if f.parentJoint == 0 and f.name != "universe":
                f.placement = root_pose * f.placement
        for c in range(mj_model.ncam):
            name = mj_model.camera(c).name
            body = mj_model.body(mj_model.cam_bodyid[c]).name
            bf = model.frames[model.getFrameId(body, pin.FrameType.BODY)]
            local = _se3(mj_model.cam_pos[c], mj_model.cam_quat[c])
            local = pin.SE3(local.rotation @ MJ_TO_CV, local.translation)
            model.addFrame(pin.Frame(name, bf.parentJoint, bf.placement * local, pin.FrameType.OP_FRAME))
        return cls(model)

    def copy(self) -> Kinematics:
        return Kinematics(self.model.copy())

    # --- configuration ---------------------------------------------------------------------------
    def q(self, positions: Mapping[str, float]) -> np.ndarray:
        """A configuration vector from joint positions by name; joints not named stay at zero."""
        q = pin.neutral(self.model)
        for name, value in positions.items():
            q[self._idx_q[name]] = value
        return q

    def columns(self, joints: Iterable[str]) -> list[int]:
        return [self._idx_v[j] for j in joints]

    def has_frame(self, name: str) -> bool:
        return self.model.existFrame(name)

    def carried_by(self, frame: str, joints: Iterable[str]) -> bool:
        """Whether any of ``joints`` moves ``frame`` (lies on its chain from the world)."""
        jid = self.model.frames[self.model.getFrameId(frame)].parentJoint
        chain = {self.model.names[j] for j in self.model.supports[jid]}
        return not chain.isdisjoint(joints)

    # --- functions over model and data -----------------------------------------------------------
    def frame_pose(self, q: np.ndarray, frame: str, body: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation of a frame (body, site or camera); ``body`` picks the body
        where a joint has the same name."""
        fid = self.model.getFrameId(frame, pin.FrameType.BODY) if body else self.model.getFrameId(frame)
        pin.forwardKinematics(self.model, self.data, q)
        M = pin.updateFramePlacement(self.model, self.data, fid)
        return M.translation.copy(), M.rotation.copy()

    def point(self, q: np.ndarray, frame: str, offset: np.ndarray | None = None) -> np.ndarray:
        """World position of a point fixed in a frame (offset in that frame's axes)."""
        p, R = self.frame_pose(q, frame)
        return p if offset is None else p + R @ np.asarray(offset, dtype=float)

    def jacobian(
        self, q: np.ndarray, frame: str, joints: Iterable[str], offset: np.ndarray | None = None
    ) -> np.ndarray:
        """6 x N world-aligned Jacobian (linear; angular) of a point fixed in a frame, over ``joints``.

        The linear rows give the velocity of the point itself, the angular rows the frame's angular
        velocity, both in world axes, as MuJoCo's mj_jacSite does.
        """
        fid = self.model.getFrameId(frame)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        J = pin.getFrameJacobian(self.model, self.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        if offset is not None:
            r = self.data.oMf[fid].rotation @ np.asarray(offset, dtype=float)
            J = J.copy()
            J[:3] += np.cross(J[3:].T, r).T  # v_point = v_frame + omega x r
        return J[:, self.columns(joints)]

    # --- perturbations (the believed model) ------------------------------------------------------
    def perturbed(
        self,
        joint_zero: Mapping[str, float] | None = None,
        link_length: Mapping[str, float] | None = None,
        frame_offsets: Mapping[str, pin.SE3] | None = None,
        joint_offsets: Mapping[str, pin.SE3] | None = None,
    ) -> Kinematics:
        """A copy with the given errors.

        joint_zero: radians added to a revolute joint's zero (believed FK(q) = true FK(q + offset)).
        link_length: metres added along the translation from a joint's parent to the joint.
        frame_offsets: right-multiplied onto a frame's placement (errors expressed in that frame).
        joint_offsets: left-multiplied onto a joint's placement (errors expressed in the parent frame).
        """
        model = self.model.copy()
        for name, d in (link_length or {}).items():
            jid = model.getJointId(name)
            M = model.jointPlacements[jid]
            t = M.translation
            model.jointPlacements[jid] = pin.SE3(M.rotation, t + d * t / np.linalg.norm(t))
        for name, dz in (joint_zero or {}).items():
            jid = model.getJointId(name)
            axis = _revolute_axis(model, jid)
            model.jointPlacements[jid] = model.jointPlacements[jid] * pin.SE3(
                pin.AngleAxis(dz, axis).matrix(), np.zeros(3)
            )
        for name, dM in (joint_offsets or {}).items():
            jid = model.getJointId(name)
            model.jointPlacements[jid] = dM * model.jointPlacements[jid]
        for name, dM in (frame_offsets or {}).items():
            f = model.frames[model.getFrameId(name)]
            f.placement = f.placement * dM
        return Kinematics(model)


def _parse_mjcf(path: str) -> pin.Model:
    """pinocchio's model of the first root body of an MJCF.

    The parser checks keyframes against its own model, which lacks the free disk (a second root body
    it does not read), so the keyframes are left out of what it sees.
    """
    tree = ElementTree.parse(path)
    root = tree.getroot()
    for key in root.findall("keyframe"):
        root.remove(key)
    with tempfile.TemporaryDirectory() as tmp:
        stripped = Path(tmp) / Path(path).name
        tree.write(stripped)
        return pin.buildModelFromMJCF(str(stripped))


def _revolute_axis(model: pin.Model, jid: int) -> np.ndarray:
    """The rotation axis of a revolute joint in its own frame."""
    j = model.joints[jid]
    short = j.shortname()
    for ax, name in zip(np.eye(3), ("RX", "RY", "RZ"), strict=True):
        if short.endswith(name):
            return ax
    if "RevoluteUnaligned" in short:
        return np.asarray(j.extract().axis, dtype=float)
    raise ValueError(f"joint {model.names[jid]} is not revolute ({short})")
