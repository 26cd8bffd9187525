"""The local predictive model: its robot and cameras are the believed ones, its preview predicts where
the remote ends, and telemetry is compared with its prediction and re-syncs it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from servo.fixture import PLATE
from sim.calibration import CalibrationError
from sim.experiment import spec
from sim.link.channel import LinkSettings
from sim.linked import LinkedSites
from sim.local import LocalModel, drift_between
from sim.meters import feature_world
from sim.render import mujoco_camera
from sim.world import ARM_JOINTS
from tracking.targets import TargetDetector


def test_the_model_renders_what_the_believed_cameras_would_see(ex, start, believed):
    ex.reset(start)
    local = LocalModel(believed)
    joints = ex.site(believed).encoders()
    local.sync(joints)
    det = TargetDetector()
    for cam in ("ext_left", "ext_right"):
        seen = {d.target_id: d.centre for d in det.detect(local.renderer.render(local.world.data, cam))}
        ids = sorted(t for t in seen if t >= 10)
        assert len(ids) >= 6
        centres = np.array([feature_world(local.world, ex.catalogue.target(t))[0][0] for t in ids])
        measured = np.array([seen[t] for t in ids])
        # the believed camera's projection of the model's own targets lands on the rendered ones ...
        err = np.linalg.norm(believed.camera(cam, joints).project(centres) - measured, axis=1)
        assert np.median(err) < 0.3 and err.max() < 1.0
        # ... and the nominal camera's does not: the model's cameras were really moved
        nominal = mujoco_camera(ex.world.model, ex.world.data, cam).project(centres)
        assert np.median(np.linalg.norm(nominal - measured, axis=1)) > 5.0


def test_the_models_robot_is_the_believed_robot(ex, start, believed):
    """Its forward kinematics is the believed chain's (checked with pinocchio), joint zeros and all,
    and the remote's world is not touched by it."""
    ex.reset(start)
    before = ex.renderer.render(ex.world.data, "ext_left").copy()
    local = LocalModel(believed)
    kin, true_kin = believed.kinematics, ex.truth.kinematics
    rng = np.random.default_rng(4)
    for _ in range(4):
        q = np.clip(start + rng.uniform(-0.15, 0.15, len(ARM_JOINTS)), *ex.world.position_limits)
        joints = ex.site(believed).encoders() | dict(zip(ARM_JOINTS, q.tolist(), strict=True))
        local.sync(joints)
        for body in ("link3", "palm", "tool_plate", "finger_l"):
            p, R = local.world.body_pose(body)
            pb, Rb = kin.frame_pose(kin.q(joints), body, body=True)
            assert np.abs(p - pb).max() < 1e-9 and np.abs(R - Rb).max() < 1e-9
        pt, _ = true_kin.frame_pose(true_kin.q(joints), "palm", body=True)
        assert 1000 * np.linalg.norm(local.world.body_pose("palm")[0] - pt) > 3.0  # not the true chain
    assert np.array_equal(ex.renderer.render(ex.world.data, "ext_left"), before)
    local.close()


def test_changing_the_believed_joint_zeros_moves_the_hand_in_the_models_image(ex, start, believed):
    ex.reset(start)
    joints = ex.site(believed).encoders()
    det = TargetDetector()
    seen = []
    for err in (CalibrationError.sample(0), replace(CalibrationError.sample(0), joint_zero={})):
        local = LocalModel(err.believed(ex.truth))
        local.sync(joints)
        image = local.renderer.render(local.world.data, "ext_left")
        seen.append({d.target_id: d.centre for d in det.detect(image) if d.target_id in PLATE.values()})
        local.close()
    assert set(seen[0]) == set(seen[1]) == set(PLATE.values())
    moved = [np.linalg.norm(seen[0][t] - seen[1][t]) for t in PLATE.values()]
    assert min(moved) > 3.0  # px: 1 degree at each joint moves the hand's targets in the model's image


def test_the_preview_predicts_where_the_remote_ends_up_to_the_believed_robots_error(ex, start):
    """World matching the model, believed calibration 3 deg / 30 mm / 10 % off in the cameras and 1 deg
    in every joint's zero: both servo on their own images, and image-level servoing ends both where their
    own robot puts the plate on the goal. The cameras' errors leave no trace; the joint zeros' do, and
    the model ends where its believed robot reaches the remote's pose: the joints less the zeros."""
    err = CalibrationError.sample(0)
    believed = err.believed(ex.truth)
    ex.reset(start)
    local = LocalModel(believed, uplink_delay_s=1.5)
    ls = LinkedSites(ex.world, believed, LinkSettings.symmetric(1.5), renderer=ex.renderer, local=local)
    assert ls.run_until(lambda: local.synced, 5.0)
    before = local.joints()
    preview = local.preview(spec("insertion"))
    assert preview.result.status == "converged", preview.result.reason
    assert local.joints() == before  # the preview put the model back
    op = ls.dispatch(spec("insertion"))
    assert ls.run_until(lambda: ls.ground.result(op) is not None and local.last_result is not None, 60.0)
    remote = ls.ground.result(op)
    assert remote["status"] == "converged" and local.last_result.status == "converged"
    # believed FK(q) = true FK(q + zero): the believed robot reaches the remote's pose at q - zero
    expected = {j: v - err.joint_zero.get(j, 0.0) for j, v in remote["joints"].items()}
    for end in (local.last_joints, preview.joints):
        off = drift_between(believed, end, expected)
        assert off.max_mm < 1.0 and off.max_deg < 0.3, off
    assert drift_between(believed, local.last_joints, remote["joints"]).max_mm > 3.0  # and that is seen
    # along the way the prediction was compared with every telemetry message
    assert len(local.drifts) > 20


def test_telemetry_that_disagrees_is_measured_and_the_model_re_synced(ex, start, believed):
    ex.reset(start)
    local = LocalModel(believed, uplink_delay_s=0.5)
    ls = LinkedSites(ex.world, believed, LinkSettings.symmetric(0.5), renderer=ex.renderer, local=local)
    assert ls.run_until(lambda: local.synced, 3.0)
    ls.run_for(2.0)  # a round trip of history, so there is a prediction for each telemetry time
    assert local.drifts[-1].max_mm < 0.05  # both at rest, in agreement
    plate0 = ex.world.body_pose("tool_plate")[0]
    q = ex.world.arm_q.copy()
    q[0] += 0.02  # something the model was not told of moves the remote's arm (about 10 mm at the plate)
    ex.world.place_arm(q)
    moved_mm = 1000 * np.linalg.norm(ex.world.body_pose("tool_plate")[0] - plate0)
    n = len(local.drifts)
    assert ls.run_until(lambda: len(local.drifts) > n and local.drifts[-1].mm["tool_plate"] > 1.0, 3.0)
    assert local.drifts[-1].mm["tool_plate"] == pytest.approx(moved_mm, rel=0.05)
    ls.run_for(2.0)
    assert local.drifts[-1].max_mm < 0.05  # re-synced
    assert np.abs(local.world.arm_q - ex.world.arm_q).max() < 1e-4
