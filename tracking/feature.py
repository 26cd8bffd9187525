"""What every tracked feature shares: an explicit verdict at initialisation and a loss state.

A feature that cannot be trusted says so (``lost`` with a reason) instead of reporting a wrong lock;
the executor stops on it, the operator reads the reason.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Verdict:
    """The answer to an initialisation: accepted, or rejected with a sentence for the operator."""

    accepted: bool
    reason: str = ""
    # rejected for another feature of its kind close beside it (a narrower search may tell them apart)
    ambiguous: bool = False

    @classmethod
    def accept(cls) -> Verdict:
        return cls(True)

    @classmethod
    def reject(cls, reason: str, ambiguous: bool = False) -> Verdict:
        return cls(False, reason, ambiguous)

    def __bool__(self) -> bool:
        return self.accepted
