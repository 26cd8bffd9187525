"""Task encodings, the control law and shared control, on a synthetic rig with exact measurements."""

import numpy as np
import pytest
from pinocchio import skew

from servo.camera import Intrinsics, PinholeCamera, look_at
from servo.control import Monitor, PIRegulator, pinv_rows, twist_to_joints
from servo.geometry import E_matrix, h
from servo.tasks import Measurement, PointOnLine, PointToPoint, Rig, alignment_4dof, regulator_6dof

K = Intrinsics.from_fovy(50.0, 640, 480)
C1, C2 = np.array([-0.2, -0.42, 0.5]), np.array([0.2, -0.42, 0.5])
AIM = np.array([0.0, -0.1, 0.25])
RIG = Rig((PinholeCamera(K, look_at(C1, AIM), C1), PinholeCamera(K, look_at(C2, AIM), C2)))
ORIGIN = np.array([0.0, -0.08, 0.3])
ROBOT = {"P": np.array([0.01, -0.15, 0.28]), "R": np.array([0.01, -0.126, 0.312]), "S": np.array([0.05, -0.15, 0.28])}
L = (np.array([0.0, -0.16, 0.30]), np.array([0.0, 0.6, 0.8]))
M = (np.array([0.0, -0.16, 0.30]), np.array([1.0, -0.6, -0.8]) / np.sqrt(2.0))
Q = np.array([0.0, -0.16, 0.30])
# swapped roles: scene points near the hand's line H through P and R
SCENE = {"A": np.array([0.012, -0.19, 0.24]), "B": np.array([0.006, -0.09, 0.36])}


def rigid_motion(twist, dt=1.0):
    """Translation and rotation of a small rigid motion (twist about ORIGIN for dt), by Rodrigues."""
    v, w = twist[:3] * dt, twist[3:] * dt
    th = np.linalg.norm(w)
    if th < 1e-15:
        return v, np.eye(3)
    return v, np.eye(3) + np.sin(th) / th * skew(w) + (1 - np.cos(th)) / th**2 * skew(w) @ skew(w)


def moved(twist, dt=1.0):
    """The robot points after a small rigid motion (twist about ORIGIN for dt)."""
    v, Rm = rigid_motion(twist, dt)
    return {k: ORIGIN + v + Rm @ (p - ORIGIN) for k, p in ROBOT.items()}


def measure(robot, rig=RIG):
    m = Measurement()
    for k, p in {**robot, "Q": Q, **SCENE}.items():
        m.points[k] = tuple(c.project(p[None])[0] for c in rig.cams)
    m.lines["L"] = tuple(h(c, *L) for c in rig.cams)
    m.lines["H"] = tuple(h(c, robot["P"], robot["R"] - robot["P"]) for c in rig.cams)
    m.lines["M"] = tuple(h(c, *M) for c in rig.cams)
    return m


TASKS = [
    PointToPoint("P", "Q"),
    PointOnLine("P", "L"),
    alignment_4dof("P", "R", "L"),
    regulator_6dof("P", "R", "S", "L", "M"),
    PointOnLine("A", "H", through=("P", "R")),
    alignment_4dof("A", "B", "H", hand_lines={"H": ("P", "R")}),
]


@pytest.mark.parametrize("task", TASKS, ids=lambda t: t.describe())
def test_task_jacobian_matches_finite_differences_of_the_image_error(task):
    J = task.jacobian(measure(ROBOT), RIG, ORIGIN)
    eps = 1e-6
    # positioning: E is held where the point is (at the goal p = q, so its own variation drops out)
    rig = None if isinstance(task, PointToPoint) else RIG
    num = np.column_stack(
        [
            (task.error(measure(moved(d)), rig) - task.error(measure(moved(-d)), rig)) / (2 * eps)
            for d in np.eye(6) * eps
        ]
    )
    if rig is None:
        num = E_matrix(*RIG.cams, ROBOT["P"]) @ num
    assert np.allclose(J, num, rtol=1e-5, atol=1e-3)
    assert J.shape == (task.dof, 6)


def carried(twist, dt=1.0):
    """The rig after the same rigid motion as the hand: a rig the manipulator carries."""
    v, Rm = rigid_motion(twist, dt)
    cams = tuple(PinholeCamera(c.intrinsics, Rm @ c.R, ORIGIN + v + Rm @ (c.c - ORIGIN)) for c in RIG.cams)
    return Rig(cams, on_hand=True)


@pytest.mark.parametrize("task", TASKS, ids=lambda t: t.describe())
def test_task_jacobian_on_a_rig_the_hand_carries_matches_finite_differences(task):
    """With the cameras on the hand the hand's features stand still in the images and the scene's
    move: the Jacobian is the other half of the same expression, with the opposite sign."""
    rig = carried(np.zeros(6))
    J = task.jacobian(measure(ROBOT, rig), rig, ORIGIN)
    eps = 1e-6
    E_rig = None if isinstance(task, PointToPoint) else rig
    num = np.column_stack(
        [
            (task.error(measure(moved(d), carried(d)), E_rig) - task.error(measure(moved(-d), carried(-d)), E_rig))
            / (2 * eps)
            for d in np.eye(6) * eps
        ]
    )
    if E_rig is None:
        num = E_matrix(*rig.cams, ROBOT["P"]) @ num
    assert np.allclose(J, num, rtol=1e-5, atol=1e-3)
    assert np.abs(num).max() > 10.0  # the scene's features do move in the carried cameras


def test_the_6dof_regulator_is_full_rank_and_the_alignment_leaves_two_free():
    assert np.linalg.matrix_rank(regulator_6dof("P", "R", "S", "L", "M").jacobian(measure(ROBOT), RIG, ORIGIN)) == 6
    J = alignment_4dof("P", "R", "L").jacobian(measure(ROBOT), RIG, ORIGIN)
    assert np.linalg.matrix_rank(J) == 4


def test_shared_control_moves_only_the_free_degrees_of_freedom():
    task = alignment_4dof("P", "R", "L")
    m = measure(ROBOT)
    J = task.jacobian(m, RIG, ORIGIN)
    reg = PIRegulator(k2=0.0, max_linear=10.0, max_angular=10.0)
    u_op = np.array([0.01, 0.02, -0.01, 0.1, -0.05, 0.02])
    u = reg(np.zeros(4), J, 0.04, operator=u_op)
    assert np.linalg.norm(u) > 1e-3  # the operator's command does something...
    assert np.abs(J @ u).max() < 1e-9  # ...and nothing the task constrains moves
    N = np.eye(6) - pinv_rows(J) @ J  # the null space the law puts the operator's command in
    assert np.allclose(N @ N, N) and np.linalg.matrix_rank(N, tol=1e-6) == 2


def test_a_line_along_the_baseline_is_rejected_with_the_reason():
    along = (Q, C2 - C1)
    m = measure(ROBOT)
    m.lines["L"] = tuple(h(c, *along) for c in RIG.cams)
    why = PointOnLine("P", "L").check(m, RIG)
    assert why and "parallel to the camera baseline" in why and "pick another edge" in why


def test_coincident_points_on_one_line_are_rejected_with_the_reason():
    robot = dict(ROBOT)
    robot["R"] = robot["P"] + np.array([0.0005, 0.0, 0.0])
    why = alignment_4dof("P", "R", "L").check(measure(robot), RIG)
    assert why and "P and R coincide in the left image" in why and "undefined" in why


def test_pi_law_converges_a_miscalibrated_loop_to_zero_image_error():
    """Integrate the loop with a wrong Jacobian (cameras 3 deg off): it still goes to zero error."""
    bad = Rig(
        tuple(
            PinholeCamera(
                Intrinsics.from_fovy(46.0, 640, 480),
                c.R
                @ look_at(np.zeros(3), [0.05, 0, 1], up=(0, -1, 0)).T
                @ look_at(np.zeros(3), [0, 0, 1], up=(0, -1, 0)),
                c.c + 0.03,
            )
            for c in RIG.cams
        )
    )
    task = regulator_6dof("P", "R", "S", "L", "M")
    reg = PIRegulator()
    global ROBOT
    saved = dict(ROBOT)
    try:
        e0 = np.abs(task.error(measure(ROBOT), RIG)).max()
        for _ in range(800):
            m = measure(ROBOT)
            u = reg(task.error(m, bad), task.jacobian(m, bad, ORIGIN), 0.04)
            ROBOT = moved(u, 0.04)
        assert e0 > 20.0 and np.abs(task.error(measure(ROBOT), RIG)).max() < 0.01
    finally:
        ROBOT = saved


def test_pseudo_inverse_is_a_right_inverse():
    J = np.random.default_rng(0).normal(size=(4, 6))
    assert np.allclose(J @ pinv_rows(J), np.eye(4))
    w = np.array([1, 1, 1, 0.1, 0.1, 0.1])
    assert np.allclose(J @ pinv_rows(J, weights=w), np.eye(4))


def test_pseudo_inverse_of_more_constraints_than_directions_is_least_squares():
    """Eight rows (four image points) on six directions: J J^T is singular, J+ is (J^T J)^-1 J^T, and
    the PI law's step is the least-squares twist, noise-free when the error is consistent."""
    rng = np.random.default_rng(1)
    J = rng.normal(size=(8, 6))
    w = np.array([1, 1, 1, 0.1, 0.1, 0.1])
    assert np.allclose(pinv_rows(J, weights=w), np.linalg.solve(J.T @ J, J.T))
    assert np.allclose(pinv_rows(J, weights=w) @ J, np.eye(6))
    twist = rng.normal(size=6) * 0.01
    u = PIRegulator(k1=1.0, k2=0.0, max_linear=1.0, max_angular=1.0)(J @ twist, J, 0.04)
    assert np.allclose(u, -twist)


def test_joints_at_their_limits_are_held_and_reported():
    J = np.random.default_rng(1).normal(size=(6, 6))
    lo, hi = -np.ones(6), np.ones(6)
    q = np.zeros(6)
    q[2] = 0.99  # within the margin of its upper limit
    twist = J @ np.array([0, 0, 1.0, 0, 0, 0])  # asks joint 3 to go up
    qd = twist_to_joints(J, twist, q, lo, hi)
    assert qd[2] == 0.0
    # the other five re-solved without it (damped least squares over their columns)
    rest = [0, 1, 3, 4, 5]
    Ja = J[:, rest]
    assert np.allclose(qd[rest], Ja.T @ np.linalg.solve(Ja @ Ja.T + 0.01**2 * np.eye(6), twist))


def test_monitor_reports_each_outcome_in_a_sentence():
    m = Monitor(tolerance_px=0.5, settle_cycles=3, timeout_s=10, stall_s=2)
    assert [m.update(np.array([e]), t) for t, e in enumerate([5.0, 0.4, 0.3, 0.2])][-1] == "converged"
    m = Monitor()
    m.update(np.array([10.0]), 0.0)
    assert m.update(np.array([40.0]), 0.1).startswith("diverged")
    m = Monitor(stall_s=1.0)
    m.update(np.array([3.0]), 0.0)
    assert m.update(np.array([3.0]), 1.5).startswith("stalled")
    m = Monitor(timeout_s=1.0, stall_s=5.0)
    out = [m.update(np.array([5.0 - t]), t) for t in (0.0, 0.5, 1.2)]
    assert out[-1].startswith("timed out")


def test_monitor_with_a_mean_tolerance_waits_for_the_mean_not_the_first_quiet_window():
    """Jittery features (edge meets): every sample under the tolerance is not yet the goal; the
    window's mean is what the pose follows, so convergence waits for it, and a quiet mean that stands
    still is a stall."""
    rng = np.random.default_rng(0)
    jitter = lambda: rng.uniform(-0.15, 0.15, 6)  # noqa: E731
    plain = Monitor(tolerance_px=0.4, settle_cycles=8)
    meaned = Monitor(tolerance_px=0.4, settle_cycles=8, mean_tolerance_px=0.05)
    bias = np.array([0.2, -0.2, 0.1, 0.0, 0.0, 0.2])  # the servo still 0.2 px from its goal
    t = 0.0
    for _ in range(8):
        e, t = bias + jitter(), t + 0.1
        out_plain, out_meaned = plain.update(e, t), meaned.update(e, t)
    assert out_plain == "converged" and out_meaned is None
    for _ in range(8):  # the regulator has taken the bias out: only the jitter is left
        e, t = jitter() * 0.3, t + 0.1
        out_meaned = meaned.update(e, t)
    assert out_meaned == "converged"
    # jitter over the sample bound never converges, whatever the mean
    loose = Monitor(tolerance_px=0.4, settle_cycles=8, mean_tolerance_px=0.2, stall_s=100)
    assert all(loose.update(np.full(6, 0.5 if i % 2 else -0.5), 0.1 * i) is None for i in range(40))
    m = Monitor(tolerance_px=0.4, settle_cycles=8, stall_s=1.0, mean_tolerance_px=0.05)
    outs = [m.update(bias + jitter() * 0.1, 0.1 * i) for i in range(30)]
    stalled = [o for o in outs if o]
    assert stalled and stalled[0].startswith("stalled: the image error's mean over 8 cycles stayed at 0.2")


def test_a_line_built_through_two_points_is_triangulated_through_them():
    """The floppy's M, the slot's line raised, seen by the external pair with the believed rig's errors:
    its back-projected planes are 10-12 degrees apart, so their intersection runs 4 to 52 cm from the
    points the line was drawn through (calibration seeds 1, 2, 3, 5, 7); a line the measurement says was
    built through two points is put through their triangulations instead."""
    from app.session.truth import feature_world
    from sim.calibration import CalibrationError, CalibrationErrorMagnitudes, true_calibration
    from sim.catalogue import load_catalogue
    from sim.world import World

    w = World()
    w.reset("floppy")
    truth = true_calibration(w.model)
    names = truth.kinematics.joint_names
    enc = dict(zip(names, w.joint_positions(names).tolist(), strict=True))
    cat = load_catalogue()
    X = [feature_world(w, cat[k])[0][0] + [0.0, 0.0, 0.01] for k in ("drive.slot.end_right", "drive.slot.end_left")]
    rig = Rig(
        tuple(
            CalibrationError.sample(3, CalibrationErrorMagnitudes()).believed(truth).camera(c, enc)
            for c in ("ext_left", "ext_right")
        )
    )
    uv = [[truth.camera(c, enc).project(x[None])[0] for c in ("ext_left", "ext_right")] for x in X]
    lines = tuple(np.cross([*uv[0][i], 1.0], [*uv[1][i], 1.0]) for i in range(2))
    m = Measurement({"a": tuple(uv[0]), "b": tuple(uv[1])}, {"M": lines})
    A, B = rig.point(m, "a"), rig.point(m, "b")

    def miss(P, Q):  # how far the believed points lie from the line through P and Q
        d = (Q - P) / np.linalg.norm(Q - P)
        return max(np.linalg.norm(np.cross(x - P, d)) for x in (A, B))

    planes = miss(*rig.built_line_points(m, "M"))
    m2 = Measurement(m.points, m.lines, through={"M": ("a", "b")})
    assert miss(*rig.built_line_points(m2, "M")) < 1e-9
    assert planes > 0.01, planes  # 18 cm for this seed
