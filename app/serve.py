"""The workstation page: the ground station in the browser.

What the page shows comes over the link: the remote's camera images (each a downlink delay old, with
its frame id and age), its telemetry and notes, the link's state; beside them the local predictive
model, in 3-D and as a predicted camera image. What the operator does goes to the station as an
action (callbacks only queue); the station's loop sends it over the link.
"""

from __future__ import annotations

import threading
import time
from collections import deque

import numpy as np
import viser
from viser import uplot

from app.page import overlays
from app.page.arm import ArmControls
from app.page.deadman import HELD_COMMAND_S, HOLD_TICK_HZ, HoldHandle
from app.page.guide import GuidePanel, OruGuidePanel
from app.page.lease import Lease
from app.page.panel import SessionPanel
from app.page.scene3d import Scene3D
from app.page.screens import Click, Screens
from app.remote_child import RemoteSupervisor
from app.scene import SceneView
from app.session.operations import RIGS
from app.station import Station, StationConfig
from sim.assets import load_model
from sim.world import HEADS

PHANTOM_PERIOD_S = 0.07  # the predicted hand over the images up to 14 times a second, while it moves
TEXT_PERIOD_S = 0.5
IMAGE_PERIOD_S = 0.04  # a delayed image reaches its screen within this of its arrival
SCENE_PERIOD_S = 0.2  # the 3-D view at most 5 times a second, and only what moved
JOG_AXES = {"x": 0, "y": 1, "z": 2, "about x": 3, "about y": 4, "about z": 5}  # world axes, at the palm


class Workstation:
    def __init__(
        self,
        host: str,
        port: int,
        config: StationConfig,
        guided: bool = False,
        supervisor: RemoteSupervisor | None = None,
    ) -> None:
        self.station = Station(config, supervisor)
        self._stop = threading.Event()
        self.server = viser.ViserServer(host=host, port=port)
        try:
            self._build(guided)
        except BaseException:
            # a Ctrl-C or a SIGTERM while the page is built: the server's threads would keep the
            # process alive with nobody left to stop them
            self.close()
            raise

    def _build(self, guided: bool) -> None:
        self.server.gui.configure_theme(control_width="large")
        # the cell is under a metre across: start beside it, not three metres out
        self.server.initial_camera.position = (1.1, -1.3, 1.0)
        self.server.initial_camera.look_at = (0.0, 0.0, 0.3)
        self.model = load_model()  # the nominal model: the 3-D view draws the local prediction
        self.scene = SceneView(self.server, self.model)
        self.screens = Screens(self.server, self._clicked)
        self.scene3d = Scene3D(self.server, self.station.believed, self.scene.meshes)
        self._overlays_dirty = True
        self._shown: dict[str, tuple] = {}  # what each screen shows: ("live" or "held", frame)
        self._phantom_joints: dict[str, float] | None = None
        self._running_drawn: float | None = None
        self._held = False  # whether the screens show an operation's held frames
        self._next_text = 0.0
        self._phantom_at = 0.0
        self._predicted_shown: np.ndarray | None = None  # the model's image on the page now
        # what the page took, for `teleservo bench ui`: the last few hundred of each
        self.timings: dict[str, deque] = {
            k: deque(maxlen=500)
            for k in ("image_latency_ms", "overlay_ms", "overlays_drawn", "phantom_drawn", "clicks_in", "picks_done")
        }
        self.lease = Lease()
        self.server.on_client_connect(self._connected)
        self.server.on_client_disconnect(self._disconnected)
        # set when the overlays change (a pick answered, a guide's step): the page's loop wakes and draws
        # them at once instead of at its next image tick (up to 60 ms of a click's 70-160)
        self._page_wake = threading.Event()
        self._build_gui(self.station.config, guided)

    # --- GUI -------------------------------------------------------------------------------------
    def _build_gui(self, config: StationConfig, guided: bool = False) -> None:
        gui = self.server.gui
        where = config.remote or "in this process"
        gui.add_markdown(
            f"**teleservo** ground station · remote {where} · scene {config.scene} · "
            f"delay {config.delay_s:.2f} s each way"
        )
        self.link_md = gui.add_markdown("link: starting…")
        self.remote_md = gui.add_markdown("")
        # always at the top: the stop (any browser's), the link and the remote as they stand, the lease
        stop = gui.add_button("E-STOP", color="red")
        stop.on_click(lambda _: self.station.estop())
        reset = gui.add_button("reset e-stop")
        reset.on_click(self._guard(lambda _: self.station.reset()))
        self.lease_md = gui.add_markdown(self.lease.describe())
        take = gui.add_button("take control")
        take.on_click(lambda e: self.lease.take(e.client_id))
        # the guided demo's folder open: the ORU's in its scene, the floppy's elsewhere
        oru = config.scene == "oru"
        self.guide = GuidePanel(self.server, self.station, self._guide_said, self._guard, open_=guided and not oru)
        self.oru_guide = OruGuidePanel(self.server, self.station, self._guide_said, self._guard, open_=oru)
        self.panel = SessionPanel(self.server, self.station, self._overlays_changed, self._guard)
        self._build_operator(gui)
        self._build_result(gui)
        self.scene_menu = gui.add_dropdown("scene", ("fixture", "floppy", "oru", "home"), initial_value=config.scene)
        self.scene_menu.on_update(self._guard(lambda _: self.station.scene(self.scene_menu.value)))
        self._build_cameras(gui, config)
        self.arm = ArmControls(gui, self.station, self._guard, HEADS)
        self.notes_md = gui.add_markdown("")

    def _build_operator(self, gui) -> None:
        """The operator's input for the free DOF: the hold handle, and buttons that move while held."""
        with gui.add_folder("Operator (free DOF)"):
            gui.add_markdown(
                "hold the gizmo under the camera screens and pull or turn it (its axes are the world's): "
                "the hand moves that way while you hold it, faster the farther (full speed at 5 cm or 30 "
                "degrees), and stops the moment you let go or the page falls silent. The buttons below "
                "move along the chosen axis while you hold them down, and stop when you let go. In an "
                "alignment either moves only what the task leaves free"
            )
            self.jog_axis = gui.add_dropdown("along", tuple(JOG_AXES), initial_value="z")
            self.jog_speed = gui.add_slider("speed (mm/s, deg/s)", 1.0, 30.0, 1.0, 10.0)
            for sign, label in ((1.0, "move +"), (-1.0, "move -")):
                b = gui.add_button(label)
                # viser ticks a held button and stops when it is let go, the page is lost or the
                # button disabled
                b.on_hold(self._guard(lambda _e, sgn=sign: self._nudge(sgn)), callback_hz=HOLD_TICK_HZ)
        self.hold = HoldHandle(
            self.server,
            self.station.velocity,
            self.lease.allows,
            self._hold_said,
            lambda: float(self.jog_speed.value),
            self.screens.below(0.12),
        )

    def _build_result(self, gui) -> None:
        """The operation's words and its plot of image error against time, remote and predicted."""
        self.operation_md = gui.add_markdown("")
        self.error_plot = gui.add_uplot(
            (np.zeros(1), np.full(1, np.nan), np.full(1, np.nan)),
            (
                uplot.Series(label="s since dispatch"),
                uplot.Series(label="remote (telemetry)", stroke="#1f77b4", width=2),
                uplot.Series(label="local model (predicted)", stroke="#ff7f0e", width=2, dash=[6, 4]),
            ),
            title="largest image error (px)",
            scales={"x": uplot.Scale(time=False), "y": uplot.Scale(distr=3)},
            aspect=1.6,
        )
        self._error_series: dict[float, float] = {}  # remote sim time -> error, for operation _error_op
        self._error_op: int | None = None

    def _build_cameras(self, gui, config: StationConfig) -> None:
        with gui.add_folder("Cameras"):
            # the ORU is grasped on the palm cameras' images: its scene opens on them
            self.rig = gui.add_dropdown(
                "screens", tuple(RIGS), initial_value="palm" if config.scene == "oru" else "external"
            )
            self.rig.on_update(lambda _: self._show_rig())
            if config.scene == "oru":
                self._show_rig()
            look = gui.add_button("view the images")
            look.on_click(lambda e: self.screens.view(e.client))
            cell = gui.add_button("view the cell")
            cell.on_click(lambda e: self._view_cell(e.client))
            blank = np.zeros((480, 640, 3), np.uint8)
            self.predicted = gui.add_image(blank, label="external left (local prediction)", format="jpeg")

    def _connected(self, client: viser.ClientHandle) -> None:
        self.lease.connect(client.client_id)
        client.gui.add_markdown(f"this browser is #{client.client_id}")
        # a new browser starts in front of the images: the operator's main loop is clicking them
        self.screens.view(client)

    def _guard(self, fn):
        """A control's callback that only the lease's holder may fire; the others are told who holds it."""

        def cb(event) -> None:
            who = getattr(event, "client_id", None)
            if who is None:
                return  # the server moved the widget itself (the sliders follow the remote): no command
            if self.lease.allows(who):
                fn(event)
            else:
                self.panel.answer.content = "**refused**: " + self.lease.refusal()

        return cb

    def _disconnected(self, client: viser.ClientHandle) -> None:
        self.hold.disconnected(client.client_id)
        self.lease.disconnect(client.client_id)

    def _hold_said(self, text: str, refused: bool) -> None:
        self.panel.answer.content = ("**refused**: " if refused else "") + text

    def _nudge(self, sign: float) -> None:
        axis = JOG_AXES[self.jog_axis.value]
        twist = np.zeros(6)
        twist[axis] = sign * self.jog_speed.value * (1e-3 if axis < 3 else np.pi / 180)
        self.station.velocity(twist, HELD_COMMAND_S)

    def _clicked(self, c: Click) -> None:
        self.timings["clicks_in"].append(time.perf_counter())
        if self.lease.allows(c.client_id):
            guide = next((g for g in (self.guide, self.oru_guide) if g.wants_clicks), None)
            (guide or self.panel).click(c)
        else:
            self.panel.answer.content = "**refused**: " + self.lease.refusal()

    def _guide_said(self, text: str) -> None:
        self.panel.answer.content = text
        self.panel.refresh()
        self._overlays_changed()

    def _overlays_changed(self) -> None:
        self.timings["picks_done"].append(time.perf_counter())
        self._overlays_dirty = True
        self._page_wake.set()

    def _show_rig(self) -> None:
        self.screens.show(RIGS[self.rig.value])
        self._shown.clear()
        self._overlays_dirty = True

    def _view_cell(self, client: viser.ClientHandle) -> None:
        with client.atomic():
            client.camera.position = (1.1, -1.3, 1.0)
            client.camera.look_at = (0.0, 0.0, 0.3)

    def _refresh_screens(self) -> None:
        """The rig's images on the screens (the held ones while an operation is built), then overlays."""
        st = self.station
        s = st.session
        held = (
            s is not None
            and s.operation is not None
            and s.frames is not None
            and set(s.rig) == set(self.screens.cameras)
            and s.frames.index != st.dispatched_frame  # once dispatched, the operator watches it live
        )
        for cam in self.screens.cameras:
            if held:
                key = ("held", s.frames.index)
                if self._shown.get(cam) != key:
                    self.screens.set_image(cam, s.frames.images[cam], s.frames.index)
                    self._shown[cam] = key
                    self._overlays_dirty = True
                continue
            im = st.link.images.get(cam)
            if im is not None and self._shown.get(cam) != ("live", im.frame):
                self.screens.set_image(cam, im.decode(), im.frame)
                self._shown[cam] = ("live", im.frame)
                self.timings["image_latency_ms"].append(1000 * (st.link.clock.now() - im.arrived))
                self._overlays_dirty = True
        for cam in self.screens.cameras:
            shown = self._shown.get(cam)
            if shown is None:
                continue
            if shown[0] == "held":
                self.screens.caption(cam, f"{cam} · frame {shown[1]} · held while you pick")
            else:
                im = st.link.images[cam]
                delay = st.link.state().downlink_delay_s or 0.0
                self.screens.caption(
                    cam, f"{cam} · frame {im.frame} · {st.link.clock.now() - im.arrived + delay:.1f} s old"
                )
        if s is None or st.local is None:
            return
        self._draw_running()
        if self._overlays_dirty:
            self._overlays_dirty = False
            t = time.perf_counter()
            self._draw_overlays(held)
            self.timings["overlay_ms"].append(1000 * (time.perf_counter() - t))
            self.timings["overlays_drawn"].append(time.perf_counter())
        self._held = held

    def _draw_running(self) -> None:
        """While the remote servoes: what it tracks and the error it closes, as its telemetry says."""
        st = self.station
        t = st.link.telemetry
        d = st.link.operations.get(st.watching) if st.watching is not None else None
        key = (t or {}).get("sim_time_s")
        if key == self._running_drawn:
            return
        self._running_drawn = key
        tracked = (t or {}).get("tracked") or {}
        live = d is not None and d.result is None and tracked and d.spec.rig == self.screens.cameras
        for k, cam in enumerate(self.screens.cameras):
            segs, labels = overlays.running(tracked, d.spec.roles, d.spec.kind, k) if live else ([], [])
            self.screens.draw(cam, "running", segs, labels)

    def _joints_for(self, cam: str, held: bool) -> dict[str, float]:
        """The encoders an image shown was taken at (its cameras' poses)."""
        st, s = self.station, self.station.session
        if held:
            return dict(s.frames.joints)
        im = st.link.images.get(cam)
        return im.joints if im is not None and im.joints else st.local.joints()

    def _draw_phantom(self, held: bool) -> None:
        """The predicted hand over each delayed image, redrawn as the model moves (the predictive display)."""
        st = self.station
        now = st.predicted_now()
        if self._phantom_joints == now:
            return
        self._phantom_joints, self._phantom_at = now, time.perf_counter()
        for cam in self.screens.cameras:
            segs = overlays.phantom(st.session.catalogue, st.local, st.believed, cam, now, self._joints_for(cam, held))
            self.screens.draw(cam, "phantom", segs)
        self.timings["phantom_drawn"].append(self._phantom_at)

    def _draw_overlays(self, held: bool) -> None:
        st, s = self.station, self.station.session
        for cam in self.screens.cameras:
            joints = self._joints_for(cam, held)
            self.screens.draw(cam, "model", overlays.model_wireframe(s.catalogue, st.local, st.believed, cam, joints))
            # the picks belong to the held images: on live ones (an operation dispatched) they would sit
            # where things were, and the run's own overlay shows where they are
            self.screens.draw(cam, "picks", *(overlays.picks(s, cam) if held else ([], [])))
            self.screens.draw(cam, "proposal", *(overlays.proposal(s, cam) if held else ([], [])))
            self.screens.draw(cam, "alternatives", *(overlays.alternatives(s, cam) if held else ([], [])))
        self._phantom_joints = None
        self._draw_phantom(held)

    def _update_scene3d(self) -> None:
        st = self.station
        self.scene3d.cameras(st.local.joints())
        if st.link.telemetry is not None:
            self.scene3d.ghost(st.link.telemetry["joints"])
        s = st.session
        if s is not None:
            self.scene3d.markers({n: f.point3d for n, f in list(s.features.items()) if f.point3d is not None})
            p = st.previews.get(s.operation.kind) if s.operation is not None else None
            if p is not None:
                self.scene3d.path(p.path)

    # --- loop ------------------------------------------------------------------------------------
    def run(self) -> None:
        """The station's loop, with the page refreshed from it at its own rates."""
        threading.Thread(target=self._page_loop, name="page", daemon=True).start()
        self.station.run()

    def _page_loop(self) -> None:
        st = self.station
        st.ready.wait()
        next_image = next_scene = 0.0
        self.panel.refresh()
        self.guide.refresh()
        self.oru_guide.refresh()
        while not self._stop.is_set():
            self.hold.tick()  # a held handle's command renewed, a silent one stopped: before anything slow
            try:
                next_image, next_scene = self._refresh_page(next_image, next_scene)
            except Exception as e:  # the page must outlive one bad refresh (it reads the station's state live)
                self.notes_md.content = f"page refresh failed: {e!r}"
            self._page_wake.wait(0.02)
            self._page_wake.clear()

    def _refresh_page(self, next_image: float, next_scene: float) -> tuple[float, float]:
        st = self.station
        now = time.monotonic()
        if now >= self._next_text:
            # the panel's text twice a second: the link's numbers change every cycle, and each change
            # has the browser lay out and redraw its panel (in software, a share of a core)
            self._next_text = now + TEXT_PERIOD_S
            v = st.view
            for md, text in (
                (self.link_md, v.link),
                (self.lease_md, self.lease.describe()),
                (self.remote_md, v.remote),
                (self.operation_md, v.operation),
                (self.notes_md, "  \n".join(v.notes)),
            ):
                if md.content != text:
                    md.content = text
            self.oru_guide.poll()
        t = st.link.telemetry
        if t is not None and not self.arm.synced:
            self.arm.sync(t["joints"])
        if now >= next_image or self._overlays_dirty:
            if now >= next_image:
                next_image = now + IMAGE_PERIOD_S
            self._refresh_screens()
        if (
            st.session is not None
            and st.local is not None
            and time.perf_counter() - self._phantom_at >= PHANTOM_PERIOD_S
        ):
            self._draw_phantom(self._held)
            shown = st.local.last_image if st.local is not None else None
            if shown is not None and shown is not self._predicted_shown:
                # a new image only: each assignment is a JPEG encoded here and decoded in the browser
                self.predicted.image = self._predicted_shown = shown
        if now >= next_scene and st.local is not None:
            next_scene = now + SCENE_PERIOD_S
            self.scene.update(st.local.world.data)
            self._update_scene3d()
            self._plot_errors()
        return next_image, next_scene

    def _plot_errors(self) -> None:
        """The running operation's image error, as the remote reports it and as the model predicts it."""
        st, t = self.station, self.station.link.telemetry
        if t is None or not t["image_error_px"] or t.get("operation") is None:
            return
        if self._error_op != t["operation"]:
            self._error_op, self._error_series = t["operation"], {}
        self._error_series[round(t["sim_time_s"], 2)] = t["image_error_px"][-1]
        times = sorted(self._error_series)
        t0 = times[0] - st.local.dt * (len(t["image_error_px"]) - 1) if times else 0.0
        remote_x = np.array(times) - t0
        predicted = st.local.executor.progress.error_history if st.local.executor.running else []
        pred_x = np.arange(len(predicted)) * st.local.dt
        x = np.union1d(remote_x, pred_x)
        y_remote = np.interp(x, remote_x, [self._error_series[k] for k in times], left=np.nan, right=np.nan)
        y_pred = (
            np.interp(x, pred_x, predicted, left=np.nan, right=np.nan) if len(predicted) else np.full_like(x, np.nan)
        )
        self.error_plot.data = (x, y_remote, y_pred)

    def close(self) -> None:
        self._stop.set()
        self.station.close()
        self.server.stop()
