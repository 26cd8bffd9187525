"""The link protocol: versioned, authenticated messages; every command executes exactly once.

On the wire a message is ``msgpack([header_and_body, hmac_sha256(key, header_and_body)])``. The header
holds the protocol version, the sender's session (its start time and a nonce), the message kind, a
sequence number (reliable messages) or a counter (unreliable ones), the sender's clock at the first
sending and at this transmission, and the acknowledgements of what the sender has received.

- Reliable messages (commands, operation results) are kept until acknowledged and sent again with
  exponential back-off; the receiver delivers each sequence number once, in order. Urgent kinds
  (e-stop, abort) are delivered the moment they arrive, ahead of any gap, and still only once.
- Unreliable messages (heartbeats, telemetry, images) carry an increasing counter: anything not newer
  than what has been seen is dropped, which also drops a replayed heartbeat.
- A message whose MAC does not verify is forged; one transmitted longer than ``max_age_s`` ago or from an earlier
  session of the peer is a replay; one whose sequence number was delivered already is a duplicate.
  All are logged with the reason and never delivered.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import msgpack

from sim.link.clock import Clock

PROTOCOL_VERSION = 1
KEY_ENV = "TELESERVO_LINK_KEY"
URGENT = frozenset({"estop", "abort"})
_SACK_MAX = 64
# Unreliable messages (telemetry, images, heartbeats) are taken out of order within this many of the
# newest: a few seconds of them at their rates, far more than jitter reorders
UNRELIABLE_WINDOW = 256
# Heard again after this long a silence (heartbeats go each second both ways), the link was out
RESUME_AFTER_S = 3.0


class Carrier(Protocol):
    """Moves bytes to the other end and back; it may lose, duplicate, delay and reorder them."""

    def send(self, wire: bytes) -> None: ...

    def receive(self) -> list[bytes]: ...


def load_key(path: str | Path | None = None) -> bytes:
    """The shared key, from a file or the environment; a clear error when there is none."""
    key = Path(path).read_bytes().strip() if path is not None else os.environ.get(KEY_ENV, "").encode()
    if len(key) < 16:
        where = f"the key file {path}" if path is not None else f"the environment variable {KEY_ENV}"
        raise ValueError(f"the link needs a shared key of at least 16 bytes in {where}")
    return key


@dataclass(frozen=True)
class Message:
    kind: str
    body: dict[str, Any]
    seq: int  # reliable: its sequence number; unreliable: 0
    time: float  # the sender's clock when it was first sent
    received: float  # our clock when it arrived


@dataclass(frozen=True)
class LinkEvent:
    time: float
    kind: str  # forged, stale, replayed, duplicate, version
    reason: str
    message_kind: str = ""


@dataclass
class _Pending:
    wire_body: dict
    first_sent: float
    last_sent: float
    tries: int = 1


@dataclass
class LinkStats:
    rtt_s: float | None = None  # smoothed round trip of acknowledged reliable messages
    rtt_var_s: float = 0.0
    last_delay_s: float | None = None  # the most recent message's flight time (sender clock to ours)
    retransmissions: int = 0
    delivered: int = 0
    dropped_stale_order: int = 0  # unreliable messages seen already, or older than the replay window


@dataclass
class Endpoint:
    """One end of the link. ``poll()`` reads, acknowledges, retransmits and returns what to act on."""

    key: bytes
    clock: Clock
    carrier: Carrier
    max_age_s: float = 60.0
    initial_rto_s: float = 1.0
    max_rto_s: float = 30.0
    session: tuple[float, str] = field(default=None)  # type: ignore[assignment]
    events: list[LinkEvent] = field(default_factory=list)
    stats: LinkStats = field(default_factory=LinkStats)
    last_heard: float | None = None

    def __post_init__(self) -> None:
        if self.session is None:
            self.session = (self.clock.now(), secrets.token_hex(8))
        self._next_seq = 1
        self._counter = 0
        self._unacked: dict[int, _Pending] = {}
        self._peer: tuple[float, str] | None = None
        self._upto = 0  # every peer seq <= this has been received
        self._held: dict[int, Message] = {}  # received ahead of a gap
        self._early: set[int] = set()  # urgent, delivered ahead of a gap
        self._peer_counter = 0  # the highest unreliable counter seen from the peer
        self._peer_counters: set[int] = set()  # those seen within the window below it

    # -- sending ------------------------------------------------------------------------------------
    def send(self, kind: str, body: dict[str, Any] | None = None, reliable: bool = True) -> int:
        """Send a message; reliable ones are retransmitted until acknowledged. Returns the seq (or 0)."""
        now = self.clock.now()
        body = body or {}
        if reliable:
            seq = self._next_seq
            self._next_seq += 1
            self._unacked[seq] = _Pending({"k": kind, "s": seq, "t": now, "b": body}, now, now)
            self._transmit(self._unacked[seq].wire_body)
            return seq
        self._counter += 1
        self._transmit({"k": kind, "s": 0, "n": self._counter, "t": now, "b": body})
        return 0

    def _transmit(self, msg: dict) -> None:
        # "x" is this transmission's time: what freshness is judged on, so a command retransmitted for
        # a minute is not taken for a replay of itself ("t" stays the first sending)
        sack = sorted(self._held.keys() | self._early)[:_SACK_MAX]
        msg = dict(msg, v=PROTOCOL_VERSION, id=list(self.session), a=self._upto, sa=sack, x=self.clock.now())
        payload = msgpack.packb(msg, use_bin_type=True)
        mac = hmac.new(self.key, payload, hashlib.sha256).digest()
        self.carrier.send(msgpack.packb([payload, mac], use_bin_type=True))

    def _rto(self, tries: int) -> float:
        s = self.stats
        if s.rtt_s is not None:
            base = max(0.2, s.rtt_s + 4.0 * s.rtt_var_s)
        elif s.last_delay_s is not None:
            # no clean round trip yet: twice the flight time measured on what arrives, and a margin
            base = max(self.initial_rto_s, 2.5 * s.last_delay_s + 0.5)
        else:
            base = self.initial_rto_s
        return min(self.max_rto_s, base * 2 ** (tries - 1))

    @property
    def unacknowledged(self) -> int:
        return len(self._unacked)

    # -- receiving ----------------------------------------------------------------------------------
    def poll(self) -> list[Message]:
        now = self.clock.now()
        out: list[Message] = []
        acked_any = False
        silent_since = self.last_heard
        for wire in self.carrier.receive():
            got = self._accept(wire, now)
            if got is None:
                continue
            msg, header = got
            self._take_acks(header, now)
            acked_any = acked_any or msg.seq > 0
            out += self._deliver(msg, int(header.get("n", 0)))
        if silent_since is not None and self.last_heard is not None and self.last_heard - silent_since > RESUME_AFTER_S:
            # the other end is heard again after an outage: what it missed goes now, not when a back-off
            # grown through the outage runs out (tries stay counted, so no round trip is sampled from it)
            for p in self._unacked.values():
                p.last_sent = float("-inf")
        for _seq, p in list(self._unacked.items()):
            if now - p.last_sent >= self._rto(p.tries):
                p.tries += 1
                p.last_sent = now
                self.stats.retransmissions += 1
                self._transmit(p.wire_body)
        if acked_any:
            self.send("ack", reliable=False)
        self.stats.delivered += len(out)
        return [m for m in out if m.kind != "ack"]

    def _reject(self, now: float, kind: str, reason: str, message_kind: str = "") -> None:
        self.events.append(LinkEvent(now, kind, reason, message_kind))

    def _accept(self, wire: bytes, now: float) -> tuple[Message, dict] | None:
        try:
            payload, mac = msgpack.unpackb(wire, raw=False)
            ok = isinstance(payload, bytes) and hmac.compare_digest(
                hmac.new(self.key, payload, hashlib.sha256).digest(), mac
            )
        except (ValueError, TypeError, msgpack.UnpackException):
            ok = False
        if not ok:
            self._reject(now, "forged", "the message's authentication code does not verify: not executed")
            return None
        h = msgpack.unpackb(payload, raw=False)
        kind = str(h.get("k", ""))
        if h.get("v") != PROTOCOL_VERSION:
            self._reject(now, "version", f"protocol version {h.get('v')} (this end speaks {PROTOCOL_VERSION})", kind)
            return None
        age = now - float(h.get("x", h["t"]))
        if age > self.max_age_s:
            why = f"sent {age:.0f} s ago, beyond the {self.max_age_s:.0f} s window: a replay"
            self._reject(now, "stale", why, kind)
            return None
        session = (float(h["id"][0]), str(h["id"][1]))
        if self._peer is None or session[0] > self._peer[0]:
            self._start_peer_session(session)
        elif session != self._peer:
            self._reject(now, "replayed", "from an earlier session of the other end: a replay, not executed", kind)
            return None
        self.last_heard = now
        self.stats.last_delay_s = age
        return Message(kind, h.get("b", {}), int(h["s"]), float(h["t"]), now), h

    def _start_peer_session(self, session: tuple[float, str]) -> None:
        """The other end started (or restarted): its sequence numbers begin again."""
        self._peer = session
        self._upto = 0
        self._held.clear()
        self._early.clear()
        self._peer_counter = 0
        self._peer_counters.clear()

    def _take_acks(self, h: dict, now: float) -> None:
        for seq in [s for s in self._unacked if s <= int(h.get("a", 0)) or s in set(h.get("sa", ()))]:
            p = self._unacked.pop(seq)
            if p.tries == 1:  # Karn: only unambiguous samples
                self._rtt_sample(now - p.first_sent)

    def _rtt_sample(self, r: float) -> None:
        s = self.stats
        if s.rtt_s is None:
            s.rtt_s, s.rtt_var_s = r, r / 2
        else:
            s.rtt_var_s = 0.75 * s.rtt_var_s + 0.25 * abs(s.rtt_s - r)
            s.rtt_s = 0.875 * s.rtt_s + 0.125 * r

    def _fresh(self, counter: int) -> bool:
        """Whether an unreliable message is new: not seen before, and within the window below the
        newest. Jitter lets a later message overtake an earlier one (an image its twin's telemetry),
        and the earlier is still worth having; the receiver judges what it is worth. A duplicate or a
        replay is dropped."""
        if counter in self._peer_counters or counter <= self._peer_counter - UNRELIABLE_WINDOW:
            self.stats.dropped_stale_order += 1
            return False
        self._peer_counters.add(counter)
        if counter > self._peer_counter:
            self._peer_counter = counter
            floor = counter - UNRELIABLE_WINDOW
            self._peer_counters = {c for c in self._peer_counters if c > floor}
        return True

    def _deliver(self, m: Message, counter: int) -> list[Message]:
        if m.seq == 0:
            return [m] if self._fresh(counter) else []
        if m.seq <= self._upto or m.seq in self._held or m.seq in self._early:
            self._reject(m.received, "duplicate", f"seq {m.seq} was received already: not executed again", m.kind)
            return []
        out = []
        if m.kind in URGENT:
            self._early.add(m.seq)
            out.append(m)
        else:
            self._held[m.seq] = m
        while self._upto + 1 in self._held or self._upto + 1 in self._early:
            self._upto += 1
            if self._upto in self._early:
                self._early.discard(self._upto)
            else:
                out.append(self._held.pop(self._upto))
        return out
