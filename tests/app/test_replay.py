"""The session log replays what the operator saw and when: every image at its arrival time, a delay
after the remote took it, and every result with its reason."""

from __future__ import annotations

from dataclasses import replace

from app.cli import main
from app.replay import timeline
from servo.operation import TargetPoint
from sim.calibration import CalibrationError, true_calibration
from sim.experiment import spec
from sim.link.channel import LinkSettings
from sim.linked import LinkedSites
from sim.world import World


def test_the_log_replays_what_arrived_when_it_arrived(tmp_path, capsys):
    world = World()
    world.reset("home")
    believed = CalibrationError.sample(0).believed(true_calibration(world.model))
    log = tmp_path / "session.log"
    ls = LinkedSites(world, believed, LinkSettings.symmetric(1.0), log_path=log)
    s = spec("positioning")
    bad = replace(s, features=(TargetPoint("P", 42), *s.features[1:]))  # no such target anywhere
    received = []
    op = ls.ground.dispatch(bad)
    for _ in range(round(4.0 / ls.dt)):
        ls.step()
        received += [(m.received, m.kind) for m in ls.ground.last_poll]
    ls.close()
    seen = list(timeline(log))
    images = [x for x in seen if x.image is not None]
    assert len(images) >= 8
    assert [x.at for x in images] == [t for t, k in received if k == "image"]
    for x in images:
        flight = float(x.text.split(", ")[-1].split(" s in flight")[0])
        assert flight >= 1.0 - 1e-9  # what the operator saw was at least a downlink delay old
    result = [x for x in seen if x.text.startswith(f"result op {op}")]
    assert len(result) == 1 and "rejected" in result[0].text and "target 42" in result[0].text
    assert result[0].at >= 2.0  # a round trip after it was sent at 0
    out = tmp_path / "frames"
    assert main(["replay", str(log), "--images", str(out)]) == 0
    assert len(list(out.glob("*.jpg"))) == len(images)
    out_text = capsys.readouterr().out
    assert "target 42" in out_text
    # the header says the link's settings, and times run from the session's start
    assert "link uplink" in out_text and "times from the session's start" in out_text
    first = next(line for line in out_text.splitlines() if line.strip().endswith("s") is False and " s  " in line)
    assert float(first.split()[0]) < 1.0


def test_a_file_that_is_not_a_log_is_refused_with_the_reason(tmp_path, capsys):
    bogus = tmp_path / "notes.txt"
    bogus.write_text("not a log")
    assert main(["replay", str(bogus)]) == 2
    assert "is not a teleservo session log" in capsys.readouterr().out
