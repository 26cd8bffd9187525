"""`teleservo campaign`: a sweep to a table, a summary and a plot; the same figures serially, over two
worker processes and on a local Ray cluster; a campaign that resumes; crashed workers survived; bad
campaigns refused before anything runs, naming the file, line and key."""

import math
import os
import shutil
import socket
from pathlib import Path

import pandas
import pytest

import app.campaign as campaign_module
from app.campaign import load_campaign, run_campaign
from app.campaign.pool import Crashed, run_all
from app.campaign.runs import Run, execute
from app.campaign.table import COLUMNS, read_rows
from app.cli import main

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "campaign.toml"
quiet = lambda _line: None  # noqa: E731


def figures(rows: list[dict]) -> list[dict]:
    """Everything a run measured but its wall time (and the commit), nan as None so that rows compare."""
    return [
        {
            k: (None if isinstance(v, float) and math.isnan(v) else v)
            for k, v in r.items()
            if k not in ("wall_s", "commit")
        }
        for r in rows
    ]


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    return out, run_campaign(load_campaign(EXAMPLE, out), workers=1, log=quiet, progress=False)


def test_the_example_campaign_measures_the_papers_claim(serial):
    out = serial[0]
    table = pandas.read_csv(out / "runs.csv")
    assert list(table.columns) == list(COLUMNS) and len(table) == 4
    # in the campaign's order: seed order within each cell
    assert list(zip(table.calibration_scale, table.seed, strict=True)) == [(0, 1), (0, 2), (2, 1), (2, 2)]
    assert table.ok.all() and (table.status == "converged").all()
    # the servo's accuracy does not depend on the calibration; look-then-move's does
    assert table.error_mm.max() < 0.2
    at2 = table[table.calibration_scale == 2]
    assert at2.peer_mm.min() > 20 * table.error_mm.max()
    summary = pandas.read_csv(out / "summary.csv")
    assert len(summary) == 2 and (summary.success_rate == 1.0).all()
    assert summary.error_mm_max.tolist() == [
        table[table.calibration_scale == s].error_mm.max() for s in summary.calibration_scale
    ]
    assert (out / "plot.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_two_worker_processes_give_the_serial_runs_figures(serial, tmp_path):
    rows = run_campaign(load_campaign(EXAMPLE, tmp_path), workers=2, log=quiet, progress=False)
    assert figures(rows) == figures(serial[1])
    assert figures(read_rows(tmp_path / "runs.csv")) == figures(read_rows(serial[0] / "runs.csv"))


def test_a_local_ray_cluster_gives_the_serial_runs_figures(serial, tmp_path):
    rows = run_campaign(load_campaign(EXAMPLE, tmp_path), workers=2, ray="local", log=quiet, progress=False)
    assert figures(rows) == figures(serial[1])


def test_a_campaign_resumes_where_its_table_ends(serial, tmp_path, monkeypatch):
    shutil.copy(serial[0] / "runs.csv", tmp_path / "runs.csv")
    wider = tmp_path / "wider.toml"
    wider.write_text(EXAMPLE.read_text().replace("seeds = [1, 2]", "seeds = [1, 2, 3]"))
    ran = []
    monkeypatch.setattr(campaign_module, "execute", lambda run: ran.append(run) or execute(run))
    rows = run_campaign(load_campaign(wider, tmp_path), workers=1, log=quiet, progress=False)
    assert sorted((r.calibration_scale, r.seed) for r in ran) == [(0.0, 3), (2.0, 3)]  # only the runs not in it
    assert [(r["calibration_scale"], r["seed"]) for r in rows] == [(0, 1), (0, 2), (0, 3), (2, 1), (2, 2), (2, 3)]
    old = {(r["calibration_scale"], r["seed"]): r for r in figures(serial[1])}
    assert all(old[(r["calibration_scale"], r["seed"])] == r for r in figures(rows) if r["seed"] < 3)


def test_a_run_that_fails_is_a_row_with_its_reason(tmp_path):
    row = execute(Run("fixture", "script", 1.0, "default", 1, str(tmp_path / "gone.toml"), 3.0))
    assert row["status"] == "failed" and not row["ok"]
    assert "gone.toml" in row["reason"] and "cannot read" in row["reason"]
    assert math.isnan(row["error_mm"]) and row["seed"] == 1


# -- workers that die -----------------------------------------------------------------------------------
def die_or_square(item: tuple[str, int, str]) -> int:
    """A run's function for the pool: "die" kills its worker every time, "die once" only the first."""
    what, n, marker = item
    if what == "die" or (what == "die once" and not os.path.exists(marker)):
        Path(marker).touch()
        os._exit(9)  # as a segfault or the OOM killer ends a worker: no exception, no goodbye
    return n * n


def test_a_worker_that_dies_costs_only_its_run(tmp_path):
    items = [("ok", n, "") for n in range(6)]
    items[2] = ("die once", 2, str(tmp_path / "once"))
    items[4] = ("die", 4, str(tmp_path / "always"))
    out = run_all(die_or_square, items, workers=2, progress=False)
    assert out[:4] == [0, 1, 4, 9] and out[5] == 25  # retried once: the run that died once succeeds
    assert isinstance(out[4], Crashed) and "twice" in out[4].reason  # dies again alone: recorded


# -- refused before anything runs -----------------------------------------------------------------------
SWEEP = '[[sweep]]\nscene = "home"\noperations = ["positioning"]\nseeds = [1]\n'


@pytest.mark.parametrize(
    ("text", "line", "key", "reason"),
    [
        (
            '[[sweep]]\nscene = "moon"\noperations = ["positioning"]\nseeds = [1]\n',
            2,
            "sweep[1].scene",
            "unknown scene",
        ),
        (
            '[[sweep]]\nscene = "home"\noperations = ["jog"]\nseeds = [1]\n',
            3,
            "sweep[1].operations",
            "unknown operation",
        ),
        (SWEEP + "colour = 3\n", 5, "sweep[1].colour", "unknown key"),
        ('[campaign]\nname = "x"\nowner = "me"\n' + SWEEP, 3, "campaign.owner", "unknown key"),
        (SWEEP.replace("seeds = [1]", "seeds = []"), 4, "sweep[1].seeds", "no runs"),
        ('[campaign]\nname = "nothing"\n', 1, "sweep", "no [[sweep]]"),
        (SWEEP + 'world_errors = ["10,3,0,0"]\n', 5, "sweep[1].world_errors", "where the model has them"),
        (SWEEP + "calibration_scales = [1, -1]\n", 5, "sweep[1].calibration_scales", "not in [0, 10]"),
        (SWEEP + "delay_s = 3\n", 5, "sweep[1].delay_s", "no operation of this sweep goes through the link"),
        ('[[sweep]]\nscripts = ["missing.toml"]\nseeds = [1]\n', 2, "sweep[1].scripts", "cannot read the script"),
        ("[[sweep]\n", 1, "-", "not valid TOML"),
    ],
)
def test_a_bad_campaign_is_refused_with_file_line_and_key(tmp_path, capsys, text, line, key, reason):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    assert main(["campaign", str(path), "--out", str(tmp_path / "out"), "--workers", "1"]) == 2
    said = capsys.readouterr().out
    assert f"{path}:{line}: {key}: " in said and reason in said, said
    assert not (tmp_path / "out").exists()  # nothing ran


@pytest.mark.parametrize("listening", [False, True], ids=["nothing there", "a port that is not Ray's"])
def test_a_ray_address_that_does_not_answer_is_refused(tmp_path, capsys, listening):
    # a port that takes the connection and says nothing: Ray's own client would retry there for 40 s
    server = socket.create_server(("127.0.0.1", 0)) if listening else None
    address = f"127.0.0.1:{server.getsockname()[1] if server else 9}"
    try:
        assert main(["campaign", str(EXAMPLE), "--out", str(tmp_path / "out"), "--ray", address]) == 2
    finally:
        if server:
            server.close()
    said = capsys.readouterr().out
    assert f"--ray {address}: " in said
    assert ("no Ray cluster answers there within 8 s" if listening else "the cluster does not answer") in said
    assert not (tmp_path / "out").exists()
