"""Waiting for something a test expects to come true: a site, a link or a page running beside it."""

from __future__ import annotations

import time
from collections.abc import Callable


def until(cond: Callable[[], object], timeout_s: float, poll_s: float = 0.05) -> bool:
    """Whether ``cond`` came true within ``timeout_s``."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(poll_s)
    return False


def wait(cond: Callable[[], object], timeout_s: float, what: str) -> None:
    """``cond`` true within ``timeout_s``, or the test fails saying what it waited for."""
    if not until(cond, timeout_s):
        raise AssertionError(f"timed out waiting for {what}")
