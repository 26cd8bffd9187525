"""The feature catalogue agrees with the workcell's geometry, and bad entries are refused with a reason."""

import itertools

import numpy as np
import pytest

from sim.catalogue import load_catalogue

REQUIRED = [
    "disk.corner.lead_a",
    "disk.corner.lead_b",
    "disk.corner.trail_a",
    "disk.corner.trail_b",
    "drive.edge.side_front_left",
    "drive.edge.side_front_right",
    "drive.slot.edge",
    "drive.slot.line",
    "drive.slot.end_left",
    "oru.marking.l1",
    "oru.marking.l2",
    "oru.handle.centre",
    "gripper.horizon",
    "gripper.gap_centre",
    "gripper.tool",
]


def box_vertices(model, geom):
    size = model.geom_size[geom]
    R = np.zeros(9)
    from sim.mj import mujoco

    mujoco.mju_quat2Mat(R, model.geom_quat[geom])
    corners = np.array(list(itertools.product(*[(-s, s) for s in size])))
    return corners @ R.reshape(3, 3).T + model.geom_pos[geom]


def test_catalogue_has_what_the_operations_need(catalogue, world):
    for label in REQUIRED:
        assert label in catalogue.features
    targets = catalogue.of_kind("target")
    ids = [t.target_id for t in targets]
    assert len(targets) >= 8 and len(set(ids)) == len(ids)
    for f in catalogue:
        world.model.body(f.body)  # raises if the body does not exist


def test_every_corner_is_a_vertex_of_its_body(catalogue, world):
    m = world.model
    for f in catalogue.of_kind("corner"):
        b = m.body(f.body).id
        verts = np.vstack([box_vertices(m, g) for g in range(m.ngeom) if m.geom_bodyid[g] == b and m.geom_type[g] == 6])
        assert np.min(np.linalg.norm(verts - f.points[0], axis=1)) < 1e-9, f.label


def test_every_target_centre_is_the_centre_of_its_marker_face(catalogue, world):
    m = world.model
    for f in catalogue.of_kind("target"):
        g = m.geom(f"target_{f.target_id}").id
        assert m.geom_bodyid[g] == m.body(f.body).id
        face = m.geom_pos[g] + np.array([0, 0, m.geom_size[g][2]])
        np.testing.assert_allclose(face, f.points[0], atol=1e-12)
        assert 0.75 * 2 * m.geom_size[g][0] == pytest.approx(f.size)


@pytest.mark.parametrize(
    ("entry", "reason"),
    [
        ('label = "x"\nkind = "corner"\nbody = "disk"', "a corner needs point"),
        ('label = "x"\nkind = "blob"\nbody = "disk"\npoint = [0, 0, 0]', "kind 'blob' is not one of"),
        ('label = "x"\nkind = "line"\nbody = "disk"\npoint = [0, 0, 0]\ndirection = [0, 0, 0]', "zero length"),
        ('label = "x"\nkind = "edge"\nbody = "disk"\nends = [[0, 0, 0]]', "ends must be (2, 3)"),
        ('label = "x"\nkind = "point"\nbody = "disk"\npoint = [0, 0, 0]\ncolour = "red"', "unknown keys colour"),
    ],
)
def test_malformed_entries_are_refused_with_their_reason(tmp_path, entry, reason):
    path = tmp_path / "features.toml"
    path.write_text("[[feature]]\n" + entry + "\n")
    with pytest.raises(ValueError) as exc:
        load_catalogue(path)
    assert reason in str(exc.value) and "feature #1" in str(exc.value)
