"""The guarded insertion's law on a point hand in a slot made of springs: it centres, gives way to the
walls, seats on the floor, and says why when it jams, passes its force limit or meets no seat."""

import numpy as np
import pytest

from servo.guarded import GuardedInsertion, InsertionPlan, insertion_axis
from servo.operation import CornerPoint, EdgeLine, OperationSpec, Towards, Vanishing

DT = 0.04
WALL_N_PER_M = 4000.0  # 4 N per mm into a wall


def _slot(depth_m=0.066, half_across=0.00275, half_along=0.003, tilt_deg=0.0, obstacle_at=None):
    """The environment's force on the hand's tip at p: a slot along -z (tilted about x by ``tilt_deg``)
    that starts at the origin, with walls across (y) and along (x) and a floor at ``depth_m``."""
    c, s = np.cos(np.radians(tilt_deg)), np.sin(np.radians(tilt_deg))
    R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])  # slot axes in the world

    def force(p):
        q = R.T @ p
        f = np.zeros(3)
        depth = -q[2]
        if depth > 0:  # inside: walls push back in
            for i, half in ((0, half_along), (1, half_across)):
                over = abs(q[i]) - half
                if over > 0:
                    f[i] -= np.sign(q[i]) * WALL_N_PER_M * over
            floor = depth_m if obstacle_at is None else obstacle_at
            if depth > floor:
                f[2] += WALL_N_PER_M * (depth - floor)
        return R @ f

    return force


def _run(plan, axis, force, p0=(0.0, 0.0, 0.0), steps=2000, lag=1.0):
    """The hand follows the twist (a fraction ``lag`` of it, as a robot with errors would)."""
    p, R = np.array(p0, float), np.eye(3)
    g = GuardedInsertion(plan, axis, p, R)
    for _ in range(steps):
        out = g.step(p, R, force(p))
        if isinstance(out, tuple):
            return out, g, p
        p = p + lag * out[:3] * DT
    return ("running", ""), g, p


def _axis(into=(0, 0, -1.0)):
    d = np.asarray(into, float) / np.linalg.norm(into)
    Q = np.zeros(3)
    got = insertion_axis(Q + 0.05 * d, d, Q, np.array([-0.096, 0, 0]), Q - 0.2 * d, np.array([0, -1.0, 0.5]))
    assert not isinstance(got, str), got
    return got


PLAN = InsertionPlan(travel_m=0.066, speed_m_s=0.01, seat_force_n=3.0, force_limit_n=15.0)


def test_the_axis_points_into_the_slot_towards_the_far_end_and_the_cameras():
    ax = _axis()
    assert np.allclose(ax.into, [0, 0, -1]) and np.allclose(ax.along, [-1, 0, 0])
    assert ax.across @ np.array([0, -1.0, 0.5]) > 0 and abs(ax.across @ ax.into) < 1e-12
    # L given either way round, the same axis
    flipped = insertion_axis(
        np.zeros(3),
        np.array([0, 0, 1.0]),
        np.zeros(3),
        np.array([-0.096, 0, 0]),
        np.array([0, 0, 0.2]),
        np.array([0, -1.0, 0.5]),
    )
    assert np.allclose(flipped.into, ax.into)


def test_an_axis_that_cannot_be_used_is_refused_with_the_reason():
    Q = np.zeros(3)
    down = np.array([0, 0, -1.0])
    # the hand level with the slot's end: not at the mouth
    r = insertion_axis(Q, down, Q, np.array([-0.096, 0, 0]), np.array([0.05, 0, 0]), np.array([0, -1.0, 0]))
    assert isinstance(r, str) and "not above the slot" in r
    # the other end straight down L: no direction along the slot
    r = insertion_axis(Q, down, Q, np.array([0, 0, -0.05]), np.array([0, 0, 0.2]), np.array([0, -1.0, 0]))
    assert isinstance(r, str) and "along L" in r


@pytest.mark.parametrize("tilt_deg", [0.0, 5.0])
def test_it_seats_under_the_force_limit_when_the_axis_is_off_by_a_few_degrees(tilt_deg):
    # the hand starts 6 mm above the mouth, over the slot's end and in the plane of its back wall; the
    # true slot is tilted from the believed axis and the robot does 90% of each command
    start = np.array([0.003, 0.00275, 0.006])
    plan = InsertionPlan(0.066, 0.00275, 0.003, 0.01, 3.0, 15.0)  # towards the cameras (-y), and Q2 (-x)
    (status, why), g, p = _run(plan, _axis(), _slot(0.060, tilt_deg=tilt_deg), start, lag=0.9)
    assert status == "converged", why
    assert g.state.peak_force_n < 15.0
    c, s = np.cos(np.radians(tilt_deg)), np.sin(np.radians(tilt_deg))
    depth = -(np.array([[1, 0, 0], [0, c, s], [0, -s, c]]) @ p)[2]
    assert 0.0599 <= depth <= 0.0612  # on the floor, pressed by no more than the seat force
    if tilt_deg:
        assert g.state.side_mm > 2.0  # the walls moved it across (5 mm over 60), not a lucky straight line


def test_an_obstacle_short_of_the_seat_is_a_jam():
    (status, why), g, _ = _run(PLAN, _axis(), _slot(obstacle_at=0.030))
    assert status == "failed" and why.startswith("jammed") and "short of the seat" in why
    assert 29.0 <= g.state.travel_mm <= 31.5


def test_a_hard_hit_stops_at_the_force_limit():
    stiff = PLAN.__class__(0.066, 0.0, 0.0, 0.01, 30.0, 15.0)  # a seat force the floor cannot give first
    (status, why), _, _ = _run(stiff, _axis(), _slot(0.060))
    assert status == "failed" and "over its 15 N limit" in why


def test_no_seat_where_one_should_be_stops_past_the_expected_travel():
    (status, why), g, _ = _run(PLAN, _axis(), _slot(depth_m=0.5))
    assert status == "failed" and why.startswith("no seat met")
    assert g.state.travel_mm <= 66 + 8 + 1


def test_the_plan_refuses_settings_that_cannot_be_run():
    assert "needs travel_mm" in InsertionPlan.from_extra({})
    assert "5 to 300 mm" in InsertionPlan.from_extra({"travel_mm": 2})
    assert "under the force limit" in InsertionPlan.from_extra({"travel_mm": 60, "seat_force_n": 20})
    assert "at most 10 mm" in InsertionPlan.from_extra({"travel_mm": 60, "centre_across_mm": 12})
    assert "unknown" in InsertionPlan.from_extra({"travel_mm": 60, "push": 1})
    spec = OperationSpec(
        "guarded-insertion",
        (
            EdgeLine("e1", (("ext_left", 1.0, 2.0, 90.0), ("ext_right", 1.0, 2.0, 90.0))),
            EdgeLine("e2", (("ext_left", 5.0, 2.0, 90.0), ("ext_right", 5.0, 2.0, 90.0))),
            CornerPoint("x", (("ext_left", 3.0, 2.0), ("ext_right", 3.0, 2.0))),
            CornerPoint("x2", (("ext_left", 9.0, 2.0), ("ext_right", 9.0, 2.0))),
            Vanishing("V", "e1", "e2"),
            Towards("L", "x", "V"),
        ),
        {"L": "L", "Q": "x", "Q2": "x2"},
        frame_id=1,
        extra={"travel_mm": 66, "speed_mm_s": 100},
    )
    assert any("speed_mm_s must be 1 to 30" in p for p in spec.problems())
    assert OperationSpec.from_message(spec.to_message()).extra == spec.extra  # the plan crosses the link
