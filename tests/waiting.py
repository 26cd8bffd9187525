"""Waiting for something a test expects to come true: a site, a link or a page running beside it."""

from __future__ import annotations

from collections.abc import Callable

from app.bench.timing import until

__all__ = ["until", "wait"]


def wait(cond: Callable[[], object], timeout_s: float, what: str) -> None:
    """``cond`` true within ``timeout_s``, or the test fails saying what it waited for."""
    if not until(cond, timeout_s):
        raise AssertionError(f"timed out waiting for {what}")
