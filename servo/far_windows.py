"""Far windows: an edge's second window, a window and a half or more along it from its first.

Two windows on one edge give its angle over their whole span, where one 20 px window gives it over
20 px. A hand edge that corners are built on gets one beside the corner farthest from its click, kept
in place by its corners (the down-link, ``EdgeAnchor``); a scene edge seen by a fixed rig gets one on
whichever side the edge runs on, once. A far window that loses its edge or slides onto another one is
dropped and tried again ``FAR_RETRY_CYCLES`` later, up to ``FAR_ATTEMPTS`` tries in a row.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

from tracking.edges import EdgeGeometry, EdgeSegment, EdgeState
from tracking.network import EdgeAnchor, FarWindow, Value, finite, same_edge

# A far window refused or dropped (one that slid onto another edge passing behind the disk on its way
# in) is tried again this many cycles later, on a whole image of its camera. Without it the floppy's
# leading edge ended phase 1 on its clicked windows alone on bench seeds 2 and 3, and S, 70 px along it
# from the click, sat 0.5 px off its true image (seed 2, right camera): S holds the disk's turn about L.
FAR_RETRY_CYCLES = 10
# Tries in a row that find no edge there before an edge goes on without one: the label's top edge does
# not run on beside R, and each try draws its camera's whole image. A far window dropped starts again
# (the leading edge's, dropped on the way in, was placed again on its fourth try: seed 2).
FAR_ATTEMPTS = 6

Key = tuple[str, str]  # (feature, camera)
WholeImage = Callable[[str], np.ndarray]  # a camera's whole image of this cycle


def far_segment(t: EdgeSegment, candidates: Sequence[np.ndarray], image: np.ndarray) -> EdgeSegment | None:
    """A second window on the edge of ``t`` at the first of ``candidates`` where it locks on the same
    edge (its polarity, within a pixel of its line and a few degrees of its direction), searching
    ``FarWindow.SEARCH_PX`` across it."""
    g = t.geometry
    geometry = EdgeGeometry(g.length, min(g.search, FarWindow.SEARCH_PX), g.mask)
    for at in candidates:
        seg = EdgeSegment(geometry, t.min_contrast, name=f"{t.name} (far window)")
        if not seg.initialise(image, at, t.state.angle):
            continue
        if seg.polarity == t.polarity and same_edge(t.state, seg.state):
            return seg
    return None


def _tracking(t: object) -> bool:
    return isinstance(t, EdgeSegment) and t.state is not None and not t.state.lost


class FarWindows:
    """Every edge's far window, by (edge, camera): placed, kept in place, dropped and tried again."""

    def __init__(self) -> None:
        self.windows: dict[Key, FarWindow | None] = {}  # None: none for now
        self._retry: dict[Key, float] = {}  # the cycle from which a missing one is tried again
        self._tries: dict[Key, int] = {}  # tries in a row that found no edge there
        self._anchors: dict[Key, EdgeAnchor] = {}  # hand edges' first windows, by their corners

    def clear(self) -> None:
        self.windows.clear()
        self._retry.clear()
        self._tries.clear()
        self._anchors.clear()

    def tried(self, key: Key) -> bool:
        return key in self.windows

    def segments(self, cam: str) -> list[EdgeSegment]:
        """The far windows placed in ``cam``."""
        return [f.segment for (_, c), f in self.windows.items() if c == cam and f is not None]

    def due(self, key: Key, cycle: int) -> bool:
        """Whether an edge's far window is to be placed at ``cycle``: never tried, or refused or dropped
        ``FAR_RETRY_CYCLES`` ago (the scene behind a hand edge changes as the hand moves)."""
        if key not in self.windows:
            return True
        return self.windows[key] is None and cycle >= self._retry.get(key, 0)

    def set(self, key: Key, far: FarWindow | None, cycle: int, dropped: bool = False) -> None:
        """A far window placed, refused where it was tried, or ``dropped`` (it lost its edge)."""
        self.windows[key] = far
        tries = 0 if far is not None or dropped else self._tries.get(key, 0) + 1
        self._tries[key] = tries
        if far is None:
            self._retry[key] = cycle + FAR_RETRY_CYCLES if tries < FAR_ATTEMPTS else np.inf

    def line(self, key: Key, s: EdgeState, image: np.ndarray, cycle: int) -> np.ndarray:
        """The edge's line: through both of its windows when it has a far one, else its one window's. A
        far window lost is dropped, and the edge goes on on its clicked window."""
        far = self.windows.get(key)
        if far is None:
            return s.line
        s2 = far.segment.track(image)
        # checked every cycle: a far window that slides onto another edge passing behind the plate (the
        # floppy's leading edge on its way in) would turn the line with it; looser than at the start
        if s2.lost or not same_edge(s, s2, off_px=2.0, turn_deg=5.0):
            self.set(key, None, cycle, dropped=True)
            return s.line
        return FarWindow.line(s.point, s2.point, s.line)

    def move(self, key: Key, moved: np.ndarray) -> None:
        """The far window's search moved by ``moved`` px (the hand's predicted motion)."""
        far = self.windows.get(key)
        if far is not None and far.segment.window is not None:
            far.segment.predict(far.segment.window.centre + moved)

    def down_link(
        self,
        edge_corners: Mapping[str, list[str]],
        cameras: Sequence[str],
        trackers: Mapping[Key, object],
        values: Mapping[Key, Value],
        whole: WholeImage,
        cycle: int,
    ) -> None:
        """Each hand edge picked for a corner (a meet of two edges) keeps its window's place along the
        edge, between its two corners or from its one (``EdgeAnchor``): otherwise the window stays put
        while the edge slides along itself, and runs off its end. Each such edge gets a far window
        too, on a whole image, beside the corner farthest from its click, kept in place the same way."""
        for e, meets in edge_corners.items():
            for cam in cameras:
                t = trackers.get((e, cam))
                at = [finite(values[(m, cam)].h) for m in meets[:2]]
                if not _tracking(t) or any(p is None for p in at):
                    continue
                other = at[1] if len(at) > 1 else None
                anchor = self._anchors.setdefault((e, cam), EdgeAnchor(t.window.centre, at[0], other))
                t.predict(anchor.place(t.state.direction, at[0], other))
                if self.due((e, cam), cycle):
                    place = FarWindow.place(t.state.point, at, t.geometry.length)
                    seg = far_segment(t, [] if place is None else [place], whole(cam))
                    self.set((e, cam), seg and FarWindow(seg, EdgeAnchor(seg.window.centre, at[0], other)), cycle)
                far = self.windows[(e, cam)]
                if far is not None and far.anchor is not None:
                    far.segment.predict(far.anchor.place(t.state.direction, at[0], other))

    def scene(
        self,
        edges: Sequence[str],
        cameras: Sequence[str],
        trackers: Mapping[Key, object],
        whole: WholeImage,
        cycle: int,
    ) -> None:
        """A scene edge seen by a fixed rig stands still in the images: its far window goes a window and
        a half along it from the click, on whichever side the edge goes on, once (the drive's front
        edges that give the floppy's V1: their angle is the vanishing point's)."""
        for e in edges:
            for cam in cameras:
                t = trackers.get((e, cam))
                if not self.due((e, cam), cycle) or not _tracking(t):
                    continue
                step = 1.5 * t.geometry.length * t.state.direction
                seg = far_segment(t, [t.state.point + step, t.state.point - step], whole(cam))
                self.set((e, cam), seg and FarWindow(seg, None), cycle)
