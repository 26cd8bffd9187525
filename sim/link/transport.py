"""Carriers: the bytes' way between the ends. In-process (both sites in one program, on one clock) or
a ZeroMQ socket (the remote in its own process or machine). Both put the same DelayLine in the way,
so the protocol above them, and its tests, cannot tell them apart.
"""

from __future__ import annotations

import contextlib

from sim.link.channel import DelayLine, DirectionSettings, LinkSettings
from sim.link.clock import Clock


class DelayLineCarrier:
    """Sends into one delay line and receives from another."""

    def __init__(self, out: DelayLine, into: DelayLine) -> None:
        self.out = out
        self.into = into

    def send(self, wire: bytes) -> None:
        self.out.push(wire)

    def receive(self) -> list[bytes]:
        return self.into.pop_due()


def in_process(settings: LinkSettings, clock: Clock, seed: int = 0) -> tuple[DelayLineCarrier, DelayLineCarrier]:
    """The two ends of an in-process link: (ground, remote)."""
    up = DelayLine(settings.uplink, clock, seed)
    down = DelayLine(settings.downlink, clock, seed + 1)
    return DelayLineCarrier(up, down), DelayLineCarrier(down, up)


class ZmqCarrier:
    """One end of a TCP link (ZeroMQ DEALER sockets, which reconnect by themselves).

    The delay, jitter and loss of the direction *into* this end are applied here, on arrival, on the
    wall clock; the other end applies its own. A full send queue drops the message, as a saturated
    link would, and the protocol retransmits.
    """

    def __init__(self, address: str, bind: bool, incoming: DirectionSettings, clock: Clock, seed: int = 0) -> None:
        import zmq

        self._zmq = zmq
        self._ctx = zmq.Context.instance()
        self.socket = self._ctx.socket(zmq.DEALER)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.setsockopt(zmq.SNDHWM, 1000)
        if bind:
            self.socket.bind(address)  # "tcp://host:*" picks a free port: see ``address``
            self.address = self.socket.getsockopt_string(zmq.LAST_ENDPOINT)
        else:
            self.socket.connect(address)
            self.address = address
        self.line = DelayLine(incoming, clock, seed)

    def send(self, wire: bytes) -> None:
        with contextlib.suppress(self._zmq.Again):
            self.socket.send(wire, self._zmq.NOBLOCK)

    def receive(self) -> list[bytes]:
        while True:
            try:
                self.line.push(self.socket.recv(self._zmq.NOBLOCK))
            except self._zmq.Again:
                break
        return self.line.pop_due()

    def close(self) -> None:
        self.socket.close(0)
