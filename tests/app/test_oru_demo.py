"""The ORU grasp, headless through a delayed link (`teleservo demo oru --headless`), measured in the
true world: the ORU 20 mm and 5 degrees off its model, the palm cameras with the default errors."""

import json

from app.demo.run import main


def test_the_oru_is_grasped_within_a_millimetre_and_a_degree_and_lifted(tmp_path):
    report = tmp_path / "oru.json"
    lines: list[str] = []
    assert main("oru", True, 3, 1.0, report, log=lines.append) == 0, lines
    out = json.loads(report.read_text())
    assert out["status"] == "converged", out["reason"]
    # the true palm at the remote's touchdown against the true handle of the displaced ORU
    assert out["grasp"]["mm"] < 1.0 and out["grasp"]["angle_deg"] < 1.0, out["grasp"]
    assert out["held"] and out["lifted_mm"] > 40.0  # the ORU itself came up with the hand
    assert out["clicks"] <= 8 and out["hand_restarts"] == 0  # every click and every new start counted
    assert out["peak_force_n"] < 12.0
    assert out["world"]["magnitudes"]["object_mm"] == 20.0
    # the peer: sent open loop to the grasp where the model has the handle, it would touch down centimetres
    # off (the ORU's 20 mm and the believed kinematics'), a finger on the handle
    assert out["look_then_move_grasp"]["mm"] > 5.0, out["look_then_move_grasp"]
    # the operator's approach input, still in flight when the grasp ended, did not move the arm
    assert out["time_s"] > out["remote_sim_time_s"]
