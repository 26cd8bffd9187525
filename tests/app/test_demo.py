"""The floppy insertion, headless through a delayed link, measured in the true world: phase 1 by the
servo and by its look-then-move peer, phase 2 into the slot."""

from pathlib import Path

from app.demo import floppy
from app.demo.run import FLOPPY_WORLD, run_floppy
from app.session.operations import RIGS
from app.session.run import ScriptedSession
from app.session.script import Script
from app.session.truth import OperatorEye


def test_the_servo_puts_the_disk_at_the_mouth_and_the_guarded_insertion_seats_it():
    out = run_floppy(seed=3, delay_s=1.0, log=lambda _line: None)
    assert out["status"] == "converged", out["reason"]
    mouth = out["mouth"]
    # over 20 seeds (`teleservo bench demos`) the median meets the 0.3 mm, not its 0.1 degrees;
    # one seed's bound, not the median's
    assert mouth["lateral_mm"] <= 0.6 and mouth["angle_deg"] <= 1.0, mouth
    # 10 mm asked: the believed rig's scale decides the rest (6-13 mm over the bench's 20 seeds)
    assert 5.0 <= mouth["stand_off_mm"] <= 15.0
    assert out["clicks"] <= 15
    # the operator took a person's 2-6 s a click, the link's time running on: the picks' frame was kept
    assert out["picking_s"] >= 2.0 * out["clicks"]
    # phase 2, confirmed on the final images: on the slot's floor in the true world, under the force limit
    assert out["phase2_status"] == "converged", out["phase2_reason"]
    seat = out["seat"]
    assert seat["inside"] and abs(seat["floor_gap_mm"]) <= 1.0 and 59.0 <= seat["depth_mm"] <= 61.0, seat
    assert out["phase2_measured"]["peak_force_n"] < floppy.PHASE2_SETTINGS["force_limit_n"]
    assert out["seated"] and out["time_s"] > out["phase1_sim_time_s"] + out["phase2_sim_time_s"]


def test_look_then_move_misses_the_mouth_by_the_calibration_and_phase_2_says_so():
    """The peer on the same picks: triangulated once with the believed rig (default errors), the arm sent
    open loop. It lands centimetres off, and the guarded insertion stops with its reason, the arm at rest."""
    out = run_floppy(seed=3, delay_s=1.0, log=lambda _line: None, phase1="look-then-move", pace=False)
    assert not out["seated"]
    if out["status"] == "converged":  # it got where it believed the goal was: centimetres off
        assert out["mouth"]["lateral_mm"] > 10.0 or out["mouth"]["angle_deg"] > 5.0, out["mouth"]
        assert out["phase2_status"] in ("failed", "rejected") and out["phase2_reason"]
    else:  # the believed goal pose is not one the arm can take, or the arm met the drive on the way
        assert out["reason"].startswith(("the believed goal pose is out of the arm's reach", "joint targets stopped"))


def test_edges_that_are_one_line_give_no_vanishing_point():
    runner = ScriptedSession(Script(Path("<test>"), {**FLOPPY_WORLD, "seed": 2}, {"delay_s": 0.5}, []), log=print)
    try:
        eye = OperatorEye(runner.truth.world, runner.catalogue, 2)
        frames = runner.frames(RIGS["external"])
        s = runner.session
        assert s.begin("insertion", frames, "targets").ok
        for name, along in (("e1", 0.4), ("e1b", 0.6)):  # the same vertical edge, clicked twice
            for cam in RIGS["external"]:
                assert s.pick(
                    cam,
                    *eye.click("drive.edge.side_front_left", cam, along),
                    frame=frames.index,
                    type="edge",
                    name=name,
                ).ok
        r = s.pick(
            "ext_left", *eye.click("drive.slot.end_right", "ext_left"), frame=frames.index, type="corner", name="x"
        )
        assert r.ok and s.pick("ext_right", *eye.click("drive.slot.end_right", "ext_right"), frame=frames.index).ok
        r = s.construct("parallel-line", ["e1", "e1b", "x"], "L")
        assert not r.ok and "one line" in r.text and "no vanishing point" in r.text, r.text
    finally:
        runner.close()


def test_the_guided_steps_take_at_most_15_clicks():
    assert floppy.clicks() <= 15
