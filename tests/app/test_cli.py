"""The teleservo command: camera check images, bench JSON, and refusing bad arguments."""

import json
import re
import threading

import cv2
import numpy as np
import pytest
from waiting import until

from app.camera_check import TRUE_BGR, write_camera_check
from app.cli import main
from app.serve import Workstation
from app.station import StationConfig
from sim.render import CAMERA_NAMES, mujoco_camera
from sim.world import ARM_JOINTS, World


def test_camera_check_draws_targets_where_the_true_camera_projects_them(tmp_path, catalogue):
    paths = write_camera_check(tmp_path, "floppy", believed_seed=2)
    assert sorted(p.name for p in paths) == sorted(f"floppy_{c}.png" for c in CAMERA_NAMES)
    world = World()
    world.reset("floppy")
    cam = mujoco_camera(world.model, world.data, "ext_left")
    img = cv2.imread(str(tmp_path / "floppy_ext_left.png"))
    assert img.shape == (480, 640, 3)
    green = np.all(img == np.array(TRUE_BGR), axis=2) | (
        (img[..., 1] > 150) & (img[..., 0] < 120) & (img[..., 2] < 120)
    )
    f = catalogue["target.6"]
    P = f.points[0]
    pos, R = world.body_pose(f.body)
    u, v = cam.project(pos + R @ P).round().astype(int)
    ring = green[v - 9 : v + 10, u - 9 : u + 10]
    assert ring.sum() >= 10, "no green ring drawn around target 6"


def test_bench_sim_writes_its_keys(tmp_path, capsys):
    out = tmp_path / "bench.json"
    out.write_text(json.dumps({"kept": 1}))
    assert main(["bench", "sim", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["kept"] == 1
    for key in ("render_ms_per_frame", "render_ms_per_stereo_pair", "physics_realtime_factor"):
        assert data[key] > 0
    assert data["render_ms_per_stereo_pair"] > data["render_ms_per_frame"] * 0.5
    assert "stereo pair" in capsys.readouterr().out


def test_bench_tracking_writes_its_keys_and_meets_the_accuracy_goals(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "tracking", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    for key in ("edge_window_us", "ssd_20x20_us", "klt_20x20_us", "stereo_network_ms", "stereo_network_one_by_one_ms"):
        assert data[key] > 0
    # accuracy is deterministic (rendered images, fixed clicks); only speed depends on the machine
    assert data["edge_rms_px"] <= 0.1 and data["edge_angle_rms_deg"] <= 0.1
    assert data["corner_rms_px"] <= 0.15
    assert data["ssd_rms_px"] <= 0.1
    # the peer is handed a clean frame: on the marker's sub-pixel shifts both are near 0.02 px, and
    # SSD no worse than KLT by more than a tenth (a KLT fed a wrapped uint8 frame was 2.4 px off)
    assert data["klt_shift_median_px"] <= 0.05
    assert data["ssd_shift_median_px"] <= 1.1 * data["klt_shift_median_px"]
    assert "paper 1500 us" in capsys.readouterr().out


def test_unknown_bench_section_is_refused(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bench", "warp"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_the_workstation_commands_the_remote_over_the_link_and_shows_what_comes_back(free_port):
    ws = Workstation("127.0.0.1", free_port, StationConfig(scene="home", delay_s=0.3))
    thread = threading.Thread(target=ws.run, daemon=True)
    thread.start()
    st = ws.station
    try:
        assert until(lambda: st.link.telemetry is not None and ws.arm.synced, 60)
        start = np.array([st.link.telemetry["joints"][j] for j in ARM_JOINTS])
        # the operator drags j1's slider by 10 degrees and j4's far beyond its limit
        target = start.copy()
        target[0] += np.radians(10.0)
        target[3] = np.radians(400.0)
        st.joints(target)

        def j1_there() -> bool:
            q = st.link.telemetry["joints"]
            return abs(np.degrees(q["j1"] - start[0]) - 10.0) < 0.2

        assert until(j1_there, 60)
        assert until(lambda: "j4 at its upper position limit" in ws.notes_md.content, 30), (
            ws.notes_md.content,
            st.link.notes,
        )
        # the downlink's delay as measured on its messages: never under the link's 0.3 s (what the station
        # adds on a busy machine, 0.2 s on a slow day, is the page's to show, not this test's to bound)
        shown = re.search(r"downlink (\d+\.\d+) s", ws.link_md.content)
        assert "link up" in ws.link_md.content and shown is not None, ws.link_md.content
        assert float(shown.group(1)) >= 0.3 - 0.005, ws.link_md.content
        # the remote's images arrived on the page's screens
        assert until(lambda: ws._shown.get("ext_left", ("", -1))[0] == "live", 30)
        assert ws.screens._images[0].image.mean() > 20
        st.estop()
        assert until(lambda: "E-STOP" in ws.remote_md.content, 30)
    finally:
        ws.close()
        thread.join(timeout=10)


def test_every_operation_the_page_offers_is_a_well_formed_spec():
    """The page's list: each entry builds a spec the remote will take (an approach, which needs a
    taught goal image, is not among them in the fixture scene), the swapped roles included."""
    from servo.fixture import FIXTURE_OPERATIONS

    for name, build in FIXTURE_OPERATIONS.items():
        s = build()
        assert s.problems() == [], (name, s.problems())
    assert FIXTURE_OPERATIONS["alignment, the hand holding the line"]().hand == "lines"
