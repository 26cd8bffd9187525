"""The ground station: the operator's side of the link, and the one object the page drives.

It holds the ground's end of the link, the local predictive model and the session log, and does the
operator's actions: preview, dispatch, abort, e-stop and reset, joint and camera-head targets, the
gripper. Actions from the page's callbacks are queued and done by the station's own loop, which also
reads the link every cycle, so a preview (which takes seconds) never starves the heartbeats.
"""

from __future__ import annotations

import queue
import secrets
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from app.remote_child import RemoteChild, RemoteSupervisor
from app.session import FrameSet, Reply, Session
from app.session.preview import for_model
from servo.fixture import FIXTURE_OPERATIONS
from servo.site import ARM_JOINTS
from sim.calibration import believed_calibration
from sim.catalogue import load_catalogue
from sim.link.channel import DirectionSettings, LinkSettings
from sim.link.clock import WallClock
from sim.link.ground import GroundLink
from sim.link.log import SessionLog
from sim.link.protocol import Endpoint, load_key
from sim.link.transport import ZmqCarrier, in_process
from sim.local import Drift, LocalModel, Preview, drift_between
from sim.remote_process import start_in_thread


@dataclass(frozen=True)
class StationConfig:
    scene: str = "fixture"
    seed: int = 0  # the believed calibration both sites were given, and the fixture's start pose
    delay_s: float = 0.0  # each way
    remote: str | None = None  # a remote process's address; None runs the remote in this process
    key_file: Path | None = None
    log_path: Path | None = None
    rate_hz: float = 25.0
    jitter_s: float = 0.0  # each way, uniform in [0, jitter_s]
    loss: float = 0.0
    # an in-process remote's world off its model, as the command line gives it (sim.world_error parses it:
    # the station itself never holds the truth)
    world_error: str | None = None
    link_key: bytes | None = None  # the link's key itself (a child remote's), in place of ``key_file``


@dataclass
class StationView:
    """What the page shows, refreshed by the station's loop."""

    link: str = "link: not yet heard from the remote"
    remote: str = ""
    operation: str = ""
    notes: list[str] = field(default_factory=list)


class Station:
    def __init__(self, config: StationConfig, supervisor: RemoteSupervisor | None = None) -> None:
        self.config = config
        self.supervisor = supervisor  # the child remote, restarted when it dies
        self._restarting = False
        self.clock = WallClock()
        self.believed = believed_calibration(config.seed)
        self._stop = threading.Event()
        self._actions: queue.Queue[Callable[[], None]] = queue.Queue()
        self._urgent: queue.Queue[Callable[[], None]] = queue.Queue()
        self._wake = threading.Event()  # set when an action is queued
        if config.remote is None:
            key = secrets.token_bytes(32)
            link = LinkSettings.symmetric(config.delay_s, jitter_s=config.jitter_s, loss=config.loss)
            g, r = in_process(link, self.clock)
            self._remote_thread, self._remote = start_in_thread(
                config.scene, config.seed, Endpoint(key, self.clock, r), self._stop, world_error=config.world_error
            )
            self._carrier = None
        else:
            key = config.link_key or load_key(config.key_file)
            down = DirectionSettings(config.delay_s, config.jitter_s, config.loss)
            g = self._carrier = ZmqCarrier(config.remote, False, down, self.clock)
            self._remote_thread, self._remote = None, []
        log = None
        if config.log_path is not None:
            settings = DirectionSettings(config.delay_s, config.jitter_s, config.loss)
            header = {
                "scene": config.scene,
                "seed": config.seed,
                "delay_s": config.delay_s,
                "remote": config.remote,
                "link": LinkSettings(settings, settings).summary(),
            }
            log = SessionLog(config.log_path, header)
        self.link = GroundLink(Endpoint(key, self.clock, g), log=log)
        self.local: LocalModel | None = None  # built in the station's thread (its renderer's GL context)
        self.session: Session | None = None  # the operator's, built with the local model (its scene model)
        self.dispatched_frame: int | None = None  # the held frame of the operation last dispatched
        self.local_stepped_at = 0.0  # when the local model last stepped (wall clock)
        self.view = StationView()
        self.previews: dict[str, Preview] = {}
        self.drift_at_end: Drift | None = None
        self._watching: int | None = None
        self.ready = threading.Event()
        self._done = threading.Event()  # the station's loop has left: its link may be closed

    # -- actions (any thread) -------------------------------------------------------------------------
    def estop(self) -> None:
        self._urgent.put(self.link.estop)
        if self.local is not None:
            self._urgent.put(lambda: self.local.abort("emergency stop"))
        self._wake.set()

    def abort(self) -> None:
        self._urgent.put(self.link.abort)
        self._urgent.put(lambda: self.local and self.local.abort())
        self._wake.set()

    def reset(self) -> None:
        self._actions.put(self.link.reset)

    def dispatch(self, kind: str) -> None:
        self._actions.put(lambda: self._dispatch(kind))

    def preview(self, kind: str) -> None:
        self._actions.put(lambda: self._preview(kind))

    def call(self, fn: Callable[[], object]) -> Future:
        """Run ``fn`` in the station's loop (where the session and the local model live); its result."""
        fut: Future = Future()

        def run() -> None:
            try:
                fut.set_result(fn())
            except Exception as e:  # the page shows it; the loop goes on
                fut.set_exception(e)

        self._actions.put(run)
        self._wake.set()
        return fut

    def predicted_now(self) -> dict[str, float]:
        """The local model's joints carried on from its last step to this instant at their velocities:
        the display's prediction between the model's cycles (which run at the remote's rate)."""
        q = self.local.joints()
        dt = min(max(time.monotonic() - self.local_stepped_at, 0.0), self.local.dt)
        for j, v in zip(ARM_JOINTS, self.local.world.arm_qdot, strict=True):
            q[j] += float(v) * dt
        return q

    def held_frames(self, rig: tuple[str, str]) -> FrameSet | None:
        """The newest images of both cameras of ``rig`` taken at one instant, as they came down."""
        return FrameSet.came_down(self.link.pair(rig), rig)

    def dispatch_session(self, **options) -> Reply:
        """The session's operation up the link, and predicted on the local model; or why not."""
        spec = self.session.spec(**options)
        if isinstance(spec, str):
            return Reply(False, spec)
        refused = [c.text for c in self.session.checks() if c.level == "refuse"]
        if refused:
            return Reply(False, "refused before dispatch: " + "; ".join(refused))
        predicted = for_model(self.session, self.local, **options)
        if not isinstance(predicted, str):
            self.local.dispatch(*predicted)
        self._watching = self.link.dispatch(spec)
        self.drift_at_end = None
        self.dispatched_frame = self.session.frames.index  # the page shows live images again
        return Reply(
            True,
            f"{spec.kind} dispatched as op {self._watching}"
            + (f" (the model cannot predict it: {predicted})" if isinstance(predicted, str) else ""),
        )

    def preview_session(self, **options) -> str:
        """The session's operation run to its end on the local model now (its state put back)."""
        got = for_model(self.session, self.local, **options)
        if isinstance(got, str):
            return f"no preview: {got}"
        spec, history = got
        p = self.local.preview(spec, between=self._keep_alive, rate_hz=12.5, history=history)
        self.previews[self.session.operation.kind] = p
        return f"preview: {p.result.status} {p.result.reason} ({p.result.sim_time_s:.1f} s)"

    def scene(self, name: str) -> None:
        """Both sites to another scene: the remote over the link, the local model and the session here."""

        def change() -> None:
            self.link.scene(name)
            self.local.reset("home" if name == "fixture" else name)
            self.session.scene = name
            self.session.clear()
            self.session.operation = None
            self.previews.clear()

        self._actions.put(change)

    def velocity(self, twist: np.ndarray, duration_s: float, op: int | None = None) -> None:
        """An operator twist for the free DOF (or a jog when idle), held for ``duration_s`` at most; with
        ``op``, for that operation only (dropped by the remote once it has ended)."""
        t = np.asarray(twist, float).copy()
        issued = time.monotonic()

        def send() -> None:
            # what the station's loop took to get to it comes off its time: a held button's last tick
            # moves the hand two ticks after it, not two ticks after a busy loop sent it
            left = duration_s - (time.monotonic() - issued)
            if left > 0:
                self.link.velocity(t, left, op=op)

        self._actions.put(send)

    @property
    def watching(self) -> int | None:
        """The operation the page dispatched last (its id on the link), if any."""
        return self._watching

    def joints(self, q: np.ndarray) -> None:
        q = np.asarray(q, float).copy()
        self._actions.put(lambda: self.link.joints(q))

    def aim(self, head: str, pan_rad: float, tilt_rad: float) -> None:
        self._actions.put(lambda: self.link.aim(head, pan_rad, tilt_rad))

    def gripper(self, opening_m: float) -> None:
        self._actions.put(lambda: self.link.gripper(opening_m))

    # -- the loop (the station's thread) --------------------------------------------------------------
    def run(self) -> None:
        scenario = "home" if self.config.scene == "fixture" else self.config.scene
        self.local = LocalModel(self.believed, scenario, uplink_delay_s=self.config.delay_s)
        self.session = Session(self.believed, load_catalogue(), self.local, self.config.scene)
        self.ready.set()
        try:
            while not self._stop.is_set():
                t = time.monotonic()
                self.tick()
                # the model's cycles at the remote's own rate, as it reports it; an operator's action
                # between them is done at once, not at the next cycle (a click waits for nobody)
                deadline = t + self.local.dt
                while (left := deadline - time.monotonic()) > 0 and not self._stop.is_set():
                    if self._wake.wait(left):
                        self._wake.clear()
                        self._drain(self._urgent)
                        self._drain(self._actions)
        finally:
            self.local.close()  # in this thread: its GL context was made here
            self._done.set()

    def tick(self) -> None:
        self._drain(self._urgent)
        self._drain(self._actions)
        self._watch_remote()
        self.link.keep(self.session.picked_on(self.dispatched_frame) if self.session else None)
        self.link.poll()
        if self.local is not None:
            t = self.link.telemetry
            if t is not None and t.get("loop_hz"):
                self.local.set_rate(t["loop_hz"])
            self.local.step(self.link)
            self.local_stepped_at = time.monotonic()
        self._refresh()

    def _watch_remote(self) -> None:
        """A child remote that died (a crash, a kill -9): said at once, what it ran reported lost and
        never sent again, and a new remote started with a new key (in the background: the page goes on
        meanwhile); the model re-syncs from its first telemetry. Nothing is dispatched until the
        operator says so."""
        sup = self.supervisor
        if sup is None or self._restarting or self._stop.is_set() or (code := sup.ended()) is None:
            return
        why = f"the remote site's process ended (exit code {code})"
        crashed = sup.crashed(code)
        lost = self.link.lose_in_flight(
            f"{why} while it ran" + (": not re-run - dispatch it again when ready" if crashed else "")
        )
        said = f"op {', '.join(map(str, lost))} lost; " if lost else ""
        if self.local is not None:
            self.local.abort("the remote site was lost")
            self.local.synced = False  # its first telemetry puts the model where the new remote is
        if not crashed:  # stopped on purpose (Ctrl-C reaches it too): not started again
            self.link.note(f"{why}: {said}it was stopped, so no new one is started")
            self.supervisor = None
            return
        self.link.note(f"{why}: {said}starting a new one")
        self._restarting = True
        threading.Thread(target=self._restart, name="remote restart", daemon=True).start()

    def _restart(self) -> None:
        """A new child remote (its own thread: starting one takes seconds), then connected in the loop."""
        try:
            child = self.supervisor.restart()
        except ValueError as e:
            why = str(e)
            self._actions.put(lambda: self._not_restarted(why))
        else:
            self._actions.put(lambda: self._connect(child))
        self._wake.set()

    def _not_restarted(self, why: str) -> None:
        self.link.note(f"no new remote site: {why}")
        self.supervisor, self._restarting = None, False

    def _connect(self, child: RemoteChild) -> None:
        """The link to a new remote, keeping what the old one knew (operations, notes, the log)."""
        old = self._carrier
        down = DirectionSettings(self.config.delay_s, self.config.jitter_s, self.config.loss)
        self._carrier = ZmqCarrier(child.address, False, down, self.clock)
        self.link = self.link.successor(Endpoint(child.key, self.clock, self._carrier))
        if old is not None:
            old.close()
        self._restarting = False
        self.link.note(f"a new remote site started (restart {self.supervisor.restarts})")

    def _keep_alive(self) -> None:
        """Between preview cycles: the link is read and urgent actions done."""
        self._drain(self._urgent)
        self.link.poll()

    @staticmethod
    def _drain(q: queue.Queue) -> None:
        while True:
            try:
                q.get_nowait()()
            except queue.Empty:
                return

    def _dispatch(self, kind: str) -> None:
        s = FIXTURE_OPERATIONS[kind]()
        self._watching = self.link.dispatch(s)
        self.drift_at_end = None
        if self.local is not None:
            self.local.dispatch(s)

    def _preview(self, kind: str) -> None:
        if self.local is not None:
            # at half the remote's rate: twice the sim time per rendered frame, faster than real time here
            self.previews[kind] = self.local.preview(FIXTURE_OPERATIONS[kind](), between=self._keep_alive, rate_hz=12.5)

    # -- what the page shows ---------------------------------------------------------------------------
    def _refresh(self) -> None:
        v = self.view
        v.link = self.link.state().describe()
        t = self.link.telemetry
        if t is not None:
            rtf = t.get("realtime_factor")
            v.remote = (
                f"remote: sim time {t['sim_time_s']:.1f} s"
                + (f" · {rtf:.2f}x real time, {t.get('loop_hz') or 0:.0f} Hz loop" if rtf else "")
                + (f" at nice {t['nice']}" if rtf and t.get("nice") is not None else "")
                + (" · **E-STOP LATCHED**" if t["estop"] else "")
                + (" · link lost: stopped" if t["silent"] else "")
                + (f" · op {t['operation']} at cycle {t['cycles']}" if t["operation"] is not None else " · idle")
                + (f", image error {t['image_error_px'][-1]:.2f} px" if t["image_error_px"] else "")
            )
        v.operation = self._operation_text()
        v.notes = [f"{at:.1f} s: {text}" for at, text in self.link.notes[-4:]]

    def _operation_text(self) -> str:
        lines = []
        for kind, p in self.previews.items():
            lines.append(
                f"preview {kind}: {p.result.status} {p.result.reason} ({p.result.cycles} cycles, "
                f"{p.result.sim_time_s:.1f} s, {p.result.final_image_error_px:.2f} px)"
            )
        if self._watching is not None:
            d = self.link.operations[self._watching]
            r = d.result
            if r is None:
                lines.append(f"op {d.op} {d.spec.kind}: " + ("running on the remote" if d.started else "in flight"))
            else:
                if (
                    self.drift_at_end is None
                    and self.local is not None
                    and self.local.last_joints is not None
                    and r.get("joints") is not None
                ):
                    self.drift_at_end = drift_between(self.believed, self.local.last_joints, r["joints"])
                lines.append(
                    f"op {d.op} {r['kind']}: **{r['status']}** {r['reason']} ({r['cycles']} cycles, "
                    f"{r['sim_time_s']:.1f} s, {r['final_image_error_px']:.2f} px)"
                )
                if self.drift_at_end is not None:
                    e = self.drift_at_end
                    worst = max(e.mm, key=e.mm.get)
                    lines.append(
                        f"prediction vs remote at the end: tool plate {e.mm['tool_plate']:.2f} mm, "
                        f"{e.deg['tool_plate']:.2f} deg; most {e.mm[worst]:.2f} mm ({worst})"
                        + (" - positioning leaves the hand's rotation free" if r["kind"] == "positioning" else "")
                    )
        if self.local is not None and self.local.drifts:
            d = self.local.drifts[-1]
            lines.append(f"prediction drift now: {d.max_mm:.2f} mm, {d.max_deg:.2f} deg")
        return "  \n".join(lines)

    def close(self) -> None:
        self._stop.set()
        if self.ready.is_set():
            # a tick polling the socket while it closes raised in the loop's thread (seen once in CI)
            self._done.wait(10)
        if self._remote_thread is not None:
            self._remote_thread.join(10)
        if self._carrier is not None:
            self._carrier.close()
        if self.link.log is not None:
            self.link.log.close()
