"""The arm's and heads' pinocchio kinematics built from the workcell's MJCF (the true model, as MuJoCo
compiles it); perturbing it into a believed model is :meth:`servo.kinematics.Kinematics.perturbed`.

Two things the parser does not give us are put back here: the pose of the root body under
<worldbody> (dropped by pinocchio's MJCF parser) and the cameras (not parsed at all), which become
frames in OpenCV axes.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin

from servo.kinematics import Kinematics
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


# --- construction ----------------------------------------------------------------------------
def kinematics_from_mjcf(mj_model: mujoco.MjModel, path: str = str(WORKCELL_XML)) -> Kinematics:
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
