"""The ground station's end of the link: commands out, telemetry in, and what the link is doing.

Everything it knows of the remote is what arrived: the latest telemetry and images (each a downlink
delay old), operation results, the remote's notes. It keeps the remote alive with heartbeats and
measures the link: the downlink delay of each message, the uplink delay the remote reports, the round
trip of acknowledged commands, and the age of the freshest telemetry.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np

from servo.operation import OperationSpec
from sim.link.log import Record, SessionLog
from sim.link.protocol import Endpoint, Message


@dataclass
class RemoteImage:
    camera: str
    frame: int  # the remote's frame id: what a spec picked on this image names
    sim_time_s: float
    arrived: float
    jpeg: bytes
    joints: dict[str, float] | None = None  # the remote's encoders when it was taken (its cameras' poses)

    def decode(self) -> np.ndarray:
        img = cv2.imdecode(np.frombuffer(self.jpeg, np.uint8), cv2.IMREAD_COLOR)
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


@dataclass
class Dispatched:
    op: int
    spec: OperationSpec
    sent: float
    started: float | None = None  # when the remote's "started" arrived
    result: dict[str, Any] | None = None
    result_arrived: float | None = None


@dataclass
class LinkState:
    up: bool
    downlink_delay_s: float | None
    uplink_delay_s: float | None
    round_trip_s: float | None
    telemetry_age_s: float | None
    unacknowledged: int

    def describe(self) -> str:
        def s(x: float | None) -> str:
            return "-" if x is None else f"{x:.2f} s"

        return (
            f"link {'up' if self.up else 'DOWN'} · downlink {s(self.downlink_delay_s)} · "
            f"uplink {s(self.uplink_delay_s)} · round trip {s(self.round_trip_s)} · "
            f"telemetry age {s(self.telemetry_age_s)} · {self.unacknowledged} command(s) unacknowledged"
        )


# How long an image stays in the ground's history: longer than the link's jitter reorders images by, so
# the twin of a camera's image that came late still finds it; short enough that a restarted remote's
# frames (numbered anew) take over from the old ones within it.
IMAGE_HISTORY_S = 4.0


@dataclass
class GroundLink:
    endpoint: Endpoint
    heartbeat_s: float = 1.0
    silence_s: float = 5.0
    log: SessionLog | None = None
    telemetry: dict[str, Any] | None = None
    telemetry_sent: float | None = None
    images: dict[str, RemoteImage] = field(default_factory=dict)  # each camera's newest image
    operations: dict[int, Dispatched] = field(default_factory=dict)
    notes: list[tuple[float, str]] = field(default_factory=list)
    # the notes that ended joint targets (refused or stopped), as the remote marked them
    joint_stops: list[str] = field(default_factory=list)
    uplink_delay_s: float | None = None

    def __post_init__(self) -> None:
        self.last_poll: list[Message] = []  # what the last poll delivered
        self._next_op = 1
        self._next_heartbeat = 0.0
        # each camera's recent images by frame: jitter reorders the two cameras' images and loss leaves
        # one without its twin, so a pair is the newest frame both have, not both newest
        self._recent: dict[str, dict[int, RemoteImage]] = {}
        self._was_up, self._down_since = False, None
        self.kept: int | None = None  # the frame the remote was last asked to keep for the picks on it

    @property
    def clock(self):
        return self.endpoint.clock

    # -- commands -------------------------------------------------------------------------------------
    def _send(self, kind: str, body: dict[str, Any] | None = None, reliable: bool = True) -> None:
        self.endpoint.send(kind, body, reliable)
        if self.log is not None and kind != "heartbeat":
            now = self.clock.now()
            self.log.write(Record(now, "up", kind, now, body or {}))

    def dispatch(self, spec: OperationSpec) -> int:
        op = self._next_op
        self._next_op += 1
        self.operations[op] = Dispatched(op, spec, self.clock.now())
        self._send("dispatch", {"op": op, "spec": spec.to_message()})
        if spec.frame_id is not None and spec.frame_id == self.kept:
            self.kept = None  # the remote lets it go when the dispatch arrives: it was kept for that
        return op

    def keep(self, frame: int | None) -> None:
        """Ask the remote to keep ``frame`` (an operation is being picked on it) beyond its ring, with
        what catch-up needs after it, until it is dispatched or another is asked for; None: keep none.
        Sent only when it changes, so a caller may say it every cycle."""
        if frame == self.kept:
            return
        self.kept = frame
        self._send("keep", {"frame": None if frame is None else int(frame)})

    def abort(self) -> None:
        self._send("abort")

    def estop(self) -> None:
        self._send("estop")

    def reset(self) -> None:
        self._send("reset")

    def velocity(self, twist: np.ndarray, duration_s: float = 0.5, op: int | None = None) -> None:
        """An operator twist held for ``duration_s``; with ``op``, the shared-control input of that
        operation only: the remote drops it when that operation is no longer running (one still in
        flight when a grasp ends must not move the arm it left holding the ORU)."""
        body = {"twist": np.asarray(twist, float).tolist(), "duration_s": float(duration_s)}
        if op is not None:
            body["op"] = int(op)
        self._send("velocity", body)

    def joints(self, q: np.ndarray) -> None:
        """Arm joint targets (rad, in the arm's joint order), reached through the remote's limits."""
        self._send("joints", {"q": np.asarray(q, float).tolist()})

    def aim(self, head: str, pan_rad: float, tilt_rad: float) -> None:
        self._send("aim", {"head": head, "pan": float(pan_rad), "tilt": float(tilt_rad)})

    def scene(self, name: str) -> None:
        """Put the remote in another scene (it aborts what runs first)."""
        self._send("scene", {"name": str(name)})

    def gripper(self, opening_m: float) -> None:
        self._send("gripper", {"opening_m": float(opening_m)})

    # -- what arrives ---------------------------------------------------------------------------------
    def poll(self) -> list[Message]:
        now = self.clock.now()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + self.heartbeat_s
            self._send("heartbeat", reliable=False)
        got = self.endpoint.poll()
        self.last_poll = got
        self._note_up_or_down(now)
        for m in got:
            self._take(m)
            if self.log is not None:
                self.log.write(Record(m.received, "down", m.kind, m.time, m.body))
        return got

    def _note_up_or_down(self, now: float) -> None:
        heard = self.endpoint.last_heard
        up = heard is not None and now - heard <= self.silence_s
        if up != self._was_up and heard is not None:
            if up and self._down_since is not None:
                self.note(f"link up again: the remote heard from after {now - self._down_since:.1f} s of silence")
            elif not up:
                self._down_since = heard
                self.note(f"link down: nothing from the remote for {self.silence_s:.0f} s")
        self._was_up = up

    def _take(self, m: Message) -> None:
        b = m.body
        if m.kind == "telemetry":
            # telemetry overtaken on the way is older than what the ground has: the newer state stands
            if self.telemetry_sent is None or m.time > self.telemetry_sent:
                self.telemetry, self.telemetry_sent = b, m.time
        elif m.kind == "image":
            self._take_image(
                RemoteImage(b["camera"], b["frame"], b["sim_time_s"], m.received, b["jpeg"], b.get("joints"))
            )
        elif m.kind == "heartbeat":
            self.uplink_delay_s = b.get("uplink_delay_s")
        elif m.kind == "started" and b["op"] in self.operations:
            self.operations[b["op"]].started = m.received
        elif m.kind == "result" and b["op"] in self.operations:
            d = self.operations[b["op"]]
            d.result, d.result_arrived = b, m.received
        elif m.kind == "note":
            self.notes.append((m.received, b["text"]))
            if b.get("about") == "joints":
                self.joint_stops.append(b["text"])

    def _take_image(self, im: RemoteImage) -> None:
        recent = self._recent.setdefault(im.camera, {})
        recent[im.frame] = im
        for frame in [f for f, r in recent.items() if r.arrived < im.arrived - IMAGE_HISTORY_S]:
            del recent[frame]
        newest = self.images.get(im.camera)
        # an image overtaken on the way does not replace the newer one shown (a remote started anew
        # numbers its frames from the start again: its images replace an old one once it has aged out)
        if newest is None or im.frame > newest.frame or newest.arrived < im.arrived - IMAGE_HISTORY_S:
            self.images[im.camera] = im

    def pair(self, cameras: Sequence[str]) -> tuple[RemoteImage, ...] | None:
        """The images of the newest frame that every one of ``cameras`` has come down with, or None."""
        shared = set.intersection(*(set(self._recent.get(c, ())) for c in cameras))
        if not shared:
            return None
        frame = max(shared)
        return tuple(self._recent[c][frame] for c in cameras)

    def note(self, text: str) -> None:
        """The ground's own event (the link lost or back, a remote restarted): kept and logged."""
        now = self.clock.now()
        self.notes.append((now, text))
        if self.log is not None:
            self.log.write(Record(now, "ground", "note", now, {"text": text}))

    def successor(self, endpoint: Endpoint) -> GroundLink:
        """A link to a new remote (one started after this one's died) that keeps what this one knew:
        the operations and their numbering, the notes and the session log."""
        new = GroundLink(endpoint, self.heartbeat_s, self.silence_s, self.log, operations=self.operations)
        new.notes, new._next_op = self.notes, self._next_op
        return new

    def lose_in_flight(self, why: str) -> list[int]:
        """Every operation sent and not yet ended, reported lost with ``why`` (never sent again)."""
        lost = [op for op, d in self.operations.items() if d.result is None]
        now = self.clock.now()
        for op in lost:
            d = self.operations[op]
            d.result = {
                "op": op,
                "kind": d.spec.kind,
                "status": "lost",
                "reason": why,
                "cycles": 0,
                "sim_time_s": 0.0,
                "final_image_error_px": float("nan"),
                "joints": None,
            }
            d.result_arrived = now
        return lost

    def result(self, op: int) -> dict[str, Any] | None:
        return self.operations[op].result

    def state(self) -> LinkState:
        now = self.clock.now()
        heard = self.endpoint.last_heard
        down, up = self.endpoint.stats.last_delay_s, self.uplink_delay_s
        rtt = self.endpoint.stats.rtt_s
        if rtt is None and down is not None and up is not None:
            rtt = down + up
        return LinkState(
            up=heard is not None and now - heard <= self.silence_s,
            downlink_delay_s=down,
            uplink_delay_s=up,
            round_trip_s=rtt,
            telemetry_age_s=None if self.telemetry_sent is None else now - self.telemetry_sent,
            unacknowledged=self.endpoint.unacknowledged,
        )
