"""The remote site behind a delayed link: autonomous completion, e-stop, silence, catch-up.

The true world is rendered and tracked on the remote; the ground station only sends specs and
commands and reads what arrives. Errors are measured in the true world.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from servo.operation import LineThrough, Meet, PatternPoint, TargetPoint
from servo.site import LimitEvent
from sim.experiment import _centre, goal_lines, spec, true_errors
from sim.link.channel import DirectionSettings, LinkSettings
from sim.linked import LinkedSites
from sim.remote import RemoteConfig
from tracking.targets import TargetDetector


def linked(ex, believed, start, link: LinkSettings, **kw) -> LinkedSites:
    ex.reset(start)
    return LinkedSites(ex.world, believed, link, renderer=ex.renderer, **kw)


JITTERY = LinkSettings(DirectionSettings(2.5, jitter_s=1.5), DirectionSettings(2.5, jitter_s=1.5))  # 5-8 s


@pytest.mark.parametrize("transport", ["in-process", "socket"])
@pytest.mark.parametrize(
    "link",
    [LinkSettings.symmetric(0.0), LinkSettings.symmetric(1.28), LinkSettings.symmetric(3.5), JITTERY],
    ids=["0s", "2.56s", "7s", "jittery-5-8s"],
)
def test_the_remote_completes_a_positioning_on_its_own_behind_the_delay(ex, believed, start, link, transport):
    ls = linked(ex, believed, start, link, transport=transport)
    op = ls.ground.dispatch(spec("positioning"))
    assert ls.run_until(lambda: ls.ground.result(op) is not None, 60.0)
    r, d = ls.ground.result(op), ls.ground.operations[op]
    assert r["status"] == "converged", r["reason"]
    mm, _ = true_errors(ex.world, ex.catalogue, "positioning")
    assert mm < 0.35
    # the delays were real: it started an uplink delay after dispatch, and its end reached the ground
    # a round trip plus the servo's own time after the operator sent it
    up_min, down_min = link.uplink.delay_s, link.downlink.delay_s
    assert d.started - d.sent >= up_min + down_min - 1e-9
    assert d.result_arrived - d.sent >= up_min + down_min + r["sim_time_s"] - 0.05
    assert (
        d.result_arrived - d.sent
        <= link.uplink.delay_s
        + link.uplink.jitter_s
        + r["sim_time_s"]
        + (link.downlink.delay_s + link.downlink.jitter_s)
        + 4 * ls.dt  # each end notices an arrival at its next cycle; a socket can cost one more each way
    )
    state = ls.ground.state()
    assert state.up and state.telemetry_age_s < link.downlink.delay_s + link.downlink.jitter_s + 0.5
    ls.close()


def _moving(ls: LinkedSites, cycles: int) -> None:
    assert ls.run_until(lambda: ls.remote.executor.running and ls.remote.executor.progress.cycles >= cycles, 20.0)


@pytest.mark.parametrize("transport", ["in-process", "socket"])
def test_an_estop_stops_the_arm_within_one_cycle_and_stays_latched_until_reset(ex, believed, start, transport):
    ls = linked(ex, believed, start, LinkSettings.symmetric(1.0), transport=transport)
    op = ls.ground.dispatch(spec("positioning"))
    _moving(ls, 15)
    speed = np.linalg.norm(ex.world.arm_qdot)
    assert speed > 0.02  # it really was moving
    ls.ground.estop()
    assert ls.run_until(lambda: ls.remote.estop, 5.0)
    # the tick that received it commanded rest and let one cycle pass: the arm is at rest
    assert np.all(ex.world.arm_command == 0.0)
    assert np.linalg.norm(ex.world.arm_qdot) < 0.02 * speed
    ls.run_until(lambda: ls.ground.result(op) is not None, 5.0)
    assert ls.ground.result(op)["status"] == "aborted" and ls.ground.result(op)["reason"] == "emergency stop"
    q_stopped = ex.world.arm_q.copy()
    op2 = ls.ground.dispatch(spec("positioning"))
    ls.ground.velocity(np.r_[0.05, 0, 0, 0, 0, 0], 1.0)
    assert ls.run_until(lambda: ls.ground.result(op2) is not None, 5.0)
    assert ls.ground.result(op2)["status"] == "rejected" and "e-stop is latched" in ls.ground.result(op2)["reason"]
    ls.run_for(1.5)
    assert np.abs(ex.world.arm_q - q_stopped).max() < 1e-3  # nothing moved it while latched
    ls.ground.reset()
    assert ls.run_until(lambda: not ls.remote.estop, 5.0)
    op3 = ls.ground.dispatch(spec("positioning"))
    assert ls.run_until(lambda: ls.ground.operations[op3].started is not None, 5.0)
    assert any("E-STOP latched" in t for _, t in ls.ground.notes)
    ls.close()


def test_a_silent_ground_station_stops_the_arm_within_the_timeout_and_one_cycle(ex, believed, start):
    ls = linked(ex, believed, start, LinkSettings.symmetric(1.0), config=RemoteConfig(silence_timeout_s=2.0))
    op = ls.ground.dispatch(spec("insertion"))
    _moving(ls, 10)
    remote = ls.remote
    while not remote.silent:  # the ground station falls silent: nothing more leaves it
        remote.tick()
        ls.clock.advance(ls.dt)
        assert ls.clock.now() < 30.0
    heard = remote.link.last_heard
    assert remote.stopped_at["silence"] - heard <= remote.config.silence_timeout_s + ls.dt + 1e-9
    assert np.linalg.norm(ex.world.arm_qdot) < 1e-3
    assert remote.results[op].status == "aborted" and "silent" in remote.results[op].reason
    # when it speaks again, the remote says so and the arm may be commanded again
    assert ls.run_until(lambda: not remote.silent, 5.0)
    assert any("link lost" in t for t in remote.notes) and any("link back" in t for t in remote.notes)


FIXTURE = ("target_13", "target_14", "target_15", "target_16")


def test_features_picked_on_an_old_frame_are_caught_up_while_the_fixture_moves(ex, believed, start):
    """The operator clicks the fixture's targets on a delayed image; while the spec flies up, the
    fixture slides 35 mm. The remote finds the clicks on the frame they were made on and tracks them
    to the present, so P goes where the fixture is now."""
    ls = linked(ex, believed, start, LinkSettings.symmetric(2.0))
    moved = np.array([-0.035, 0.0, 0.0])  # 35 mm sideways, in its own plane
    body = [ex.world.model.body(n).id for n in FIXTURE]
    original = ex.world.model.body_pos[body].copy()
    try:
        assert ls.run_until(lambda: {"ext_left", "ext_right"} <= set(ls.ground.images), 5.0)
        ims = ls.ground.images
        assert ims["ext_left"].frame == ims["ext_right"].frame
        frame = ims["ext_left"].frame
        det = TargetDetector()
        clicks = {}
        for cam in ("ext_left", "ext_right"):
            found = {d.target_id: d.centre for d in det.detect(ims[cam].decode())}
            clicks[cam] = {tid: found[tid] for tid in (13, 14, 15, 16)}
        pattern = {
            n: PatternPoint(n, tuple((c, *map(float, clicks[c][tid])) for c in clicks))
            for n, tid in zip("ABCD", (13, 14, 15, 16), strict=True)
        }
        s = spec("positioning")
        feats = (TargetPoint("P", 10), *pattern.values(), LineThrough("L", "A", "B"), LineThrough("M", "C", "D"))
        s = replace(s, features=(*feats, Meet("Q", "L", "M")), frame_id=frame)
        op = ls.ground.dispatch(s)
        # the fixture slides while the spec is in flight (2 s up) and stops before it arrives
        n = round(1.5 / ls.dt)
        for _ in range(n):
            ex.world.model.body_pos[body] += moved / n
            ls.step()
        assert ls.run_until(lambda: ls.ground.result(op) is not None, 40.0)
        r = ls.ground.result(op)
        assert r["status"] == "converged", r["reason"]
        # far enough that a pattern initialised at the click on the present frame would miss it
        now = ls.remote.ring.newest["ext_left"].image
        now_at = {d.target_id: d.centre for d in det.detect(now)}
        assert min(np.linalg.norm(now_at[t] - clicks["ext_left"][t]) for t in (13, 14, 15, 16)) > 20.0
        mm, _ = true_errors(ex.world, ex.catalogue, "positioning")  # against the fixture where it is now
        assert mm < 0.35
    finally:
        ex.world.model.body_pos[body] = original


def test_an_idle_remote_renders_its_pair_at_the_idle_rate_and_every_cycle_once_it_servoes(ex, believed, start):
    ls = linked(ex, believed, start, LinkSettings.symmetric(0.0))
    per_s = round(1.0 / ls.dt)

    def frames_in_last_second() -> list[float]:
        t = ls.remote.ring.newest["ext_left"].time
        return [f["ext_left"].time for f in ls.remote.ring.sets() if f["ext_left"].time > t - 1.0 + 1e-9]

    for _ in range(2 * per_s):
        ls.step()
    idle = frames_in_last_second()
    # the idle rate, and the image sets sent down between (at most 2 a second)
    assert ls.remote.config.idle_camera_hz <= len(idle) <= ls.remote.config.idle_camera_hz + 2
    assert len(idle) < per_s / 2
    op = ls.ground.dispatch(spec("positioning"))
    assert ls.run_until(lambda: ls.remote.executor.running and ls.remote.executor.progress.cycles > per_s + 2, 20.0)
    # servoing: the pair every cycle, most of them only where the trackers read (the whole ones go down
    # as images); the ring keeps the whole ones only, for a spec picked on one of them
    drawn = [t["drawn"] for t in list(ls.remote.timings)[-per_s:]]
    assert min(drawn) > 0.0 and np.median(drawn) < 0.6, drawn
    assert all(f.regions is None for fs in ls.remote.ring.sets() for f in fs.values())
    assert ls.run_until(lambda: ls.ground.result(op) is not None, 40.0)
    assert ls.ground.result(op)["status"] == "converged"
    ls.close()


def test_drawing_only_the_trackers_regions_servoes_as_whole_frames_do(ex, believed, start):
    """The fixture's positioning three times from one start: the pair drawn whole, drawn in the trackers'
    regions, and drawn in regions far too small (an 8 px corner): the same cycles to within one and
    the same end in the true world to a hundredth of a mm each time. The trackers' regions are drawn
    again whole never; the corner every cycle, so a region too tight costs a redraw, not a measurement."""
    out = {}
    for mode in ("whole", "regions", "tight"):
        ls = linked(
            ex, believed, start, LinkSettings.symmetric(0.0), config=RemoteConfig(render_regions=mode != "whole")
        )
        ex_ = ls.remote.executor
        if mode == "tight":
            wanted = ex_.regions_wanted
            ex_.regions_wanted = lambda cams, w=wanted: None if w(cams) is None else {c: [(0, 0, 8, 8)] for c in cams}
        op = ls.ground.dispatch(spec("positioning"))
        assert ls.run_until(lambda ls=ls, op=op: ls.ground.result(op) is not None, 60.0)
        r = ls.ground.result(op)
        assert r["status"] == "converged", (mode, r["reason"])
        assert true_errors(ex.world, ex.catalogue, "positioning")[0] < 0.35
        servoing = [t["drawn"] for t in ls.remote.timings if t["servoing"]]
        assert len(servoing) == r["cycles"]
        partial = sum(d < 1.0 for d in servoing)
        out[mode] = (r["cycles"], ex.world.body_pose("palm")[0], np.median(servoing), ex_.measure.redrawn, partial)
        ls.close()
    cycles, palm, drawn, redrawn, _ = out["whole"]
    assert drawn == 1.0 and redrawn == 0
    for mode in ("regions", "tight"):
        assert abs(out[mode][0] - cycles) <= 1, (mode, out[mode][0], cycles)
        assert 1000 * np.linalg.norm(out[mode][1] - palm) < 0.01, mode
    assert out["regions"][2] < 0.5 and out["regions"][3] == 0, out["regions"]
    # both cameras of every cycle drawn in part (all but the first and those whose images went down)
    assert out["tight"][4] > 0.8 * out["tight"][0] and out["tight"][3] == 2 * out["tight"][4], out["tight"]


def test_a_position_stop_that_shares_its_time_with_a_speed_clip_is_still_said(ex, believed, start):
    """A command clipped at a speed limit and a joint braked at its position limit in the first physics
    step after it carry one time stamp; each is an event of its own, and the stop is said once."""
    ls = linked(ex, believed, start, LinkSettings.symmetric(0.0))
    ls.step()
    t = ls.remote.site.time
    clip = LimitEvent(t, "j4", "speed", 3.0, 2.0, 2.0)
    stop = LimitEvent(t, "j4", "position", 2.0, 0.5, np.radians(170.0))
    ex.world.events.extend([clip, stop])
    ls.remote._report_limits()
    ls.remote._report_limits()  # the next cycle: nothing new
    assert ls.remote.notes == [stop.message]
    ls.close()


def test_a_spec_picked_on_a_frame_no_longer_held_is_rejected_with_the_reason(ex, believed, start):
    ls = linked(ex, believed, start, LinkSettings.symmetric(1.5), config=RemoteConfig(buffer_s=1.0))
    assert ls.run_until(lambda: "ext_left" in ls.ground.images, 5.0)
    frame = ls.ground.images["ext_left"].frame
    s = replace(spec("positioning"), frame_id=frame)
    s = replace(
        s,
        features=(
            *s.features[:3],
            PatternPoint("A", (("ext_left", 300.0, 200.0), ("ext_right", 300.0, 200.0))),
            *s.features[4:],
        ),
    )
    op = ls.ground.dispatch(s)
    assert ls.run_until(lambda: ls.ground.result(op) is not None, 10.0)
    r = ls.ground.result(op)
    assert r["status"] == "rejected"
    assert f"frame {frame} the features were picked on is no longer held" in r["reason"]


def test_the_images_sent_down_keep_to_their_budget(ex, believed, start):
    budget = 40_000.0  # bytes per second: about one 28 kB frame a second
    ls = linked(ex, believed, start, LinkSettings.symmetric(0.5), config=RemoteConfig(image_budget_bytes_per_s=budget))
    ls.run_for(8.0)
    sent, seconds = ls.remote.image_bytes_sent, 8.0
    assert sent <= budget * seconds + budget  # within the budget, after a one-second burst
    assert sent >= 0.5 * budget * seconds  # and it does use it
    assert {"ext_left", "ext_right"} <= set(ls.ground.images)


def test_operator_velocities_drive_the_free_degrees_of_freedom_of_an_alignment(ex, believed, start):
    """Shared control across the link: the operator pushes the plate along L while the remote keeps P
    and R on L; the push moves it along the line, and the alignment still holds at the end."""

    def run(push: bool) -> np.ndarray:
        ls = linked(ex, believed, start, LinkSettings.symmetric(0.5))
        op = ls.ground.dispatch(spec("alignment", operator_toward=None))
        assert ls.run_until(lambda: ls.ground.operations[op].started is not None, 5.0)
        if push:
            ls.ground.velocity(np.r_[0.02 * toward, 0, 0, 0], duration_s=1.5)
        assert ls.run_until(lambda: ls.ground.result(op) is not None, 40.0)
        assert ls.ground.result(op)["status"] == "converged", ls.ground.result(op)["reason"]
        mm, _ = true_errors(ex.world, ex.catalogue, "alignment")
        assert mm < 0.35
        return _centre(ex.world, ex.catalogue, 10)

    ex.reset(start)
    (_, along), _, Q = goal_lines(ex.world, ex.catalogue)
    toward = along * np.sign((Q - _centre(ex.world, ex.catalogue, 10)) @ along)  # along L, towards Q
    moved = (run(True) - run(False)) @ toward
    assert moved > 0.01  # metres along L, the way the operator pushed


def test_malformed_and_unknown_commands_are_answered_and_nothing_moves(ex, believed, start):
    ls = linked(ex, believed, start, LinkSettings.symmetric(0.3))
    q0 = ex.world.arm_q.copy()
    ls.ground.endpoint.send("dispatch", {"op": 99, "spec": {"kind": "positioning", "features": [{"type": "Bogus"}]}})
    ls.ground.endpoint.send("velocity", {"twist": [0.1, "fast"]})
    ls.ground.endpoint.send("teleport", {"x": 1})
    ls.ground.aim("middle", 0.0, 0.0)
    ls.run_for(2.0)
    assert ls.remote.results[99].status == "rejected" and "unknown feature type" in ls.remote.results[99].reason
    notes = " | ".join(t for _, t in ls.ground.notes)
    assert "velocity command refused: malformed" in notes
    assert "unknown command 'teleport'" in notes
    assert "no camera head 'middle'" in notes
    assert np.abs(ex.world.arm_q - q0).max() < 1e-4


def test_the_ground_puts_the_remote_in_another_scene_and_an_unknown_one_is_refused(ex, believed, start):
    from sim.remote_process import scene_resetter

    ls = linked(ex, believed, start, LinkSettings.symmetric(0.3))
    ls.remote.reset_scene = scene_resetter(ex.world, 0)
    try:
        op = ls.dispatch(spec("positioning"))
        ls.run_until(lambda: ls.remote.executor.running, 5.0)
        ls.ground.scene("floppy")
        ls.ground.scene("moon")
        before = next(iter(ls.remote.ring.newest.values())).index
        ls.run_for(2.0)
        notes = " | ".join(t for _, t in ls.ground.notes)
        # what ran is aborted first, the world is the floppy's (the disk in the gripper), the ring renewed
        assert (
            ls.ground.result(op)["status"] == "aborted"
            and "the scene changes to floppy" in ls.ground.result(op)["reason"]
        )
        assert "scene floppy: the site is reset to it" in notes and ex.world.disk_holder == "gripper"
        assert "scene 'moon' refused: unknown scene" in notes
        assert all(next(iter(f.values())).index > before for f in ls.remote.ring.sets())
        times = [next(iter(f.values())).time for f in ls.remote.ring.sets()]
        assert times == sorted(times)  # the site's clock ran on through the change
    finally:
        ex.reset(start)


def test_joint_targets_stop_on_contact_and_on_an_abort(ex, believed, start):
    """Joint targets are guarded like an operation: the hand meeting something stops them with a note,
    and an abort stops a free move where it is (its last command must not carry on)."""
    ls = linked(ex, believed, start, LinkSettings.symmetric(0.2))
    try:
        n = len(ls.ground.notes)
        ls.ground.joints(start + np.array([0.0, 1.2, 0.0, 0.0, 0.0, 0.0]))  # the shoulder down: a finger on the ORU
        assert ls.run_until(lambda: any("met an obstacle" in t for _, t in ls.ground.notes[n:]), 10.0)
        ls.run_for(0.3)
        assert np.abs(ex.world.arm_qdot).max() < 0.01
        ex.reset(start)  # clear of the fixture (moving away from a contact trips the guard too: it is cautious)
        ls.ground.joints(start + np.array([0.8, 0.0, 0.0, 0.0, 0.0, 0.0]))  # the base round: free
        ls.run_for(1.0)
        assert np.abs(ex.world.arm_qdot).max() > 0.05
        ls.ground.abort()
        ls.run_for(0.6)
        at = ex.world.arm_q.copy()
        ls.run_for(1.0)
        assert np.abs(ex.world.arm_q - at).max() < 1e-3 and np.abs(ex.world.arm_qdot).max() < 0.01
    finally:
        ls.close()


def test_a_link_outage_mid_operation_stops_the_arm_and_the_ground_learns_all_once_it_is_back(
    ex, believed, start, tmp_path
):
    """10 s of silence both ways while an insertion servoes. The remote's policy: it servoes on, but the
    operator's heartbeat is required, so it stops within its silence timeout. Once the link is back the
    ground gets the result (reliable: retransmitted until acknowledged) and fresh telemetry, and its
    session log shows the outage."""
    ls = linked(ex, believed, start, LinkSettings.symmetric(1.0), log_path=tmp_path / "s.log")
    op = ls.ground.dispatch(spec("insertion"))
    _moving(ls, 10)
    ls.outage(10.0)
    cut = ls.clock.now()
    assert ls.run_until(lambda: ls.remote.silent, 10.0)
    # stopped within the timeout of the last message heard (sent before the cut, a second in flight)
    assert ls.remote.stopped_at["silence"] - cut <= 1.0 + ls.remote.config.silence_timeout_s + ls.dt + 1e-9
    assert ls.run_until(lambda: np.linalg.norm(ex.world.arm_qdot) < 1e-3, 1.0)
    resting = ex.world.arm_q.copy()
    ls.run_for(cut + 10.0 - ls.clock.now())  # the rest of the outage: nothing moves
    assert np.abs(ex.world.arm_q - resting).max() < 1e-3
    assert ls.ground.result(op) is None  # nothing came through meanwhile
    # the link back: the result the ground missed, and telemetry fresh again
    assert ls.run_until(lambda: ls.ground.result(op) is not None, 15.0)
    r = ls.ground.result(op)
    # it servoed on until the silence timeout: converged before it, or stopped at it, and said which
    assert (r["status"] == "converged" and r["reason"] == "") or (
        r["status"] == "aborted" and "silent" in r["reason"]
    ), r
    assert ls.run_until(lambda: ls.ground.state().telemetry_age_s < 1.5, 5.0)
    notes = [t for _, t in ls.ground.notes]
    assert any(t.startswith("link down") for t in notes) and any(t.startswith("link up again") for t in notes)
    ls.close()
    from sim.link.log import read_log

    said = [r.body["text"] for r in read_log(tmp_path / "s.log") if r.direction == "ground"]
    assert any(t.startswith("link down") for t in said) and any(t.startswith("link up again") for t in said)
