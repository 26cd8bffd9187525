"""The stand-off point: exactly on its line in both images, its height only as good as the calibration."""

import cv2
import numpy as np

from app.session.constructions import evaluate
from servo.geometry import stand_off
from servo.operation import EdgeLine, Meet, OperationSpec, StandOff, Towards
from sim.calibration import CalibrationError, CalibrationErrorMagnitudes, true_calibration
from sim.world import World
from tracking.network import Value

RIG = ("ext_left", "ext_right")


def _rigs(seed: int = 3):
    w = World()
    w.reset("home")
    truth = true_calibration(w.model)
    believed = CalibrationError.sample(seed, CalibrationErrorMagnitudes()).believed(truth)
    names = truth.kinematics.joint_names
    enc = dict(zip(names, w.joint_positions(names).tolist(), strict=True))
    return [truth.camera(c, enc) for c in RIG], [believed.camera(c, enc) for c in RIG]


def _F(cams) -> np.ndarray:
    """The fundamental matrix as OpenCV finds it from points both true cameras see (no calibration in it)."""
    X = np.random.default_rng(0).uniform([-0.2, -0.2, 0.0], [0.2, 0.1, 0.3], (30, 3))
    F, _ = cv2.findFundamentalMat(cams[0].project(X), cams[1].project(X), cv2.FM_8POINT)
    return F


def _true_point(cams, p1, p2) -> np.ndarray:
    X = cv2.triangulatePoints(cams[0].projection_matrix, cams[1].projection_matrix, p1[:, None], p2[:, None])
    return (X[:3] / X[3]).ravel()


def test_the_stand_off_lies_on_the_true_line_whatever_the_believed_rig():
    true, believed = _rigs()
    X0, up = np.array([0.12, -0.04, 0.15]), np.array([0.02, 0.0, 1.0]) / np.hypot(0.02, 1.0)
    lines = tuple(c.project_line(X0, up) for c in true)
    x = tuple(c.project(X0[None])[0] for c in true)
    p1, p2 = stand_off(*believed, _F(true), lines, x, 0.010)
    X = _true_point(true, p1, p2)
    off_line = np.linalg.norm(np.cross(X - X0, up))
    assert off_line < 2e-5  # on the line to a few hundredths of a millimetre
    assert 0.006 < (X - X0) @ up < 0.014  # the height: the believed rig's, off by its error
    # the believed rig alone puts the point where it believes the height is: off the true line
    P = believed[0].projection_matrix, believed[1].projection_matrix
    Xb = cv2.triangulatePoints(*P, x[0][:, None], x[1][:, None])
    Xb = (Xb[:3] / Xb[3]).ravel() + 0.010 * up
    naive = _true_point(true, believed[0].project(Xb[None])[0], believed[1].project(Xb[None])[0])
    assert np.linalg.norm(np.cross(naive - X0, up)) > 50 * off_line


def test_a_line_along_the_epipolar_lines_has_no_stand_off():
    true, believed = _rigs()
    X0, along = np.array([0.0, -0.05, 0.15]), true[1].c - true[0].c  # the baseline's direction
    along = along / np.linalg.norm(along)
    lines = tuple(c.project_line(X0, along) for c in true)
    x = tuple(c.project(X0[None])[0] for c in true)
    got = stand_off(*believed, _F(true), lines, x, 0.010)
    assert isinstance(got, str) and ("epipolar" in got or "baseline" in got)


def test_the_session_refuses_a_stand_off_without_its_height_or_the_targets_epipolar_geometry():
    true, _ = _rigs()
    cams = dict(zip(RIG, true, strict=True))
    line = {c: Value("line", np.array([1.0, 0.0, -300.0])) for c in RIG}
    point = {c: Value("point", np.array([300.0, 200.0, 1.0])) for c in RIG}
    assert "height" in evaluate("stand-off", [line, point], cams, np.eye(3), None)
    assert "epipolar geometry" in evaluate("stand-off", [line, point], cams, None, 8.0)
    assert "height" in evaluate("stand-off", [line, point], cams, np.eye(3), 80.0)


def test_a_stand_off_crosses_the_link_and_its_height_is_checked():
    at = (("ext_left", 10.0, 20.0, 90.0), ("ext_right", 12.0, 21.0, 91.0))
    feats = (EdgeLine("a", at, 6), EdgeLine("b", at), Meet("X", "a", "b"), Towards("L", "X", "X"))
    spec = OperationSpec("positioning", (*feats, StandOff("Q", "L", "X", 0.008)), {"P": "X", "Q": "Q"}, frame_id=3)
    back = OperationSpec.from_message(spec.to_message())
    assert back.features == spec.features and back.features[0].search_px == 6
    low = OperationSpec("positioning", (*feats, StandOff("Q", "L", "X", 0.0002)), {"P": "X", "Q": "Q"}, frame_id=3)
    assert any("1 to 50 mm" in p for p in low.problems())
    high = OperationSpec(
        "positioning", (*feats, StandOff("Q", "L", "X", 0.008)), {"P": "X", "Q": "Q"}, frame_id=3, extra={"via_mm": 80}
    )
    assert any("via_mm must be 0 to 50 mm" in p for p in high.problems())
    none = OperationSpec("positioning", feats, {"P": "X", "Q": "X"}, frame_id=3, extra={"via_mm": 20})
    assert any("has none" in p for p in none.problems())


def test_the_epipolar_geometrys_own_error_at_the_base_point_is_taken_out():
    """F from noisy matches misses the base point's true match by some tenths of a pixel. The stand-off's
    match carries that miss over from the base point, a few pixels away, and stays on the true line;
    matched on its own epipolar line, as the base point's miss is not known, it leaves the line (the two
    images then show points of two different heights)."""
    true, believed = _rigs()
    X = np.random.default_rng(5).uniform([-0.2, -0.2, 0.0], [0.2, 0.1, 0.3], (12, 3))
    noise = np.random.default_rng(6).normal(0.0, 0.4, (2, 12, 2))
    F, _ = cv2.findFundamentalMat(true[0].project(X) + noise[0], true[1].project(X) + noise[1], cv2.FM_8POINT)
    X0, up = np.array([0.12, -0.04, 0.15]), np.array([0.02, 0.0, 1.0]) / np.hypot(0.02, 1.0)
    lines = tuple(c.project_line(X0, up) for c in true)
    x = tuple(c.project(X0[None])[0] for c in true)
    e = F @ np.array([*x[0], 1.0])
    miss = float(e @ [*x[1], 1.0]) / np.hypot(e[0], e[1])
    assert abs(miss) > 0.1  # the noise gave F an error worth taking out here
    p1, p2 = stand_off(*believed, F, lines, x, 0.010)
    off = np.linalg.norm(np.cross(_true_point(true, p1, p2) - X0, up))
    # the base point moved onto its own epipolar line: the stand-off then has no miss to carry over
    x_on = (x[0], x[1] - miss * e[:2] / np.hypot(e[0], e[1]))
    q1, q2 = stand_off(*believed, F, lines, x_on, 0.010)
    off_alone = np.linalg.norm(np.cross(_true_point(true, q1, q2) - X0, up))
    assert off < 0.2 * off_alone, (off, off_alone, miss)
    assert off < 5e-5
