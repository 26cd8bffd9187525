"""Robot and camera-head kinematics with pinocchio: the model a controller moves the arm with.

Like pinocchio itself: the model is immutable, the scratch data separate, and the functions work on the
pair. A believed model is a copy with its joint placements perturbed (joint zero offsets, link lengths,
camera mounts). Building the model from the workcell's MJCF is the simulator's job
(``sim.kinematics.kinematics_from_mjcf``); nothing here knows of MuJoCo.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np
import pinocchio as pin


class Kinematics:
    """Forward kinematics and Jacobians of points on the arm and of the cameras, for one parameter set."""

    def __init__(self, model: pin.Model) -> None:
        self.model = model
        self.data = model.createData()
        # the joint vectors the scratch data holds the frames' placements, and the joint Jacobians, of:
        # a cycle asks for several frames and Jacobians at one joint vector, computed once
        self._placed_q: np.ndarray | None = None
        self._jacobians_q: np.ndarray | None = None
        self.joint_names: tuple[str, ...] = tuple(model.names[1:])
        self._idx_q = {n: model.joints[model.getJointId(n)].idx_q for n in self.joint_names}
        self._idx_v = {n: model.joints[model.getJointId(n)].idx_v for n in self.joint_names}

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

    def carried_by(self, frame: str, joints: Iterable[str]) -> bool:
        """Whether any of ``joints`` moves ``frame`` (lies on its chain from the world)."""
        jid = self.model.frames[self.model.getFrameId(frame)].parentJoint
        chain = {self.model.names[j] for j in self.model.supports[jid]}
        return not chain.isdisjoint(joints)

    # --- functions over model and data -----------------------------------------------------------
    def _placed(self, q: np.ndarray, jacobians: bool = False) -> None:
        """The data at ``q``: every frame's placement, and the joint Jacobians when asked for; computed
        only when the data holds another joint vector."""
        if jacobians:
            if self._jacobians_q is None or not np.array_equal(q, self._jacobians_q):
                pin.computeJointJacobians(self.model, self.data, q)  # forward kinematics included
                pin.updateFramePlacements(self.model, self.data)
                self._jacobians_q = self._placed_q = np.array(q, float)
        elif self._placed_q is None or not np.array_equal(q, self._placed_q):
            pin.forwardKinematics(self.model, self.data, q)
            pin.updateFramePlacements(self.model, self.data)
            self._placed_q, self._jacobians_q = np.array(q, float), None

    def frame_pose(self, q: np.ndarray, frame: str, body: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation of a frame (body, site or camera); ``body`` picks the body
        where a joint has the same name."""
        fid = self.model.getFrameId(frame, pin.FrameType.BODY) if body else self.model.getFrameId(frame)
        self._placed(q)
        M = self.data.oMf[fid]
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
        self._placed(q, jacobians=True)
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


def solve_ik(
    kin: Kinematics,
    q0: np.ndarray,
    frame: str,
    pos: np.ndarray,
    R: np.ndarray,
    joints: tuple[str, ...],
    iters: int = 200,
) -> np.ndarray | None:
    """The ``joints`` putting ``frame`` at (pos, R), by damped least squares from q0; None if unreached."""
    q = np.asarray(q0, float).copy()
    cols = kin.columns(joints)
    for _ in range(iters):
        full = kin.q(dict(zip(joints, q, strict=True)))
        p, Rc = kin.frame_pose(full, frame)
        err = np.concatenate([pos - p, pin.log3(R @ Rc.T)])
        if np.linalg.norm(err[:3]) < 1e-7 and np.linalg.norm(err[3:]) < 1e-7:
            return q
        J = kin.jacobian(full, frame, joints)
        q = q + J.T @ np.linalg.solve(J @ J.T + 1e-6 * np.eye(6), err)
        q = np.clip(q, kin.model.lowerPositionLimit[cols], kin.model.upperPositionLimit[cols])
    return None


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
