"""The workstation in a real browser: headless Chromium loads the page, connects, and draws the controls.

The controls exist only as messages over the page's websocket (the HTML itself is an empty client), so
finding them in the rendered DOM proves the page connected to the server and built its interface.
"""

import shutil
import subprocess
import threading
import time

from app.serve import Workstation
from app.station import StationConfig

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"  # installed by `make` (Debian package)


LABELS = (
    "teleservo",
    "E-STOP",
    "Operation",
    "dispatch to the remote",
    "Cameras",
    "Arm joints (deg)",
    "gripper opening (mm)",
    "Camera heads",
)


def dump_dom(url: str, profile) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            CHROMIUM,
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--disable-background-networking",
            f"--user-data-dir={profile}",
            "--virtual-time-budget=20000",
            "--dump-dom",
            url,
        ],
        capture_output=True,
        text=True,
        timeout=180,
    )


def test_the_page_loads_connects_and_shows_the_ground_station_controls(tmp_path, free_port):
    port = free_port
    ws = Workstation("127.0.0.1", port, StationConfig(scene="home", delay_s=1.0))
    thread = threading.Thread(target=ws.run, daemon=True)
    thread.start()
    try:
        time.sleep(2.0)
        # A first Chromium start on a fresh profile can end before the websocket has delivered the
        # interface (seen once in four on this machine); a second look tells a slow start from a
        # broken page, which fails both times.
        for attempt in range(2):
            out = dump_dom(f"http://127.0.0.1:{port}/", tmp_path / f"profile{attempt}")
            missing = [label for label in LABELS if label not in out.stdout]
            if out.returncode == 0 and not missing:
                break
        assert out.returncode == 0, out.stderr[-500:]
        assert not missing, f"not on the page: {missing}"
    finally:
        ws.close()
        thread.join(timeout=10)
