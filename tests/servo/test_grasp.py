"""The ORU grasp (servo.grasp): its math against finite differences, its spec's refusals, one grasp
end to end measured in the true world, and each failure mode ending in its sentence with the arm at
rest (faults put between the grasp and the world, as a broken sensor or a covered marking would be)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from servo.camera import Intrinsics, PinholeCamera, look_at
from servo.grasp import GraspPlan, grasp_spec, point_rows
from servo.operation import EdgeLine, Meet, PatternPoint
from servo.site import Sensors
from sim.grasp_experiment import trial
from sim.site import SiteIO

CLICKS = {n: (300.0, 200.0 + 20 * i, 0.0) for i, n in enumerate(("h", "f", "l1", "l2"))}


def test_point_rows_match_the_image_motion_of_a_camera_carried_by_the_frame():
    rng = np.random.default_rng(3)
    K = Intrinsics(fx=340.0, fy=342.0, cx=319.5, cy=239.5, width=640, height=480)
    c = np.array([0.1, -0.2, 0.5])
    R = look_at(c, np.array([0.0, 0.0, 0.0]))
    p = c + np.array([0.03, 0.04, -0.02])  # the frame the camera rides on
    X = np.array([0.02, -0.01, 0.03])
    J = point_rows(R, c, K.K, X, p)
    for _ in range(5):
        u = rng.normal(size=6) * np.r_[0.02, 0.02, 0.02, 0.2, 0.2, 0.2]
        dt = 1e-6
        dR = pin.exp3(u[3:] * dt)
        moved = PinholeCamera(K, dR @ R, p + u[:3] * dt + dR @ (c - p))
        numeric = (moved.project(X) - PinholeCamera(K, R, c).project(X)) / dt
        np.testing.assert_allclose(J @ u, numeric, rtol=1e-4, atol=1e-6)


def test_the_plan_refuses_settings_it_cannot_run():
    assert isinstance(GraspPlan.from_extra({}), GraspPlan)
    assert "unknown grasp settings: speed" in GraspPlan.from_extra({"speed": 3})
    assert "approach_mm_s must be 0 to 30" in GraspPlan.from_extra({"approach_mm_s": 50})
    assert "under the force limit" in GraspPlan.from_extra({"touchdown_n": 20, "force_limit_n": 10})
    assert "must be numbers" in GraspPlan.from_extra({"lift_mm": "high"})


def test_a_grasp_spec_says_what_is_wrong_with_it():
    assert grasp_spec(CLICKS).problems() == []
    spec = grasp_spec(CLICKS)
    # P2 must be where the horizon meets a second edge
    wrong = dataclasses.replace(spec, features=(*spec.features[:4], Meet("P2", "l1", "f"), spec.features[5]))
    assert any("P must be where H meets a second edge" in p for p in wrong.problems())
    pattern = dataclasses.replace(
        spec, features=(*spec.features, PatternPoint("x", (("palm_left", 1.0, 2.0), ("palm_right", 1.0, 2.0))))
    )
    assert any("clicked edges and their meets only" in p for p in pattern.problems())
    unclicked = dataclasses.replace(
        spec, features=(EdgeLine("h", (("palm_right", 1.0, 2.0, 0.0),)), *spec.features[1:])
    )
    assert any("h has no click in palm_left" in p for p in unclicked.problems())
    assert any("approach_mm_s" in p for p in grasp_spec(CLICKS, approach_mm_s=99).problems())


def test_the_grasp_takes_the_oru_within_a_millimetre_and_a_degree_whatever_the_calibration():
    t = trial(1)
    assert t.status == "converged", t.reason
    # the true palm at touchdown against the displaced ORU's true handle
    assert t.grasp.mm < 1.0 and t.grasp.angle_deg < 1.0, t.grasp
    assert t.held and t.lifted_mm > 40.0  # the ORU itself came up, not only the hand
    assert t.peak_force_n < GraspPlan().force_limit_n
    assert t.clicks <= 15


def test_the_grasp_holds_its_edges_when_the_loop_period_swings_from_cycle_to_cycle():
    """A loop that keeps the wall clock holds each command as long as its cycle took: 40 ms, then 250
    after a stall, and again. The windows are predicted by the motion that last command made (its
    twist over its own hold), not by this cycle's period, so the edges stay in their +-4 px search."""
    t = trial(1, holds=(0.04, 0.25, 0.04, 0.04))
    assert t.status == "converged", t.reason
    assert t.grasp.mm < 1.0 and t.grasp.angle_deg < 1.0, t.grasp
    assert t.held


class DeadRangefinder(SiteIO):
    """rf_r_back reads nothing from the start: the moment the others take the attitude over."""

    def sensors(self) -> Sensors:
        s = super().sensors()
        return dataclasses.replace(s, ranges={**s.ranges, "rf_r_back": -1.0})


class Bumped(SiteIO):
    """20 N sideways at the wrist after 3 s of the approach: something in the way."""

    def sensors(self) -> Sensors:
        s = super().sensors()
        if self.time < 3.3:
            return s
        return dataclasses.replace(s, wrist_force=s.wrist_force + np.array([20.0, 0.0, 0.0]))


class StuckGripper(SiteIO):
    """The gripper does not close: the lift comes up empty."""

    def set_gripper(self, opening_m: float) -> None:
        return None


class Covered(SiteIO):
    """After 2 s the left palm camera sees a grey card over everything."""

    def capture(self, cameras=("palm_left",)):
        frames = super().capture(cameras)
        if self.time < 2.3 or "palm_left" not in frames:
            return frames
        f = frames["palm_left"]
        return {**frames, "palm_left": dataclasses.replace(f, image=np.full_like(f.image, 128))}


@pytest.mark.parametrize(
    ("site_type", "says"),
    [
        (DeadRangefinder, "rf_r_back sees no surface within 120 mm"),
        (Bumped, "20 N on the hand before touchdown"),
        (StuckGripper, "the grasp slipped"),
        (Covered, "lost"),
    ],
)
def test_each_failure_ends_in_its_sentence_with_the_arm_at_rest(site_type, says):
    t = trial(2, site_type=site_type)
    assert t.status == "failed" and says in t.reason, t.reason
    assert t.at_rest
    assert not t.held


def test_asking_the_palm_pair_for_depth_along_the_horizon_is_refused_before_anything_moves():
    """The paper's warning: l1, like the horizon, runs along the palm pair's baseline, so its depth is
    not in the images. A stereo alignment onto it (the fingertips' centres on l1) asks vision for that:
    the conditioning check refuses it. The grasp never asks (vision holds only what one camera sees)."""
    from servo.executor import Executor
    from servo.operation import FixedPoint, OperationSpec
    from sim.calibration import CalibrationError
    from sim.catalogue import load_catalogue
    from sim.hand_experiment import PALM, HandExperiment
    from sim.meters import feature_world
    from sim.render import mujoco_camera

    hx = HandExperiment()
    try:
        cat = load_catalogue()
        site = hx.site(CalibrationError.sample(0).believed(hx.truth))
        frames = site.capture(PALM)
        cams = {c: mujoco_camera(hx.world.model, hx.world.data, c) for c in PALM}

        def seen(label: str, c: str) -> np.ndarray:
            return cams[c].project(feature_world(hx.world, cat[label])[0])

        tips = [
            FixedPoint(n, tuple((c, *map(float, seen(lb, c)[0])) for c in PALM))
            for n, lb in (("P", "gripper.fingertip_l"), ("R", "gripper.fingertip_r"))
        ]
        at = []
        for c in PALM:
            a, b = seen("oru.marking.l1_edge", c)
            p = a + 0.32 * (b - a)
            at.append((c, float(p[0]), float(p[1]), float(np.degrees(np.arctan2(*(b - a)[::-1])))))
        spec = OperationSpec(
            "alignment",
            (*tips, EdgeLine("L", tuple(at))),
            {"P": "P", "R": "R", "L": "L"},
            rig=PALM,
            frame_id=frames[PALM[0]].index,
        )
        q = hx.world.arm_q
        ex = Executor(site)
        r = ex.begin(spec, [frames]) or ex.cycle()
        assert r.status == "rejected" and "hold one direction of the hand only weakly" in r.reason, r.reason
        assert np.abs(hx.world.arm_q - q).max() < 1e-9
    finally:
        hx.close()
