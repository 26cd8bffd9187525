"""Scheduling priorities of the two sites on a shared machine.

The robot's on-board loop must keep time; the ground station's prediction comes next; the operator's
browser draws with what is left. That is the order a deployment gets for free (the remote on its own
computer), and the one a single machine needs: a browser drawing WebGL in software raises its own GPU
thread to nice -8 where the system lets it (measured: Chromium run as root), and the sites at 0 then lost
half their rate to its drawing. Where the system refuses a raise (no CAP_SYS_NICE, as for most users,
whose browser cannot raise itself either), everything stays at 0 and says so.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager, suppress

ONBOARD_NICE = -10  # the remote's control loop
STATION_NICE = -9  # the ground station: the local model's prediction, the link, the page's server


def raise_priority(nice: int, who: str) -> tuple[int, str]:
    """Set this process's nice value; call it before the threads start (each inherits it, a
    renderer's among them). Returns the value it runs at and a sentence for the operator."""
    now = os.getpriority(os.PRIO_PROCESS, 0)
    if nice >= now:
        return now, f"{who} at nice {now}"
    try:
        os.setpriority(os.PRIO_PROCESS, 0, nice)
    except PermissionError:
        return now, f"{who} at nice {now}: raising it to {nice} needs CAP_SYS_NICE"
    return nice, f"{who} at nice {nice}"


@contextmanager
def station_priority(raised: bool = True) -> Iterator[str]:
    """This process as the station for a block (benchmarks beside their peer): raised as `teleservo
    serve` raises it, or at nice 0; its old value comes back after."""
    was = os.getpriority(os.PRIO_PROCESS, 0)
    if raised:
        _, said = raise_priority(STATION_NICE, "station")
    else:
        os.setpriority(os.PRIO_PROCESS, 0, max(was, 0))  # lowering one's own priority is always allowed
        said = "station at nice 0"
    try:
        yield said
    finally:
        with suppress(PermissionError):
            os.setpriority(os.PRIO_PROCESS, 0, was)
