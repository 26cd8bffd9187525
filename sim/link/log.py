"""The session log: every message that crossed the link at the ground station, with when it arrived.

A stream of msgpack records on disk, appended as they happen (a crash loses at most the last
record). Replaying it gives back what the operator saw and when: each image with its frame id, the
time it was taken on the remote and the time it reached the ground.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgpack

LOG_VERSION = 1


@dataclass(frozen=True)
class Record:
    at: float  # the ground's clock when the message arrived (down) or left (up)
    direction: str  # "down" (from the remote), "up" (to it), or "ground" (the ground's own events)
    kind: str
    sent: float  # the sender's clock when it was sent
    body: dict[str, Any]


class SessionLog:
    def __init__(self, path: str | Path, header: dict[str, Any] | None = None) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = self.path.open("wb")
        self._packer = msgpack.Packer(use_bin_type=True)
        self._f.write(self._packer.pack({"log": "teleservo session", "version": LOG_VERSION, **(header or {})}))

    def write(self, r: Record) -> None:
        self._f.write(self._packer.pack([r.at, r.direction, r.kind, r.sent, r.body]))
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def _open(f) -> tuple[dict[str, Any], msgpack.Unpacker]:
    unpacker = msgpack.Unpacker(f, raw=False)
    try:
        header = next(unpacker, None)
    except (ValueError, msgpack.UnpackException):
        header = None
    if not isinstance(header, dict) or header.get("log") != "teleservo session":
        raise ValueError(f"{f.name} is not a teleservo session log")
    return header, unpacker


def read_header(path: str | Path) -> dict[str, Any]:
    """The log's header: the session's settings."""
    with Path(path).open("rb") as f:
        return _open(f)[0]


def read_log(path: str | Path) -> Iterator[Record]:
    """The log's records in the order they happened."""
    with Path(path).open("rb") as f:
        for at, direction, kind, sent, body in _open(f)[1]:
            yield Record(at, direction, kind, sent, body)
