"""The site's executor on rendered images of the true world, with a miscalibrated believed model."""

import dataclasses

import numpy as np

from servo.executor import Executor
from servo.operation import OperationSpec, TargetPoint
from servo.site import Frame
from sim.calibration import CalibrationError
from sim.experiment import spec, true_errors
from sim.site import SiteIO
from tracking.targets import Target


def test_positioning_is_accurate_where_look_then_move_is_not(ex, start, believed):
    base = ex.look_then_move(believed, start)
    r = ex.servo("positioning", believed, start)
    mm, _ = true_errors(ex.world, ex.catalogue, "positioning")
    assert r.status == "converged", r.reason
    assert r.final_image_error_px < 0.12
    # measured 0.12-0.27 mm over seeds (the goal is 0.2 mm); look-then-move 9-36 mm
    assert mm < 0.35
    assert base > 20 * mm


def test_the_6dof_regulator_reaches_the_insertion_pose(ex, start, believed):
    r = ex.servo("insertion", believed, start)
    mm, deg = true_errors(ex.world, ex.catalogue, "insertion")
    assert r.status == "converged", r.reason
    assert mm < 0.4 and deg < 0.5  # measured: see the servo bench


def test_alignment_puts_both_points_on_the_line_and_leaves_the_rest(ex, start, believed):
    r = ex.servo("alignment", believed, start)
    mm, deg = true_errors(ex.world, ex.catalogue, "alignment")
    assert r.status == "converged", r.reason
    assert mm < 0.3 and deg < 0.3


def test_a_target_nobody_sees_is_rejected_with_its_name(ex, start, believed):
    ex.reset(start)
    s = spec("positioning")
    bad = OperationSpec("positioning", (*s.features[:0], TargetPoint("P", 42), *s.features[1:]), s.roles, rig=s.rig)
    r = Executor(ex.site(believed)).run(bad)
    assert r.status == "rejected" and "P (target 42) is not seen by ext_left" in r.reason


def test_a_malformed_spec_is_rejected_before_anything_moves(ex, start, believed):
    ex.reset(start)
    q = ex.world.arm_q
    s = spec("insertion")
    r = Executor(ex.site(believed)).run(OperationSpec("insertion", s.features, {"P": "P", "R": "R"}, rig=s.rig))
    assert r.status == "rejected" and "needs a feature for S" in r.reason
    assert np.allclose(ex.world.arm_q, q)


def test_coincident_points_are_an_ill_posed_alignment(ex, start, believed):
    ex.reset(start)
    s = spec("alignment")
    r = Executor(ex.site(believed)).run(OperationSpec("alignment", s.features, {**s.roles, "R": "P"}, rig=s.rig))
    assert r.status == "rejected" and "coincide" in r.reason


class BlindingSite(SiteIO):
    """A site whose cameras go dark after some frames: the manipulator's targets are lost."""

    __slots__ = ("after",)

    def capture(self, cameras):
        frames = super().capture(cameras)
        if self._frame_index > self.after:
            return {c: Frame(f.camera, f.index, f.time, np.zeros_like(f.image)) for c, f in frames.items()}
        return frames


def test_a_lost_track_stops_the_arm_with_the_reason(ex, start, believed):
    ex.reset(start)
    site = BlindingSite(ex.world, ex.renderer, believed)
    site.after = 15
    r = Executor(site).run(spec("positioning"))
    assert r.status == "failed" and "lost" in r.reason and r.cycles >= 14
    assert np.all(ex.world.arm_command == 0.0)
    ex.world.step(100)
    assert np.abs(ex.world.arm_qdot).max() < 1e-3  # and it stays stopped


def test_a_task_on_a_midpoint_warns_that_it_is_not_projectively_invariant(ex, start, believed):
    from servo.operation import Midpoint

    s = spec("positioning")
    mid = OperationSpec(
        "positioning", (*s.features, Midpoint("Qm", "A", "B")), {**s.roles, "Q": "Qm"}, rig=s.rig, timeout_s=0.2
    )
    assert spec("positioning").invariance_warnings() == []
    assert any("not projectively invariant" in w for w in mid.invariance_warnings())
    ex.reset(start)
    r = Executor(ex.site(believed)).run(mid)
    assert any("Qm is a midpoint" in w for w in r.warnings)


def test_a_blocked_path_stops_the_arm_on_the_wrist_force(ex):
    # the drive stands under the middle of the way from a free start to the insertion pose: the
    # servo heads straight for the goal and the fingers meet it
    q0, _, _ = ex.start_pose(np.random.default_rng(1))
    w, m = ex.world, ex.world.model
    ex.reset(ex.q_goal)
    goal = w.site_pose("tool")[0]
    ex.reset(q0)
    mid = 0.5 * (goal + w.site_pose("tool")[0])
    drive = m.body("drive").id
    original = m.body_pos[drive].copy()
    m.body_pos[drive] += (mid - w.body_pose("drive")[0]) * np.array([1.0, 1.0, 0.0])
    try:
        ex.reset(q0)
        assert not w.arm_contacts() and ex.all_seen()  # a start an operator could pick
        r = Executor(ex.site(CalibrationError.sample(1).believed(ex.truth))).run(spec("insertion"))
        assert r.status == "failed" and "met an obstacle" in r.reason and "wrist force" in r.reason
    finally:
        m.body_pos[drive] = original
    assert np.all(ex.world.arm_command == 0.0)


def test_swapped_roles_put_the_fixture_points_on_the_hands_line(ex, start, believed):
    """The hand holds the line through P and R; the fixture's A and B are the points put on it."""
    r = ex.servo("alignment", believed, start, hand="lines")
    mm, deg = true_errors(ex.world, ex.catalogue, "alignment")
    assert r.status == "converged", r.reason
    assert mm < 0.2 and deg < 0.1  # measured over seeds 0-3: 0.04-0.07 mm, 0.002-0.024 deg


def test_swapped_roles_that_leave_a_point_on_the_hand_are_rejected(ex, start, believed):
    ex.reset(start)
    s = spec("alignment", hand="lines")
    bad = OperationSpec("alignment", s.features, {**s.roles, "P": "P"}, rig=s.rig, hand="lines")
    r = Executor(ex.site(believed)).run(bad)
    assert r.status == "rejected" and "P (P) is one of the hand's points" in r.reason
    r = Executor(ex.site(believed)).run(
        OperationSpec("positioning", s.features, {"P": "A", "Q": "B"}, rig=s.rig, hand="lines")
    )
    assert r.status == "rejected" and "hand='lines' is for alignment and insertion" in r.reason


class CoveringSite(SiteIO):
    """A site where a grey card covers one fixture marker in both images from some frame on."""

    __slots__ = ("after", "box")

    def capture(self, cameras):
        frames = super().capture(cameras)
        if self._frame_index <= self.after:
            return frames
        out = {}
        for c, f in frames.items():
            img = f.image.copy()
            (u0, v0), (u1, v1) = self.box[c]
            img[v0:v1, u0:u1] = 128
            out[c] = Frame(f.camera, f.index, f.time, img)
        return out


def test_a_scene_target_hidden_to_the_end_is_carried_by_the_rest_of_the_fixture(ex, start, believed):
    """A hidden for the last 3.5 s of a positioning (longer than a last position may stand in): B, C
    and D, seen, carry it by their common image motion, and the servo converges on them."""
    from tracking.targets import TargetDetector

    ex.reset(start)
    site = CoveringSite(ex.world, ex.renderer, believed)
    site.after = 20
    site.box = {}
    for c in ("ext_left", "ext_right"):
        d = next(d for d in TargetDetector().detect(ex.renderer.render(ex.world.data, c)) if d.target_id == 13)
        lo, hi = d.corners.min(0) - 6, d.corners.max(0) + 6
        site.box[c] = (lo.astype(int), hi.astype(int))
    r = Executor(site).run(spec("positioning"))
    assert r.status == "converged", r.reason
    assert r.sim_time_s - 0.04 * site.after > 3.5  # covered for longer than max_hidden_s
    mm, _ = true_errors(ex.world, ex.catalogue, "positioning")
    assert mm < 0.35


def test_the_first_cycle_searches_each_whole_image_once_for_all_of_its_targets(ex, start, believed):
    """The whole-image search finds every target at once: made per target, it was the dearest part of
    a cycle (two detector passes over the frame, for each of the seven)."""
    ex.reset(start)
    e = Executor(SiteIO(ex.world, ex.renderer, believed))
    whole: list[tuple[int, ...]] = []
    detect = e.measure.occlusion.detector.detect

    def counted(image, *a, **k):
        if image.shape[:2] == (480, 640):
            whole.append(image.shape)
        return detect(image, *a, **k)

    e.measure.occlusion.detector.detect = counted
    s = spec("positioning")
    assert e.begin(s, ()) is None
    assert e.cycle() is None
    assert len(whole) == 2  # one search per camera
    # ... and every target the task needs, in both images, is tracked from it
    tracked = [t for t in e.measure.trackers.values() if isinstance(t, Target)]
    assert len(tracked) >= 2 * 4
    assert all(not t.state.lost for t in tracked)


def test_the_servo_is_as_accurate_at_8_hz_as_at_25(ex, start, believed):
    """A loop that runs at the rate its machine sustains: each command held for the slower period,
    each step's image motion bounded by it; the time to converge may differ, the accuracy may not."""
    out = {}
    for hz in (8.0, 25.0):
        for kind in ("positioning", "insertion"):
            ex.reset(start)
            r = Executor(ex.site(believed), rate_hz=hz).run(spec(kind))
            assert r.status == "converged", (hz, kind, r.reason)
            out[hz, kind] = (*true_errors(ex.world, ex.catalogue, kind), r.sim_time_s)
    for kind in ("positioning", "insertion"):
        assert out[8.0, kind][0] < 0.35 and out[8.0, kind][1] < 0.5  # the 25 Hz tests' bounds
        assert abs(out[8.0, kind][0] - out[25.0, kind][0]) < 0.15


class PushedSite:
    """The site with something pressing on the hand from cycle ``after`` on, harder by ``rise`` N a cycle
    (in the sensor's frame): contact, as the wrist sensor would read it."""

    def __init__(self, site: SiteIO, after: int, rise: float) -> None:
        self._site, self._after, self._rise, self.cycles = site, after, rise, 0

    def __getattr__(self, name):
        return getattr(self._site, name)

    def capture(self, cameras):
        self.cycles += 1
        return self._site.capture(cameras)

    def sensors(self):
        s = self._site.sensors()
        extra = max(0, self.cycles - self._after) * self._rise
        return dataclasses.replace(s, wrist_force=np.asarray(s.wrist_force) + np.array([0.0, extra, 0.0]))


def test_contact_on_the_way_stops_the_arm_in_the_cycle_the_wrist_force_passes_its_limit(ex, start, believed):
    ex.reset(start)
    site = PushedSite(ex.site(believed), after=10, rise=3.0)
    e = Executor(site)
    r = e.run(spec("insertion"))
    assert r.status == "failed" and "over the 12 N contact limit" in r.reason, r.reason
    # 3 N a cycle from cycle 10: 12 N at cycle 14, past it at 15, the cycle that stopped
    assert site.cycles == 15 and r.cycles == 14
    assert np.abs(ex.world.arm_qdot).max() < 1e-3 or np.allclose(ex.world.arm_command, 0.0)
