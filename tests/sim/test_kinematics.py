"""pinocchio built from the MJCF against MuJoCo itself."""

import numpy as np
import pytest

from sim.kinematics import kinematics_from_mjcf
from sim.mj import mujoco
from sim.render import CAMERA_NAMES, mujoco_camera
from sim.world import ARM_JOINTS, HEAD_JOINTS

SITES = ("tool", "ft", "rf_l_front", "rf_l_back", "rf_r_front", "rf_r_back")


@pytest.fixture(scope="module")
def kin(world):
    return kinematics_from_mjcf(world.model)


def set_random(world, kin, rng):
    m, d = world.model, world.data
    values = {}
    for name in kin.joint_names:
        lo, hi = m.jnt_range[m.joint(name).id]
        values[name] = rng.uniform(lo, hi)
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = values[name]
    mujoco.mj_forward(m, d)
    return kin.q(values)


def test_joint_set_covers_arm_heads_and_fingers(kin):
    assert set(ARM_JOINTS) | set(HEAD_JOINTS) <= set(kin.joint_names)


def test_forward_kinematics_and_jacobians_equal_mj_jacsite(world, kin, rng):
    m, d = world.model, world.data
    cols = [m.jnt_dofadr[m.joint(j).id] for j in ARM_JOINTS]
    worst_p = worst_J = 0.0
    for _ in range(40):
        q = set_random(world, kin, rng)
        for site in SITES:
            jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
            mujoco.mj_jacSite(m, d, jp, jr, m.site(site).id)
            J = kin.jacobian(q, site, ARM_JOINTS)
            worst_J = max(worst_J, np.abs(J - np.vstack([jp, jr])[:, cols]).max())
            p, R = kin.frame_pose(q, site)
            worst_p = max(
                worst_p, np.abs(p - d.site(site).xpos).max(), np.abs(R - d.site(site).xmat.reshape(3, 3)).max()
            )
    assert worst_p < 1e-9
    assert worst_J < 1e-9


def test_jacobian_of_an_offset_point_equals_mj_jac(world, kin, rng):
    m, d = world.model, world.data
    cols = [m.jnt_dofadr[m.joint(j).id] for j in ARM_JOINTS]
    offset = np.array([0.01, -0.02, 0.03])
    for _ in range(10):
        q = set_random(world, kin, rng)
        s = d.site("tool")
        point = s.xpos + s.xmat.reshape(3, 3) @ offset
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jp, jr, point, m.site_bodyid[m.site("tool").id])
        J = kin.jacobian(q, "tool", ARM_JOINTS, offset=offset)
        np.testing.assert_allclose(J, np.vstack([jp, jr])[:, cols], atol=1e-9)
        np.testing.assert_allclose(kin.point(q, "tool", offset), point, atol=1e-9)


def test_camera_frames_equal_mujoco_cameras(world, kin, rng):
    for _ in range(10):
        q = set_random(world, kin, rng)
        for name in CAMERA_NAMES:
            cam = mujoco_camera(world.model, world.data, name)
            c, R = kin.frame_pose(q, name)
            np.testing.assert_allclose(c, cam.c, atol=1e-9)
            np.testing.assert_allclose(R, cam.R, atol=1e-9)


ROOTED = """
<mujoco>
  <compiler angle="degree"/>
  <worldbody>
    <body name="root" pos="0.3 -0.2 0.5" euler="10 20 30">
      <body name="l1" pos="0 0 0.1">
        <joint name="a" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.02"/>
        <site name="tip" pos="0.05 0 0.2"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_root_body_pose_dropped_by_the_parser_is_put_back(tmp_path):
    path = tmp_path / "rooted.xml"
    path.write_text(ROOTED)
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    kin = kinematics_from_mjcf(m, str(path))
    for a in (-0.7, 0.0, 1.1):
        d.qpos[0] = a
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(kin.point(kin.q({"a": a}), "tip"), d.site("tip").xpos, atol=1e-12)
