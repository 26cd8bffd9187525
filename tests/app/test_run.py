"""`teleservo run`: every example script ends as it expects, with its errors measured in the true world;
a bad script is refused with its file, line, key and reason, and nothing of it is dispatched."""

import json
from pathlib import Path

import pytest

from app.campaign.spec import session_scripts
from app.cli import main
from app.session.run import PickFailedError, ScriptedSession
from app.session.script import ScriptError, load_script
from sim.catalogue import load_catalogue

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SCRIPTS = session_scripts(EXAMPLES)  # examples/campaign.toml is a campaign, not a session script
KINDS = ("positioning", "alignment", "insertion", "approach", "manipulator-aligned approach")


def test_there_is_an_example_for_every_operation_kind_and_one_picks_by_pixels():
    cat = load_catalogue()
    scripts = [load_script(p, cat) for p in SCRIPTS]
    kinds = {op.kind for s in scripts for op in s.operations}
    assert set(KINDS) <= kinds
    assert any(p.at for s in scripts for op in s.operations for p in op.picks)
    assert any(p.to for s in scripts for op in s.operations for p in op.picks)  # and one strokes an edge


@pytest.mark.parametrize("name", [p.stem for p in SCRIPTS])
def test_each_example_ends_as_it_expects(name, tmp_path):
    report = tmp_path / "report.json"
    plots = tmp_path / "plots"
    assert main(["run", str(EXAMPLES / f"{name}.toml"), "--report", str(report), "--plot", str(plots)]) == 0
    data = json.loads(report.read_text())
    assert data["all_as_expected"] and data["link"]["uplink"]["delay_s"] > 0
    assert data["calibration"]["believed"]["magnitudes"]["camera_rot_deg"] > 0
    assert data["remote_final_joints"]
    for op in data["operations"]:
        assert op["as_expected"]
        if op["status"] == "converged" and op["kind"] in KINDS:
            # measured in the true world: the servo's accuracy, whatever the calibration
            assert op["remote"]["final_task_error_mm"] < 1.0, op["remote"]
            assert op["remote"]["final_image_error_px"] < 0.3
        if op["status"] == "rejected":
            assert op["reason"] and not op["remote"]  # refused before anything moved
    dispatched = [op for op in data["operations"] if op["remote"]]
    assert len(list(plots.glob("*.png"))) == len(dispatched)


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


GOOD = """
[world]
scene = "fixture"

[link]
delay_s = 0.5

[[operation]]
kind = "positioning"
[[operation.pick]]
name = "P"
label = "target.10"
[[operation.pick]]
name = "Q"
label = "target.13"
"""


@pytest.mark.parametrize(
    ("edit", "line", "key", "reason"),
    [
        (("delay_s = 0.5", "delay_s = 0.5\nspeed = 3"), 7, "link.speed", "unknown key"),
        (("delay_s = 0.5", 'delay_s = "slow"'), 6, "link.delay_s", "must be a float"),
        (('kind = "positioning"', 'kind = "welding"'), 9, "operation[1].kind", "unknown operation 'welding'"),
        (
            ('kind = "positioning"', 'kind = "positioning"\nfollow_on = true'),
            10,
            "operation[1].follow_on",
            "there is no operation before it",
        ),
        (('label = "target.13"', 'label = "target.99"'), 15, "operation[1].pick[2].label", "no feature 'target.99'"),
        (
            (
                'label = "target.13"',
                'label = "target.13"\n[[operation.construct]]\nname = "X"\nkind = "intersection"\nof = ["P", "Q"]',
            ),
            19,
            "operation[1].construct[1].of",
            "built on line, line, and P is a point",
        ),
        (
            ('name = "Q"\nlabel = "target.13"', 'name = "Q"\ntype = "corner"\nat = { ext_left = [[1, 2], [30, 40]] }'),
            16,
            "operation[1].pick[2].at.ext_left",
            "a stroke picks an edge, not a corner",
        ),
        (
            ('name = "Q"\nlabel = "target.13"', 'name = "Q"\nat = { ext_left = [1, 2] }\nalternative = 0'),
            16,
            "operation[1].pick[2].alternative",
            "alternatives count from 1",
        ),
        (
            ('name = "Q"\nlabel = "target.13"', 'name = "Q"\nat = { ext_left = [[1, 2], [30]] }'),
            15,
            "operation[1].pick[2].at.ext_left",
            "a pixel position [u, v], or a stroke [[u0, v0], [u1, v1]]",
        ),
        (
            ('name = "Q"\nlabel = "target.13"', 'name = "Q"\nat = { palm_left = [1, 2] }'),
            15,
            "operation[1].pick[2].at.palm_left",
            "not a camera of this operation's rig",
        ),
    ],
)
def test_a_bad_script_is_refused_with_its_line_key_and_reason(tmp_path, capsys, edit, line, key, reason):
    path = write(tmp_path, GOOD.replace(*edit))
    with pytest.raises(ScriptError) as e:
        load_script(path, load_catalogue())
    assert (e.value.line, e.value.key) == (line, key) and reason in e.value.reason
    assert main(["run", str(path)]) == 2
    out = capsys.readouterr().out
    assert f"{path}:{line}: {key}:" in out


def test_a_pick_with_no_feature_stops_the_script_with_nothing_dispatched(tmp_path, capsys):
    path = write(
        tmp_path,
        GOOD.replace('name = "Q"\nlabel = "target.13"', 'name = "Q"\ntype = "corner"\nat = { ext_left = [3, 3] }'),
    )
    script = load_script(path, load_catalogue())
    runner = ScriptedSession(script, log=lambda _line: None)
    try:
        with pytest.raises(PickFailedError) as e:
            runner.run_operation(script.operations[0])
        assert e.value.line == 16 and "no corner within 12 px of the click" in e.value.reason
        assert not runner.sites.ground.operations  # nothing went up the link
    finally:
        runner.close()
    assert main(["run", str(path)]) == 2
    assert "not dispatched" in capsys.readouterr().out
