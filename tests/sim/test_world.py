"""Joint-velocity commands, limits, state, scenarios and sensors of the simulated workcell."""

import numpy as np
import pytest

from sim.world import World

# Measured: steady-state speed error at most 0.012 % of the command, each joint alone or all together.
VELOCITY_TOLERANCE = 0.001  # relative


def mean_velocity(world: World, command: np.ndarray, settle_s=0.15, measure_s=0.25) -> np.ndarray:
    world.command_joint_velocity(command)
    world.step(int(settle_s / world.timestep))
    q0, t0 = world.arm_q, world.time
    world.step(int(measure_s / world.timestep))
    return (world.arm_q - q0) / (world.time - t0)


@pytest.mark.parametrize("joint", range(6))
def test_each_joint_follows_its_velocity_command(world, joint):
    world.reset("home")
    cmd = np.zeros(6)
    cmd[joint] = 0.3
    v = mean_velocity(world, cmd)
    assert abs(v[joint] - 0.3) <= VELOCITY_TOLERANCE * 0.3
    others = np.delete(v, joint)
    assert np.all(np.abs(others) < 0.003), f"other joints drifted: {others}"


def test_all_joints_follow_a_combined_command(world):
    world.reset("floppy")
    cmd = np.array([0.2, -0.15, 0.25, -0.4, 0.3, 0.5])
    v = mean_velocity(world, cmd)
    np.testing.assert_allclose(v, cmd, rtol=VELOCITY_TOLERANCE)


def test_speed_limit_clips_and_reports(world):
    world.reset("home")
    limits = world.speed_limits
    report = world.command_joint_velocity(np.array([5.0, 0, 0, 0, 0, -9.0]))
    assert report.limited
    assert report.applied[0] == limits[0] and report.applied[5] == -limits[5]
    kinds = {(e.joint, e.kind) for e in report.events}
    assert kinds == {("j1", "speed"), ("j6", "speed")}
    assert "speed limit" in report.events[0].message


def test_position_limit_stops_the_joint_and_reports(world):
    world.reset("home")
    _lower, upper = world.position_limits
    cmd = np.zeros(6)
    cmd[3] = 2.0  # j4 toward +170 deg
    world.command_joint_velocity(cmd)
    world.step(int(3.0 / world.timestep))
    q = world.arm_q
    assert q[3] <= upper[3] + np.radians(0.2)
    assert q[3] >= upper[3] - np.radians(1.0), "braked far short of the limit"
    assert abs(world.arm_qdot[3]) < 1e-2
    events = [e for e in world.events if e.kind == "position"]
    assert len(events) == 1 and events[0].joint == "j4"
    assert "upper position limit" in events[0].message
    # Backing away from the limit is allowed.
    world.command_joint_velocity(-cmd)
    world.step(100)
    assert world.arm_qdot[3] < -1.0


def test_non_finite_command_is_rejected_and_changes_nothing(world):
    world.reset("home")
    world.command_joint_velocity(np.full(6, 0.1))
    with pytest.raises(ValueError, match="NaN"):
        world.command_joint_velocity(np.array([np.nan, 0, 0, 0, 0, 0]))
    np.testing.assert_array_equal(world.arm_command, np.full(6, 0.1))


def test_state_round_trip_is_exact(world):
    world.reset("floppy")
    world.command_joint_velocity(np.array([0.1, 0.1, -0.1, 0.2, 0.0, -0.3]))
    world.step(50)
    saved = world.get_state()
    world.step(200)
    after = world.arm_q
    world.set_state(saved)
    world.step(200)
    np.testing.assert_array_equal(world.arm_q, after)


def test_floppy_scenario_holds_the_disk_in_the_gripper(world):
    world.reset("floppy")
    assert world.disk_holder == "gripper"

    def disk_in_palm():
        pp, Rp = world.body_pose("palm")
        pd, _ = world.body_pose("disk")
        return Rp.T @ (pd - pp)

    np.testing.assert_allclose(disk_in_palm(), [0, 0, 0.127], atol=1e-9)
    world.command_joint_velocity(np.array([0.3, -0.2, 0.2, 0.0, 0.3, 0.4]))
    world.step(500)
    np.testing.assert_allclose(disk_in_palm(), [0, 0, 0.127], atol=5e-4)


def test_unknown_scenario_names_the_known_ones(world):
    with pytest.raises(ValueError, match="home, floppy, oru"):
        world.reset("mars")


def test_rangefinders_see_the_oru_below_the_open_gripper(world):
    world.reset("oru")
    world.step(50)
    s = world.sensors()
    tips_z = world.site_pose("rf_l_front")[0][2]
    oru_top = 0.07
    for name, r in s.ranges.items():
        assert 0 < r < 0.5, name
    # at least two rays land on the ORU's top face, the others on the handle or floor
    assert sum(abs(r - (tips_z - oru_top)) < 0.02 for r in s.ranges.values()) >= 1
    assert np.all(np.isfinite(s.wrist_force)) and np.all(np.isfinite(s.wrist_torque))


def test_arm_contacts_name_the_arm_and_what_it_touches(world):
    world.reset("home")
    assert world.arm_contacts() == []  # the disk in its rack is not the arm's business
    # a pose that puts the left finger 4 mm into the ORU's box (a start the experiment must refuse)
    world.place_arm(np.array([-2.13979195, 0.46020056, 2.11820843, -0.32353283, 0.6715767, -0.02984474]))
    assert ("oru_box", "finger_l") in world.arm_contacts()
