"""The protocol on an impaired link: exactly once, in order, authenticated, replays refused."""

from __future__ import annotations

import time

import numpy as np
import pytest

from sim.link.channel import DirectionSettings, LinkSettings
from sim.link.clock import SimClock
from sim.link.protocol import Endpoint, load_key
from sim.link.transport import ZmqCarrier, in_process

KEY = b"a shared key of the test, 32 b.."


class Tap:
    """A carrier that keeps a copy of everything sent through it and lets the test inject bytes."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.sent: list[bytes] = []
        self.injected: list[bytes] = []
        self.drop_next = 0

    def send(self, wire: bytes) -> None:
        self.sent.append(wire)
        if self.drop_next:
            self.drop_next -= 1
            return
        self.inner.send(wire)

    def receive(self) -> list[bytes]:
        out = self.inner.receive() + self.injected
        self.injected = []
        return out


_SOCKETS: list[ZmqCarrier] = []


@pytest.fixture(params=["in-process", "socket"], autouse=True)
def transport(request):
    """Every test here runs on both carriers: the protocol cannot tell them apart."""
    global TRANSPORT
    TRANSPORT = request.param
    yield request.param
    while _SOCKETS:
        _SOCKETS.pop().close()


def _connected(g: ZmqCarrier, r: ZmqCarrier) -> None:
    """Wait until the TCP connection stands (a bound socket with no peer yet has nowhere to send)."""
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        r.socket.send(b"")
        if g.socket.poll(20):
            break
    else:
        raise RuntimeError("the test sockets did not connect")
    while g.socket.poll(50):
        g.socket.recv()


def pair(settings: LinkSettings, seed: int = 0, key_remote: bytes = KEY):
    clock = SimClock()
    if TRANSPORT == "in-process":
        g, r = in_process(settings, clock, seed)
    else:
        g = ZmqCarrier("tcp://127.0.0.1:*", True, settings.downlink, clock, seed)
        r = ZmqCarrier(g.address, False, settings.uplink, clock, seed + 1)
        _SOCKETS.extend((g, r))
        _connected(g, r)
    ground = Endpoint(KEY, clock, Tap(g))
    clock.advance(0.001)
    remote = Endpoint(key_remote, clock, Tap(r))
    return clock, ground, remote


def run(clock: SimClock, ground: Endpoint, remote: Endpoint, seconds: float, dt: float = 0.05):
    got_remote, got_ground = [], []
    for _ in range(round(seconds / dt)):
        if TRANSPORT == "socket":
            time.sleep(0.001)  # the bytes cross a real socket: give them the moment that takes
        clock.advance(dt)
        got_remote += remote.poll()
        got_ground += ground.poll()
    return got_remote, got_ground


def test_every_command_arrives_exactly_once_and_in_order_through_loss_duplication_and_reordering() -> None:
    lossy = DirectionSettings(delay_s=3.0, jitter_s=1.0, loss=0.2, duplicate=0.2)
    clock, ground, remote = pair(LinkSettings(lossy, lossy), seed=3)
    rng = np.random.default_rng(0)
    sent, got = [], []
    for i in range(200):
        sent.append(ground.send("velocity", {"i": i}))
        for _ in range(int(rng.integers(0, 3))):
            if TRANSPORT == "socket":
                time.sleep(0.001)
            clock.advance(0.05)
            got += remote.poll()
            ground.poll()
    for _ in range(2000):
        if ground.unacknowledged == 0:
            break
        r, _ = run(clock, ground, remote, 0.5)
        got += r
    assert ground.unacknowledged == 0
    assert [m.body["i"] for m in got] == list(range(200))
    assert [m.seq for m in got] == sent
    line = ground.carrier.inner.out if TRANSPORT == "in-process" else remote.carrier.inner.line
    assert line.lost > 20 and line.duplicated > 20  # the link really was that bad
    assert any(e.kind == "duplicate" for e in remote.events)  # duplicates seen and refused
    assert ground.stats.retransmissions > 0


def test_unreliable_messages_overtaken_on_the_way_are_delivered_once_and_replays_are_not() -> None:
    # jitter twice the sending period: later messages overtake earlier ones; some are sent twice
    jittery = DirectionSettings(delay_s=1.0, jitter_s=1.0, loss=0.1, duplicate=0.3)
    clock, ground, remote = pair(LinkSettings(jittery, jittery), seed=4)
    got = []
    for i in range(100):
        ground.send("image", {"i": i}, reliable=False)
        r, _ = run(clock, ground, remote, 0.5, dt=0.1)
        got += r
    got += run(clock, ground, remote, 3.0)[0]
    order = [m.body["i"] for m in got if m.kind == "image"]
    line = ground.carrier.inner.out if TRANSPORT == "in-process" else remote.carrier.inner.line
    assert line.duplicated > 10 and line.lost > 3  # the link really did duplicate and lose
    assert order != sorted(order)  # and reorder: what came late was still delivered
    assert len(order) == len(set(order)) >= 100 - line.lost  # each once (a lost one's twin may stand in)
    # the same bytes again: a replay, dropped
    remote.carrier.injected.append(ground.carrier.sent[-1])
    assert [m for m in run(clock, ground, remote, 0.1)[0] if m.kind == "image"] == []


def test_an_estop_overtakes_a_lost_command_and_is_still_delivered_once() -> None:
    clock, ground, remote = pair(LinkSettings.symmetric(1.0))
    ground.carrier.drop_next = 1  # the first transmission of the dispatch is lost
    ground.send("dispatch", {"op": 1})
    ground.send("estop")
    got, _ = run(clock, ground, remote, 1.2)
    assert [m.kind for m in got] == ["estop"]  # not held back behind the gap
    later, _ = run(clock, ground, remote, 10.0)
    assert [m.kind for m in later] == ["dispatch"]  # the retransmission fills the gap; estop not again


def test_a_forged_command_is_rejected_and_logged() -> None:
    clock, ground, remote = pair(LinkSettings.symmetric(0.5))
    ground.send("dispatch", {"op": "real"})
    run(clock, ground, remote, 1.0)
    wire = bytearray(ground.carrier.sent[0])
    wire[-40] ^= 0x01  # one bit of the payload or its code
    remote.carrier.injected.append(bytes(wire))
    got, _ = run(clock, ground, remote, 0.1)
    assert got == []
    assert remote.events[-1].kind == "forged"
    # a sender with the wrong key is refused the same way
    clock2, g2, r2 = pair(LinkSettings.symmetric(0.5), key_remote=b"another key entirely, 32 bytes.")
    g2.send("dispatch", {"op": "x"})
    got2, _ = run(clock2, g2, r2, 1.0)
    assert got2 == [] and {e.kind for e in r2.events} == {"forged"}


def test_replayed_commands_are_rejected_by_sequence_age_and_session() -> None:
    clock, ground, remote = pair(LinkSettings.symmetric(0.5))
    ground.send("dispatch", {"op": 7})
    first, _ = run(clock, ground, remote, 1.0)
    assert len(first) == 1
    captured = ground.carrier.sent[0]
    # the same bytes again, a moment later: a duplicate, not executed again
    remote.carrier.injected.append(captured)
    assert run(clock, ground, remote, 0.1)[0] == []
    assert remote.events[-1].kind == "duplicate"
    # much later: outside the window
    run(clock, ground, remote, 61.0)
    remote.carrier.injected.append(captured)
    assert run(clock, ground, remote, 0.1)[0] == []
    assert remote.events[-1].kind == "stale"
    # the ground station restarts: the remote follows its new session; the old one's bytes are refused
    g_new = Endpoint(KEY, clock, ground.carrier)
    g_new.send("dispatch", {"op": 8})
    got, _ = run(clock, g_new, remote, 1.0)
    assert [m.body["op"] for m in got] == [8]
    old = Endpoint(KEY, SimClock(clock.now() - 5.0), Tap(_Sink()))  # a session that started before
    old.session = ground.session
    old._next_seq = 5
    old.send("dispatch", {"op": 9})
    remote.carrier.injected.append(old.carrier.sent[0])
    assert run(clock, g_new, remote, 0.1)[0] == []
    assert remote.events[-1].kind == "replayed"


class _Sink:
    def send(self, wire: bytes) -> None:
        pass

    def receive(self) -> list[bytes]:
        return []


def test_a_replayed_heartbeat_does_not_count_as_a_sign_of_life() -> None:
    clock, ground, remote = pair(LinkSettings.symmetric(0.5))
    ground.send("heartbeat", reliable=False)
    got, _ = run(clock, ground, remote, 1.0)
    assert [m.kind for m in got] == ["heartbeat"]
    remote.carrier.injected.append(ground.carrier.sent[0])
    assert run(clock, ground, remote, 0.1)[0] == []


def test_a_missing_key_is_a_clear_error(tmp_path, monkeypatch) -> None:
    monkeypatch.delenv("TELESERVO_LINK_KEY", raising=False)
    with pytest.raises(ValueError, match="TELESERVO_LINK_KEY"):
        load_key()
    short = tmp_path / "k"
    short.write_text("short")
    with pytest.raises(ValueError, match="at least 16 bytes"):
        load_key(short)
    short.write_text("x" * 32 + "\n")
    assert load_key(short) == b"x" * 32


def test_the_bandwidth_budget_queues_messages_behind_each_other() -> None:
    from sim.link.channel import DelayLine

    clock = SimClock()
    line = DelayLine(DirectionSettings(delay_s=1.0, bandwidth_bytes_per_s=10_000), clock)
    for _ in range(5):
        line.push(b"x" * 1000)  # 0.1 s of transmission each
    assert line.queue_s == pytest.approx(0.5)
    arrivals = []
    for _ in range(40):
        clock.advance(0.05)
        arrivals += [clock.now()] * len(line.pop_due())
    # the first leaves after 0.1 s and lands a second later; each next one 0.1 s behind it
    assert arrivals == pytest.approx([1.1, 1.2, 1.3, 1.4, 1.5], abs=0.051)


def test_a_command_retransmitted_for_longer_than_the_replay_window_still_arrives() -> None:
    clock, ground, remote = pair(LinkSettings.symmetric(0.5))
    ground.carrier.drop_next = 8  # the first eight transmissions are lost: it is resent for over a minute
    ground.send("dispatch", {"op": 3})
    got = []
    for _ in range(30):
        r, _ = run(clock, ground, remote, 5.0)
        got += r
        if got:
            break
    assert [m.body["op"] for m in got] == [3]
    assert clock.now() > remote.max_age_s  # it arrived after the window its first sending opened
    assert not any(e.kind == "stale" for e in remote.events)
