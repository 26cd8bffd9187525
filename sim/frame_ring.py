"""The remote's frames kept for specs picked on an old one: a ring of the last seconds, and a held frame.

A spec is picked on a frame that is already a downlink old when the operator sees it, and it arrives
an uplink later; the remote finds its features on that frame and follows them forward through the
frames since (``servo.measure``). The ring covers the round trip. An operator who takes minutes to
pick needs more, and the ground asks for it: while an operation is being built on frame F, F is held
(``pin``). Frames after F leave the ring as usual, except those in which something moved since the
last one kept: the arm, fingers or heads (their encoders), or the scene itself (a coarse image of
each camera). With the arm at rest for ten minutes, F and the newest frames are all that catch-up
reads, and nothing grows; while things move, the frames kept are bounded by ``keep_max``, past which
the held frame is let go with the reason.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np

from servo.site import Frame

# encoders that moved more than this (rad, or m for a prismatic finger) since the last frame kept:
# about 0.1 mm at a metre, a tenth of a pixel in the external pair
MOVED_RAD = 1e-4
# a scene that moved: a grey level of change in an image averaged over 8x8 pixel blocks (the renderer's
# noise averages out there; a part that slid a millimetre does not)
THUMB_SCALE = 8
MOVED_GREY = 4.0


@dataclass(frozen=True)
class RingEntry:
    frames: dict[str, Frame]  # the set of one instant, whole and in grey
    pose: np.ndarray  # the site's encoders when it was taken
    thumbs: tuple[np.ndarray, ...]  # each camera's image, averaged over blocks

    @property
    def index(self) -> int:
        return next(iter(self.frames.values())).index

    @property
    def time(self) -> float:
        return next(iter(self.frames.values())).time

    def moved_since(self, other: RingEntry) -> bool:
        if other.pose.shape != self.pose.shape or np.abs(self.pose - other.pose).max() > MOVED_RAD:
            return True
        return any(
            float(np.abs(a.astype(np.int16) - b.astype(np.int16)).max()) > MOVED_GREY
            for a, b in zip(self.thumbs, other.thumbs, strict=True)
        )


def entry(frames: Mapping[str, Frame], encoders: Mapping[str, float]) -> RingEntry:
    thumbs = tuple(
        cv2.resize(
            f.image, (f.image.shape[1] // THUMB_SCALE, f.image.shape[0] // THUMB_SCALE), interpolation=cv2.INTER_AREA
        )
        for f in frames.values()
    )
    return RingEntry(dict(frames), np.array([encoders[k] for k in sorted(encoders)], float), thumbs)


class FrameRing:
    """The last ``span_s`` of frame sets, and the frames since a held one that catch-up needs."""

    def __init__(self, span_s: float, keep_max: int) -> None:
        self.span_s = span_s
        self.keep_max = keep_max
        self._ring: deque[RingEntry] = deque()
        self._kept: list[RingEntry] = []  # the held frame and the frames after it where things moved
        self.held: int | None = None  # the frame the ground asked to keep

    def __len__(self) -> int:
        return len(self._ring) + len(self._kept)

    @property
    def oldest(self) -> int | None:
        first = self._kept or self._ring
        return first[0].index if first else None

    @property
    def newest(self) -> dict[str, Frame] | None:
        return self._ring[-1].frames if self._ring else None

    def sets(self) -> list[dict[str, Frame]]:
        """Every set held, oldest first."""
        return [e.frames for e in (*self._kept, *self._ring)]

    def add(self, e: RingEntry, now: float) -> str:
        """A new set in; the ones older than the span out. Returns why the held frame was let go, or ""."""
        self._ring.append(e)
        why = ""
        while self._ring and self._ring[0].time < now - self.span_s:
            old = self._ring.popleft()
            if self.held is None or old.index < self.held:
                continue
            if old.index == self.held or old.moved_since(self._kept[-1]):
                self._kept.append(old)
            if len(self._kept) > self.keep_max:
                why = (
                    f"frame {self.held} the operation is being picked on was let go: things moved in more than "
                    f"{self.keep_max} frames since it, more than the remote keeps. Begin again on the newest images"
                )
                self.release()
        return why

    def pin(self, index: int) -> str:
        """Hold frame ``index`` (and what catch-up needs after it) until released; why not, or ""."""
        if self.held == index:
            return ""
        self.release()
        if not any(e.index == index for e in self._ring):
            oldest = f"the oldest held is {self.oldest}" if self._ring else "none are held"
            return (
                f"frame {index} cannot be kept for the picks: it is no longer held ({oldest}). "
                "Begin again on the newest images"
            )
        self.held = index
        return ""

    def release(self) -> None:
        self.held = None
        self._kept.clear()

    def since(self, index: int) -> list[dict[str, Frame]]:
        """Frame ``index`` and what follows it, oldest first: the kept ones, then the ring."""
        return [e.frames for e in (*self._kept, *self._ring) if e.index >= index]

    def clear(self) -> None:
        self._ring.clear()
        self.release()
