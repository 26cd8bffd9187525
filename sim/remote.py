"""The remote site: the true world, its cameras, and the on-board controller, behind the link.

It gets only what crosses the link: operation specs, aborts, the e-stop and its reset, operator
velocities, camera and gripper commands. A dispatched operation runs to its end here, its loop closed
at camera rate with no delay. Every cycle the site renders its cameras into a ring buffer longer than
the round trip, so a spec picked on an old frame is initialised on that frame and caught up.

Safety: the e-stop latches (motion is commanded to rest in the cycle that receives it, and nothing
moves until an explicit reset); a ground station silent for ``silence_timeout_s`` stops all motion
and says so; every refused command is answered with the reason.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Any

import cv2
import numpy as np

from servo.executor import Executor, OperationResult
from servo.jog import Jog
from servo.operation import OperationSpec
from servo.site import Frame, LimitEvent
from sim.frame_ring import FrameRing, entry
from sim.link.protocol import Endpoint, Message
from sim.site import SiteIO


@dataclass(frozen=True)
class RemoteConfig:
    rate_hz: float = 25.0  # control cycles, and stereo frames into the ring buffer
    buffer_s: float = 16.0  # the ring buffer: longer than the longest round trip we fly with
    # frame sets kept after a held frame where something moved (sim.frame_ring): 10 s of motion at 25 Hz
    keep_max: int = 250
    cameras: tuple[str, ...] = ("ext_left", "ext_right")  # rendered every cycle, into the ring buffer
    # ... while the arm servoes or is jogged; with nothing commanded, at this rate (frames per second).
    # Rendering the pair is most of a cycle's cost in software (about 50 ms of CPU): an idle loop at
    # 25 Hz took 1.4 of this machine's 2 cores from the operator's page while they picked features.
    idle_camera_hz: float = 10.0
    # while an operation runs, the pair is drawn only where its trackers read (servo.regions), except
    # when images go down: for the fixture's positioning 42% of the pixels in 70% of the whole pair's time
    render_regions: bool = True
    # also rendered, with the others, when images go down (the operator watches the palm pair too)
    telemetry_cameras: tuple[str, ...] = ("palm_left", "palm_right")
    telemetry_hz: float = 5.0
    image_hz: float = 2.0  # telemetry images per camera per second, at most
    jpeg_quality: int = 75
    image_budget_bytes_per_s: float = 300_000.0  # the downlink share that images may use
    heartbeat_s: float = 1.0
    silence_timeout_s: float = 5.0
    max_jog_speed: float = 0.05  # m/s and rad/s: operator velocities beyond this are clipped
    joint_jog_gain: float = 3.0  # 1/s: joint speed per radian still to go, for joint targets
    # rad/s^2: how fast a joint target's speed builds up. A step to the full speed put 94 N of the hand's
    # own inertia on the wrist sensor, which reads like a collision
    joint_jog_accel: float = 1.5

    def summary(self) -> dict:
        return asdict(self)


def to_grey_u8(image: np.ndarray) -> np.ndarray:
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def _drawn_fraction(frames: list[Frame]) -> float:
    """The share of these frames' pixels that were rendered."""
    total = sum(f.image.shape[0] * f.image.shape[1] for f in frames)
    got = sum(
        f.image.shape[0] * f.image.shape[1] if f.regions is None else sum(w * h for _, _, w, h in f.regions)
        for f in frames
    )
    return got / total if total else 0.0


def _jpeg(image: np.ndarray, quality: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return buf.tobytes()


class RemoteSite:
    """Call :meth:`tick` once per control cycle; it lets one cycle of the world's time pass."""

    def __init__(
        self,
        site: SiteIO,
        endpoint: Endpoint,
        config: RemoteConfig | None = None,
        reset_scene: Callable[[str], str] | None = None,
    ) -> None:
        self.config = config or RemoteConfig()
        # the wiring's way to put the world in another scene (it holds the world; this site does not):
        # returns why not, or ""
        self.reset_scene = reset_scene
        self.site = site
        self.executor = Executor(self.site, self.config.rate_hz)
        self.link = endpoint
        self.clock = endpoint.clock
        self.dt = 1.0 / self.config.rate_hz
        # the last buffer_s of frames, however many that is (the pair comes at two rates), and the frame
        # an operation is being picked on, while the ground holds it
        self.ring = FrameRing(self.config.buffer_s, self.config.keep_max)
        self.estop = False
        self.silent = False
        self.operation_id: int | None = None
        self.results: dict[int, OperationResult] = {}
        self.notes: list[str] = []  # what the site said to the ground, in order
        # the operator's twist or joint targets between operations (and the twist for an operation's free DOF)
        self.jog = Jog(self.site, self.executor.limits, self.config.joint_jog_gain, self.config.joint_jog_accel)
        self._limits_seen: set[LimitEvent] = set()  # the world's limit events already looked at
        self._next_telemetry = self._next_heartbeat = self._next_image = self._next_frame = 0.0
        self._image_tokens = self.config.image_budget_bytes_per_s  # a one-second burst
        self._pair_bytes = 0
        self._last_tick = self.clock.now()
        self.images_sent = 0
        self.image_bytes_sent = 0
        self.arrivals: dict[int, float] = {}  # operation id -> when its dispatch arrived
        self.stopped_at: dict[str, float] = {}  # estop / silence -> when motion was commanded to rest
        self.realtime_factor: float | None = None  # site time per wall second, when run in real time
        self.loop_hz: float | None = None
        self.nice: int | None = None  # the loop's scheduling priority where its process set one
        self.timings: deque[dict[str, float]] = deque(maxlen=250)  # seconds a part, the last cycles

    # -- one control cycle ----------------------------------------------------------------------------
    def tick(self, hold_s: float | None = None) -> None:
        """One control cycle; its command is held for ``hold_s`` of the world's time (one period by
        default: a real-time runner gives the time until the next cycle, however long this one took)."""
        hold = self.dt if hold_s is None else hold_s
        t0 = time.perf_counter()
        now = self.clock.now()
        for m in self.link.poll():
            self._handle(m, now)
        self._watch_silence(now)
        images_due = self._images_due(now)
        extra = tuple(c for c in self.config.telemetry_cameras if c not in self.config.cameras) if images_due else ()
        t1 = time.perf_counter()
        frames: dict[str, Frame] = {}
        drawn = 0.0
        if images_due or self._camera_due(now):
            regions = None
            if self.config.render_regions and self.executor.running and not images_due:
                regions = self.executor.regions_wanted(self.config.cameras)
            # supersampled only while an operation measures on them: the pair drawn whole each cycle of a
            # jog or joint motion at four times the pixels took the loop far under its rate
            frames = self.site.capture(self.config.cameras + extra, regions, fine=self.executor.running)
            drawn = _drawn_fraction([frames[c] for c in self.config.cameras])
            # the ring keeps whole frames only (a spec picked on one is caught up through them), in grey
            # (what the trackers read): a third of the memory, 16 s of the pair in about 250 MB, not 740
            if regions is None:
                grey = {c: replace(frames[c], image=to_grey_u8(frames[c].image)) for c in self.config.cameras}
                let_go = self.ring.add(entry(grey, self.site.encoders()), self.site.time)
                if let_go:
                    self._say(let_go, about="keep")
        t2 = time.perf_counter()
        if self.estop or self.silent:
            self.site.stop()
        elif self.executor.running:
            self.executor.operator_twist = self.jog.held_twist(now)
            self.executor.dt = hold
            done = self.executor.cycle(frames)
            if done is not None:
                self._finished(done)
        else:
            said = self.jog.step(now, hold or self.dt)
            if said:
                self._say(said, about="joints")
        t3 = time.perf_counter()
        self._report_limits()
        self._telemetry(now, frames, images_due)
        t4 = time.perf_counter()
        self.site.advance(hold)
        t5 = time.perf_counter()
        ran = self.executor.running or (self.executor.timing and t3 - t2 > 0)
        part = self.executor.timing if ran else {}
        self.timings.append(
            {
                "render": t2 - t1,
                "tracking": part.get("tracking", 0.0),
                "servo": part.get("servo", 0.0),
                "link": (t1 - t0) + (t4 - t3),
                "physics": t5 - t4,
                "total": t5 - t0,
                "servoing": float(bool(part)),
                "drawn": drawn,  # the share of the pair's pixels rendered (1 whole, 0 none)
            }
        )
        self.executor.timing = {}

    def _report_limits(self) -> None:
        """Each position-limit stop once. Events are told apart by what they are, not by time alone: a
        command clipped at a speed limit and a joint braked at its position limit in the first step after
        it share one time stamp, and a stop that came second was never said (about one run in ten of the
        joint-target test)."""
        events = self.site.limit_events()
        for e in events:
            if e.kind == "position" and e not in self._limits_seen:
                self._say(e.message)
        self._limits_seen = set(events)  # what the world holds now (a bounded window of its events)

    def _finished(self, result: OperationResult) -> None:
        op = self.operation_id
        self.operation_id = None
        self.jog.twist = None  # the operator's input steered that operation: it does not outlive it
        self._report(op, result)

    def _report(self, op: int, result: OperationResult) -> None:
        """An operation's end (or its refusal) to the ground, reliably, with where the arm stands."""
        self.results[op] = result
        self.link.send("result", {"op": op, **_result_body(result), "joints": self.site.encoders()})

    def _say(self, text: str, about: str = "") -> None:
        """A note to the ground; ``about`` names what it ends, for a caller that waits on it ("joints":
        joint targets refused or stopped)."""
        self.notes.append(text)
        self.link.send("note", {"text": text, "sim_time_s": self.site.time, **({"about": about} if about else {})})

    # -- commands -------------------------------------------------------------------------------------
    def _handle(self, m: Message, now: float) -> None:
        b = m.body
        try:
            if m.kind == "dispatch":
                self._dispatch(int(b["op"]), b["spec"], now)
            elif m.kind == "abort":
                self.jog.clear()
                if self.executor.running:
                    self._finished(self.executor.abort("aborted by the operator"))
                else:
                    self.site.stop()  # a joint-target move's last command must not carry on
            elif m.kind == "estop":
                self._estop(now)
            elif m.kind == "reset":
                if self.estop:
                    self.estop = False
                    self._say("e-stop reset: the arm may move again")
            elif m.kind == "velocity":
                self._velocity(b, now)
            elif m.kind == "joints":
                self._joints(b)
            elif m.kind == "aim":
                self._aim(b)
            elif m.kind == "gripper":
                if self.estop:
                    self._say("gripper command refused: the e-stop is latched")
                else:
                    self.site.set_gripper(float(b["opening_m"]))
            elif m.kind == "keep":
                self._keep(b.get("frame"))
            elif m.kind == "scene":
                self._scene(str(b["name"]))
            elif m.kind != "heartbeat":
                self._say(f"unknown command {m.kind!r}: ignored")
        except (KeyError, TypeError, ValueError) as e:
            self._say(f"{m.kind} command refused: malformed ({e})")

    def _keep(self, frame: object) -> None:
        """The ground builds an operation on ``frame`` (held until it is dispatched), or on none now."""
        if frame is None:
            self.ring.release()
            return
        why = self.ring.pin(int(frame))
        if why:
            self._say(why, about="keep")

    def _scene(self, name: str) -> None:
        """The site put in another scene (the wiring knows how): whatever runs is aborted first, and the
        frames of the old scene leave the ring (no spec picked on them can be found in the new one)."""
        if self.reset_scene is None:
            return self._say(f"scene {name!r} refused: this site cannot change its scene")
        if self.executor.running:
            self._finished(self.executor.abort(f"aborted: the scene changes to {name}"))
        self.jog.clear()
        why = self.reset_scene(name)
        if why:
            return self._say(f"scene {name!r} refused: {why}")
        self.ring.clear()
        self._say(f"scene {name}: the site is reset to it")
        return None

    def _dispatch(self, op: int, spec_msg: dict, now: float) -> None:
        self.arrivals[op] = now
        try:
            spec = OperationSpec.from_message(spec_msg)
        except ValueError as e:
            return self._refuse(op, "?", str(e))
        if self.estop:
            return self._refuse(op, spec.kind, "the e-stop is latched: reset it before dispatching")
        if self.silent:
            return self._refuse(op, spec.kind, "the link was lost: motion stays stopped until it is back")
        history: list[dict[str, Frame]] = []
        if spec.frame_id is not None:
            history = self.ring.since(spec.frame_id)
            if self.ring.held == spec.frame_id:
                self.ring.release()  # the dispatch is what it was held for
        self.jog.twist = None
        rejected = self.executor.begin(spec, history)
        if rejected is not None:
            return self._report(op, rejected)
        self.operation_id = op
        self.link.send("started", {"op": op, "sim_time_s": self.site.time, "caught_up_frames": len(history)})
        return None

    def _refuse(self, op: int, kind: str, reason: str) -> None:
        self._report(op, OperationResult(kind, "rejected", reason))

    def _halt(self, cause: str, reason: str, now: float) -> None:
        """Every motion commanded to rest now: the operation aborted, jogs and joint targets dropped."""
        self.jog.clear()
        self.site.stop()
        self.stopped_at[cause] = now
        if self.executor.running:
            self._finished(self.executor.abort(reason))

    def _estop(self, now: float) -> None:
        self.estop = True
        self._halt("estop", "emergency stop", now)
        self._say("E-STOP latched: motion stopped; send a reset to move again")

    def _velocity(self, b: dict, now: float) -> None:
        if self.estop or self.silent:
            return self._say("operator velocity ignored: motion is stopped (e-stop or lost link)")
        if "op" in b and b["op"] != self.operation_id:
            return self._say(f"operator velocity for operation {b['op']} ignored: it is not running")
        twist = np.asarray(b["twist"], float).reshape(6)
        if not np.all(np.isfinite(twist)):
            raise ValueError("the twist is not finite")
        lim = self.config.max_jog_speed
        twist = np.clip(twist, -lim, lim)
        self.jog.move(twist, now + min(float(b.get("duration_s", 0.5)), 2.0))
        return None

    def _joints(self, b: dict) -> None:
        if self.estop or self.silent:
            return self._say("joint targets ignored: motion is stopped (e-stop or lost link)", about="joints")
        if self.executor.running:
            return self._say("joint targets refused: an operation is servoing the arm (abort it first)", about="joints")
        q = np.asarray(b["q"], float)
        if q.shape != (len(self.site.arm_joints),) or not np.all(np.isfinite(q)):
            raise ValueError(f"joint targets must be {len(self.site.arm_joints)} finite numbers")
        self.jog.go_to(q)  # from rest, building up at joint_jog_accel
        return None

    def _aim(self, b: dict) -> None:
        head = str(b["head"])
        if head not in self.site.heads:
            raise ValueError(f"no camera head {head!r}; heads: {', '.join(self.site.heads)}")
        if self.executor.running:
            return self._say("camera head command refused: the heads hold still while an operation servoes")
        if self.estop:
            return self._say("camera head command refused: the e-stop is latched")
        self.site.aim_head(head, float(b["pan"]), float(b["tilt"]))
        return None

    # -- safety on silence ------------------------------------------------------------------------------
    def _watch_silence(self, now: float) -> None:
        heard = self.link.last_heard
        quiet = now - (heard if heard is not None else self._started_at)
        if quiet > self.config.silence_timeout_s and not self.silent:
            self.silent = True
            self._halt("silence", f"the ground station was silent for {quiet:.1f} s: motion stopped", now)
            self._say(f"link lost: nothing heard for {quiet:.1f} s; motion stopped")
        elif heard is not None and now - heard <= self.config.silence_timeout_s and self.silent:
            self.silent = False
            self._say("link back: commands are accepted again")

    @property
    def _started_at(self) -> float:
        return self.link.session[0]

    # -- telemetry ---------------------------------------------------------------------------------------
    def _camera_due(self, now: float) -> bool:
        """Whether the pair is rendered this cycle: every cycle while anything is commanded to move."""
        if self.executor.running or self.jog.moving:
            return True
        if now < self._next_frame:
            return False
        self._next_frame = now + 1.0 / self.config.idle_camera_hz
        return True

    def _images_due(self, now: float) -> bool:
        """Whether images go down this cycle: on their rate, with the budget holding the last set's size.
        The set of one instant goes whole (the operator picks in both images of one frame)."""
        c = self.config
        self._image_tokens = min(
            c.image_budget_bytes_per_s + self._pair_bytes,  # a second of budget, and room for one set
            self._image_tokens + (now - self._last_tick) * c.image_budget_bytes_per_s,
        )
        self._last_tick = now
        return now >= self._next_image and self._image_tokens >= self._pair_bytes

    def _telemetry(self, now: float, frames: dict[str, Frame], images_due: bool) -> None:
        c = self.config
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + c.heartbeat_s
            up = self.link.stats.last_delay_s
            self.link.send("heartbeat", {"uplink_delay_s": up, "estop": self.estop}, reliable=False)
        if now >= self._next_telemetry:
            self._next_telemetry = now + 1.0 / c.telemetry_hz
            self.link.send("telemetry", self.state(), reliable=False)
        if images_due:
            self._next_image = now + 1.0 / c.image_hz
            self._pair_bytes = 0
            # where the cameras stood for this set (heads, and the arm for the palm pair): the ground
            # places each image's believed camera with them
            joints = self.site.encoders()
            for cam, f in frames.items():
                data = _jpeg(f.image, c.jpeg_quality)
                self._pair_bytes += len(data)
                self._image_tokens -= len(data)
                self.images_sent += 1
                self.image_bytes_sent += len(data)
                self.link.send(
                    "image",
                    {"camera": cam, "frame": f.index, "sim_time_s": f.time, "jpeg": data, "joints": joints},
                    reliable=False,
                )

    def state(self) -> dict[str, Any]:
        """What the ground may know of the site now: encoders, sensors, the operation and its features."""
        s = self.site.sensors()
        ex = self.executor
        tracked = {}
        if ex.running and ex.last_measurement is not None:
            tracked = {n: [p[:2].tolist() for p in pair] for n, pair in ex.last_measurement.points.items()}
        return {
            "sim_time_s": self.site.time,
            "joints": self.site.encoders(),
            "wrist_force": np.asarray(s.wrist_force, float).tolist(),
            "ranges": dict(s.ranges),
            "estop": self.estop,
            "silent": self.silent,
            "operation": self.operation_id,
            "cycles": ex.progress.cycles if ex.running else 0,
            "image_error_px": ex.progress.error_history[-20:] if ex.running else [],
            "tracked": tracked,
            "frame": next(iter(self.ring.newest.values())).index if self.ring.newest else None,
            "held_frame": self.ring.held,  # the frame an operation is being picked on, kept for it
            "realtime_factor": self.realtime_factor,
            "loop_hz": self.loop_hz,
            "nice": self.nice,
            "cycle_ms": self.cycle_ms(),
            "cycle_ms_p95": self.cycle_ms(0.95),
            "drawn_share": self.drawn_share(),
            "link_rejections": len(self.link.events),
        }

    def cycle_ms(self, quantile: float = 0.5) -> dict[str, float]:
        """Where the recent cycles spent their time, by part (ms, the given quantile of each): over the
        cycles that servoed when there are any among them, else over the idle ones."""
        ticks = self._recent_ticks()
        if not ticks:
            return {}
        return {
            k: 1000 * float(np.quantile([t[k] for t in ticks], quantile))
            for k in ticks[0]
            if k not in ("servoing", "drawn")
        }

    def drawn_share(self) -> float | None:
        """The median share of the pair's pixels rendered over the recent cycles (as ``cycle_ms``)."""
        ticks = self._recent_ticks()
        return float(np.median([t["drawn"] for t in ticks])) if ticks else None

    def _recent_ticks(self) -> list[dict[str, float]]:
        """The recent cycles that servoed when there are any among them, else the idle ones."""
        running = [t for t in self.timings if t["servoing"]]
        return running or list(self.timings)


def _result_body(r: OperationResult) -> dict[str, Any]:
    return {
        "kind": r.kind,
        "status": r.status,
        "reason": r.reason,
        "cycles": r.cycles,
        "sim_time_s": r.sim_time_s,
        "final_image_error_px": r.final_image_error_px,
        "error_history": r.error_history,
        "warnings": r.warnings,
        "measured": r.measured,
    }
