"""The workstation page: the ground station in the browser.

What the page shows comes over the link: the remote's camera images (each a downlink delay old, with
its frame id and age), its telemetry and notes, the link's state; beside them the local predictive
model, in 3-D and as a predicted camera image. What the operator does goes to the station as an
action (callbacks only queue); the station's loop sends it over the link.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import viser

from app.scene import SceneView
from app.station import OPERATIONS, Station, StationConfig
from sim.assets import load_model
from sim.world import ARM_JOINTS, HEADS

IMAGE_PERIOD_S = 0.25
SCENE_PERIOD_S = 0.2  # the 3-D view at most 5 times a second, and only what moved
CAMERAS = {
    "ext_left": "external left",
    "ext_right": "external right",
    "palm_left": "palm left",
    "palm_right": "palm right",
}


class Workstation:
    def __init__(self, host: str, port: int, config: StationConfig) -> None:
        self.station = Station(config)
        self.server = viser.ViserServer(host=host, port=port)
        self.server.gui.configure_theme(control_width="large")
        # the cell is under a metre across: start beside it, not three metres out
        self.server.initial_camera.position = (1.1, -1.3, 1.0)
        self.server.initial_camera.look_at = (0.0, 0.0, 0.3)
        self.model = load_model()  # the nominal model: the 3-D view draws the local prediction
        self.scene = SceneView(self.server, self.model)
        self._stop = threading.Event()
        self._synced_controls = False
        self._build_gui(config)

    # --- GUI -------------------------------------------------------------------------------------
    def _build_gui(self, config: StationConfig) -> None:
        gui = self.server.gui
        where = config.remote or "in this process"
        gui.add_markdown(
            f"**teleservo** ground station · remote {where} · scene {config.scene} · "
            f"delay {config.delay_s:.2f} s each way"
        )
        self.link_md = gui.add_markdown("link: starting…")
        self.remote_md = gui.add_markdown("")
        with gui.add_folder("Safety"):
            stop = gui.add_button("E-STOP", color="red")
            stop.on_click(lambda _: self.station.estop())
            reset = gui.add_button("reset e-stop")
            reset.on_click(lambda _: self.station.reset())
        with gui.add_folder("Operation"):
            self.kind = gui.add_dropdown("kind", tuple(OPERATIONS), initial_value="positioning")
            preview = gui.add_button("preview on the local model")
            preview.on_click(lambda _: self.station.preview(self.kind.value))
            dispatch = gui.add_button("dispatch to the remote")
            dispatch.on_click(lambda _: self.station.dispatch(self.kind.value))
            abort = gui.add_button("abort")
            abort.on_click(lambda _: self.station.abort())
            self.operation_md = gui.add_markdown("")
        self.images = {}
        with gui.add_folder("Cameras"):
            blank = np.zeros((480, 640, 3), np.uint8)
            for name, label in CAMERAS.items():
                self.images[name] = gui.add_image(blank, label=f"{label} (remote, delayed)", format="jpeg")
            self.predicted = gui.add_image(blank, label="external left (local prediction)", format="jpeg")
        kin = self.station.believed.kinematics
        cols = kin.columns(ARM_JOINTS)
        lower, upper = kin.model.lowerPositionLimit[cols], kin.model.upperPositionLimit[cols]
        self.joint_sliders = []
        with gui.add_folder("Arm joints (deg)"):
            for i, j in enumerate(ARM_JOINTS):
                s = gui.add_slider(j, float(np.degrees(lower[i])), float(np.degrees(upper[i])), 0.5, 0.0)
                s.on_update(lambda _: self._send_joints())
                self.joint_sliders.append(s)
            g = gui.add_slider("gripper opening (mm)", 0.0, 40.0, 0.5, 30.0)
            g.on_update(lambda _: self.station.gripper(g.value / 1000.0))
        self.head_sliders: dict[str, list[viser.GuiSliderHandle]] = {}
        with gui.add_folder("Camera heads (deg)"):
            for head in HEADS:
                pan = gui.add_slider(f"{head} pan", -60.0, 60.0, 0.5, 0.0)
                tilt = gui.add_slider(f"{head} tilt", -45.0, 45.0, 0.5, 0.0)
                self.head_sliders[head] = [pan, tilt]
                for s in (pan, tilt):
                    s.on_update(self._head_callback(head))
        self.notes_md = gui.add_markdown("")

    def _send_joints(self) -> None:
        if self._synced_controls:
            self.station.joints(np.radians([s.value for s in self.joint_sliders]))

    def _head_callback(self, head: str):
        def cb(_: viser.GuiEvent) -> None:
            if self._synced_controls:
                pan, tilt = self.head_sliders[head]
                self.station.aim(head, np.radians(pan.value), np.radians(tilt.value))

        return cb

    def _sync_controls(self, joints: dict[str, float]) -> None:
        """Once, at the first telemetry: the sliders start where the remote is, not at zero."""
        for s, j in zip(self.joint_sliders, ARM_JOINTS, strict=True):
            s.value = float(np.degrees(joints[j]))
        for head, (pan, tilt) in HEADS.items():
            self.head_sliders[head][0].value = float(np.degrees(joints[pan]))
            self.head_sliders[head][1].value = float(np.degrees(joints[tilt]))
        self._synced_controls = True

    # --- loop ------------------------------------------------------------------------------------
    def run(self) -> None:
        """The station's loop, with the page refreshed from it at its own rates."""
        threading.Thread(target=self._page_loop, name="page", daemon=True).start()
        self.station.run()

    def _page_loop(self) -> None:
        st = self.station
        st.ready.wait()
        shown: dict[str, int] = {}
        next_image = next_scene = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            v = st.view
            self.link_md.content = v.link
            self.remote_md.content = v.remote
            self.operation_md.content = v.operation
            self.notes_md.content = "  \n".join(v.notes)
            t = st.link.telemetry
            if t is not None and not self._synced_controls:
                self._sync_controls(t["joints"])
            if now >= next_image:
                next_image = now + IMAGE_PERIOD_S
                for cam, handle in self.images.items():
                    im = st.link.images.get(cam)
                    if im is not None and shown.get(cam) != im.frame:
                        handle.image = im.decode()
                        shown[cam] = im.frame
                if st.local is not None and st.local.last_image is not None:
                    self.predicted.image = st.local.last_image
            if now >= next_scene and st.local is not None:
                next_scene = now + SCENE_PERIOD_S
                self.scene.update(st.local.world.data)
            time.sleep(0.05)

    def close(self) -> None:
        self._stop.set()
        self.station.close()
        self.server.stop()


def serve(
    host: str = "127.0.0.1",
    port: int = 8080,
    scene: str = "fixture",
    delay_s: float = 0.0,
    remote: str | None = None,
    seed: int = 0,
    key_file: Path | None = None,
    log_path: Path | None = None,
    jitter_s: float = 0.0,
    loss: float = 0.0,
    in_process: bool = False,
) -> None:
    """The workstation. The remote site runs as a child process (its own interpreter, so the page and
    the station never hold up its control loop), or in a thread of this one with ``in_process``, or is
    another machine's (``remote``)."""
    child = None
    if remote is None and not in_process:
        from app.remote_child import start_remote_child

        child = start_remote_child(scene, seed, delay_s, jitter_s, loss)
        remote, key_file = child.address, child.key_file
    where = "in this process" if remote is None else ("a child process at " if child else "") + remote
    config = StationConfig(scene, seed, delay_s, remote, key_file, log_path, jitter_s=jitter_s, loss=loss)
    ws = Workstation(host, port, config)
    print(
        f"teleservo workstation on http://{host}:{port}  (scene {scene}, delay {delay_s:.2f} s each way, "
        f"remote {where}; session log {log_path}; Ctrl-C to stop)",
        flush=True,
    )
    try:
        ws.run()
    except KeyboardInterrupt:
        pass
    finally:
        ws.close()
        if child is not None:
            child.close()
