"""The true world behind a station whose remote runs in this process, for a test to measure against.

The station never reads it (the truth boundary); a test may, to say where things truly are. The remote's
thread holds it privately on purpose, so this is the one place that reaches in.
"""

from __future__ import annotations


def remote_started(station) -> bool:
    """Whether the station's in-process remote has started."""
    return bool(station._remote)


def true_world(station):
    """The remote's true ``sim.world.World`` (a station started with ``in_process=True``)."""
    return station._remote[0].site._world
