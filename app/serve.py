"""The first live page: the workcell in 3-D, the external and palm camera pairs, and jog controls.

Physics runs in real time in one thread, which also renders (the GL context lives there). The UI
callbacks only write targets under a lock: sliders set joint targets that a jog loop turns into
joint-velocity commands, so every motion goes through the same speed and position limits as a
controller's would, and every limit stop is shown to the operator.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np
import viser

from app.scene import SceneView
from sim.render import CAMERA_NAMES, Renderer
from sim.scenarios import SCENARIOS
from sim.world import ARM_JOINTS, HEADS, World

JOG_GAIN = 3.0  # 1/s: joint speed per radian of distance to the slider's target
IMAGE_PERIOD_S = 0.2
SCENE_PERIOD_S = 1 / 30
CAMERA_LABELS = {
    "ext_left": "external left",
    "ext_right": "external right",
    "palm_left": "palm left",
    "palm_right": "palm right",
}


@dataclass
class Targets:
    """What the operator asked for; written by UI callbacks, read by the physics thread."""

    arm: np.ndarray
    heads: dict[str, list[float]] = field(default_factory=lambda: {h: [0.0, 0.0] for h in HEADS})
    gripper: float = 0.0
    reset_to: str | None = None


class Workstation:
    def __init__(self, host: str, port: int, scenario: str) -> None:
        self.world = World()
        self.world.reset(scenario)
        self.lock = threading.Lock()
        self.targets = Targets(arm=self.world.arm_q)
        self.targets.gripper = float(self.world.data.ctrl[self.world.model.actuator("gripper").id])
        self.server = viser.ViserServer(host=host, port=port)
        self.server.gui.configure_theme(control_width="large")
        self.scene = SceneView(self.server, self.world.model)
        self.scene.update(self.world.data, everything=True)
        self._build_gui(scenario)
        self._stop = threading.Event()

    # --- GUI -------------------------------------------------------------------------------------
    def _build_gui(self, scenario: str) -> None:
        gui = self.server.gui
        gui.add_markdown("**teleservo** — workcell (simulated robot site)")
        self.status = gui.add_markdown("starting…")
        with gui.add_folder("Scenario"):
            self.scenario = gui.add_dropdown("start state", tuple(SCENARIOS), initial_value=scenario)
            reset = gui.add_button("reset")

            @reset.on_click
            def _(_: viser.GuiEvent) -> None:
                with self.lock:
                    self.targets.reset_to = self.scenario.value

        self.images = {}
        with gui.add_folder("Cameras"):
            blank = np.zeros((480, 640, 3), np.uint8)
            for name in CAMERA_NAMES:
                self.images[name] = gui.add_image(blank, label=CAMERA_LABELS[name], format="jpeg", jpeg_quality=80)
        lower, upper = self.world.position_limits
        self.joint_sliders = []
        with gui.add_folder("Arm joints (deg)"):
            for i, j in enumerate(ARM_JOINTS):
                s = gui.add_slider(
                    j,
                    float(np.degrees(lower[i])),
                    float(np.degrees(upper[i])),
                    0.5,
                    float(np.degrees(self.targets.arm[i])),
                )
                s.on_update(self._arm_callback(i))
                self.joint_sliders.append(s)
            g = gui.add_slider("gripper opening (mm)", 0.0, 40.0, 0.5, 1000 * self.targets.gripper)

            @g.on_update
            def _(_: viser.GuiEvent) -> None:
                with self.lock:
                    self.targets.gripper = g.value / 1000.0

        with gui.add_folder("Camera heads (deg)"):
            for head in HEADS:
                for k, axis in enumerate(("pan", "tilt")):
                    lim = 60.0 if axis == "pan" else 45.0
                    s = gui.add_slider(f"{head} {axis}", -lim, lim, 0.5, 0.0)
                    s.on_update(self._head_callback(head, k, s))
        self.events_md = gui.add_markdown("")

    def _arm_callback(self, i: int):
        def cb(event: viser.GuiEvent) -> None:
            with self.lock:
                self.targets.arm[i] = np.radians(self.joint_sliders[i].value)

        return cb

    def _head_callback(self, head: str, k: int, slider: viser.GuiSliderHandle):
        def cb(event: viser.GuiEvent) -> None:
            with self.lock:
                self.targets.heads[head][k] = np.radians(slider.value)

        return cb

    # --- loop ------------------------------------------------------------------------------------
    def run(self) -> None:
        renderer = Renderer(self.world.model)
        dt = self.world.timestep
        t_wall0, t_sim0 = time.perf_counter(), self.world.time
        next_scene = next_image = 0.0
        while not self._stop.is_set():
            with self.lock:
                self._apply_targets()
            # Step as many physics steps as wall time asks for, so the cell runs in real time.
            behind = (time.perf_counter() - t_wall0) - (self.world.time - t_sim0)
            n = int(np.clip(behind / dt, 0, 50))
            if n:
                self.world.step(n)
            now = time.perf_counter()
            if now >= next_scene:
                self.scene.update(self.world.data)
                next_scene = now + SCENE_PERIOD_S
            if now >= next_image:
                for name in CAMERA_NAMES:
                    self.images[name].image = renderer.render(self.world.data, name)
                self._show_status(time.perf_counter() - now)
                next_image = time.perf_counter() + IMAGE_PERIOD_S
                t_wall0, t_sim0 = time.perf_counter(), self.world.time  # rendering time is not owed to physics
            if n == 0:
                time.sleep(dt)

    def _apply_targets(self) -> None:
        t = self.targets
        if t.reset_to is not None:
            self.world.reset(t.reset_to)
            t.arm = self.world.arm_q
            for i, s in enumerate(self.joint_sliders):
                s.value = float(np.degrees(t.arm[i]))
            t.reset_to = None
            self.scene.update(self.world.data, everything=True)
        v = JOG_GAIN * (t.arm - self.world.arm_q)
        self.world.command_joint_velocity(np.clip(v, -self.world.speed_limits, self.world.speed_limits))
        self.world.set_gripper(t.gripper)
        for head, (pan, tilt) in t.heads.items():
            self.world.aim_head(head, pan, tilt)

    def _show_status(self, render_s: float) -> None:
        q = np.degrees(self.world.arm_q)
        self.status.content = (
            f"sim time {self.world.time:7.1f} s · disk in {self.world.disk_holder} · "
            f"4 cameras rendered in {1000 * render_s:.0f} ms  \n"
            "joints " + " ".join(f"{j} {a:+6.1f}°" for j, a in zip(ARM_JOINTS, q, strict=True))
        )
        events = [e for e in self.world.events if e.kind == "position"]
        if events:
            self.events_md.content = "**Limits:** " + " · ".join(e.message for e in events[-3:])

    def close(self) -> None:
        self._stop.set()
        self.server.stop()


def serve(host: str = "127.0.0.1", port: int = 8080, scenario: str = "floppy") -> None:
    ws = Workstation(host, port, scenario)
    print(f"teleservo workstation on http://{host}:{port}  (scenario {scenario}; Ctrl-C to stop)", flush=True)
    try:
        ws.run()
    except KeyboardInterrupt:
        pass
    finally:
        ws.close()
