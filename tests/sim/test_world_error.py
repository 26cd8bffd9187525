"""World error: exact magnitudes, reproducible, applied to the true world only."""

import numpy as np
import pinocchio as pin

from sim.meters import feature_world
from sim.world import World
from sim.world_error import WorldError, WorldErrorMagnitudes

MAG = WorldErrorMagnitudes(object_mm=12.0, object_deg=4.0, grasp_mm=3.0, grasp_deg=2.0)


def test_sampled_errors_have_the_stated_size_and_repeat_with_the_seed():
    a, b, c = WorldError.sample(4, MAG), WorldError.sample(4, MAG), WorldError.sample(5, MAG)
    for name, d in a.displacements.items():
        assert abs(1000 * np.linalg.norm(d.translation) - 12.0) < 1e-9 and d.translation[2] == 0
        assert abs(abs(np.degrees(d.yaw)) - 4.0) < 1e-12
        np.testing.assert_array_equal(d.translation, b.displacements[name].translation)
    assert not np.allclose(a.displacements["drive"].translation, c.displacements["drive"].translation)
    assert abs(1000 * np.linalg.norm(a.grasp_translation) - 3.0) < 1e-9 and a.grasp_translation[0] == 0


def test_world_error_moves_only_the_true_world(catalogue):
    err = WorldError.sample(9, MAG)
    nominal, true = World(), World(error=err)
    for w in (nominal, true):
        w.reset("floppy")
    for name in ("drive", "oru"):
        pn, Rn = nominal.body_pose(name)
        pt, Rt = true.body_pose(name)
        assert abs(1000 * np.linalg.norm(pt - pn) - 12.0) < 1e-9
        assert abs(np.degrees(np.linalg.norm(pin.log3(Rn.T @ Rt))) - 4.0) < 1e-9
    # catalogue features ride on their bodies
    slot_n, _ = feature_world(nominal, catalogue["drive.slot.end_left"])
    slot_t, _ = feature_world(true, catalogue["drive.slot.end_left"])
    assert np.linalg.norm(slot_t - slot_n) > 0.005
    # the nominal model itself was not touched
    fresh = World()
    np.testing.assert_array_equal(fresh.model.body_pos, nominal.model.body_pos)
    np.testing.assert_array_equal(fresh.model.eq_data, nominal.model.eq_data)


def test_grasp_offset_slips_the_disk_in_its_own_plane():
    err = WorldError.sample(2, MAG)
    nominal, true = World(), World(error=err)
    offsets = []
    for w in (nominal, true):
        w.reset("floppy")
        pp, Rp = w.body_pose("palm")
        pd, Rd = w.body_pose("disk")
        offsets.append((Rp.T @ (pd - pp), Rp.T @ Rd))
    (pn, Rn), (pt, Rt) = offsets
    np.testing.assert_allclose(1000 * np.linalg.norm(pt - pn), 3.0, atol=1e-6)
    assert abs(pt[0] - pn[0]) < 1e-12  # no motion across the disk's thickness
    rot = pin.log3(Rn.T @ Rt)
    assert abs(abs(np.degrees(rot[0])) - 2.0) < 1e-6 and np.allclose(rot[1:], 0, atol=1e-9)
