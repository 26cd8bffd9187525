"""The link's clock: the wall clock when serving, the simulation clock in headless runs.

Every delay on the link and every timeout of the protocol reads one of these, so a headless test of a
7 s delay steps simulated time instead of waiting 7 s.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float: ...


class SimClock:
    """Simulated time, advanced by whoever steps the sites."""

    def __init__(self, start: float = 0.0) -> None:
        self._t = float(start)

    def now(self) -> float:
        return self._t

    def advance(self, seconds: float) -> None:
        if seconds < 0:
            raise ValueError("time does not run backwards")
        self._t += seconds


class WallClock:
    """Monotonic wall time. Two processes on one machine share it: both read CLOCK_MONOTONIC."""

    def now(self) -> float:
        return time.monotonic()
