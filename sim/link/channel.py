"""One direction of the link: what the space segment does to the bytes between two ends.

Each message leaves when the transmitter is free (a bandwidth budget in bytes per second, shared by
everything on this direction), flies for the delay plus a jitter drawn uniformly from [0, jitter], and
may be lost or duplicated. Jitter wider than the spacing of messages reorders them, as a real link does.
"""

from __future__ import annotations

import heapq
from dataclasses import asdict, dataclass

import numpy as np

from sim.link.clock import Clock


@dataclass(frozen=True)
class DirectionSettings:
    delay_s: float = 3.0
    jitter_s: float = 0.0  # extra delay, uniform in [0, jitter_s]
    loss: float = 0.0  # probability that a message never arrives
    duplicate: float = 0.0  # probability that a message arrives twice (each copy its own delay)
    bandwidth_bytes_per_s: float | None = None  # None: unlimited

    def __post_init__(self) -> None:
        if self.delay_s < 0 or self.jitter_s < 0:
            raise ValueError("delay and jitter must be >= 0 s")
        for name in ("loss", "duplicate"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1)")
        if self.bandwidth_bytes_per_s is not None and self.bandwidth_bytes_per_s <= 0:
            raise ValueError("bandwidth must be positive")

    def summary(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class LinkSettings:
    """Both directions. The default is the ROTEX-like 6 s round trip, 3 s each way."""

    uplink: DirectionSettings = DirectionSettings()
    downlink: DirectionSettings = DirectionSettings()

    @classmethod
    def symmetric(cls, delay_s: float = 3.0, **kw) -> LinkSettings:
        d = DirectionSettings(delay_s=delay_s, **kw)
        return cls(d, d)

    @property
    def round_trip_s(self) -> float:
        return self.uplink.delay_s + self.downlink.delay_s

    def summary(self) -> dict:
        return {"uplink": self.uplink.summary(), "downlink": self.downlink.summary()}


class DelayLine:
    """Holds each pushed message until its arrival time on ``clock``; some never arrive, some twice."""

    def __init__(self, settings: DirectionSettings, clock: Clock, seed: int = 0) -> None:
        self.settings = settings
        self.clock = clock
        self._rng = np.random.default_rng(seed)
        self._heap: list[tuple[float, int, bytes]] = []
        self._order = 0
        self._busy_until = 0.0
        self.sent = self.lost = self.duplicated = 0
        self.bytes_sent = 0
        self.cut_until = float("-inf")  # an outage: everything pushed before this time is lost

    def cut(self, seconds: float) -> None:
        """An outage from now for ``seconds``: nothing pushed meanwhile arrives (fault injection)."""
        self.cut_until = self.clock.now() + seconds

    def push(self, payload: bytes) -> None:
        s = self.settings
        now = self.clock.now()
        self.sent += 1
        self.bytes_sent += len(payload)
        leave = now
        if s.bandwidth_bytes_per_s is not None:
            leave = max(now, self._busy_until) + len(payload) / s.bandwidth_bytes_per_s
            self._busy_until = leave
        if now < self.cut_until:
            self.lost += 1
            return
        copies = 2 if self._rng.random() < s.duplicate else 1
        self.duplicated += copies - 1
        for _ in range(copies):
            if self._rng.random() < s.loss:
                self.lost += 1
                continue
            arrive = leave + s.delay_s + s.jitter_s * self._rng.random()
            heapq.heappush(self._heap, (arrive, self._order, payload))
            self._order += 1

    def pop_due(self) -> list[bytes]:
        """The messages whose arrival time has come, in arrival order."""
        now = self.clock.now()
        out = []
        while self._heap and self._heap[0][0] <= now:
            out.append(heapq.heappop(self._heap)[2])
        return out

    @property
    def in_flight(self) -> int:
        return len(self._heap)

    @property
    def queue_s(self) -> float:
        """How long a message pushed now waits for the transmitter (the bandwidth backlog)."""
        return max(0.0, self._busy_until - self.clock.now())
