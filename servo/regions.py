"""The regions of an image a cycle reads: its trackers' windows, a margin around them, in a few boxes.

Rendering in software is paid per pixel, and a servo cycle reads a fraction of its frames: the
windows of its edges, corners, markers and patterns, each with its search. A site asked for these
regions draws only them (``Site.capture(regions=)``), and the executor checks, once the hand's motion
has moved its windows, that every one still lies inside what was drawn; if not, it has the frame
drawn whole at the same instant, so a region too tight costs time, never a measurement.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from servo.site import Region

# Around each tracker's own reach (its window and search): what the hand's predicted motion moves its
# windows before they search (up to the step bound of a tracker's search, more with a large calibration
# error) and the corners' down-links.
MARGIN_PX = 12.0
# Each region costs a fixed part of a render (its own pass over the scene's geometry, about a
# millisecond here), so boxes that overlap or nearly touch are drawn as one, and at most this many.
MAX_REGIONS = 8
MERGE_SLACK = 1.25  # two boxes become one when their union is at most this much more than the two


def regions_for(boxes: Iterable[np.ndarray], size: tuple[int, int], margin: float = MARGIN_PX) -> list[Region]:
    """Whole-pixel rectangles (u0, v0, w, h) inside an image of ``size`` (w, h) that cover every box
    (u0, v0, u1, v1), each grown by ``margin``, merged into at most ``MAX_REGIONS``."""
    w, h = size
    rects = []
    for b in boxes:
        u0, v0 = max(0, int(np.floor(b[0] - margin))), max(0, int(np.floor(b[1] - margin)))
        u1, v1 = min(w, int(np.ceil(b[2] + margin)) + 1), min(h, int(np.ceil(b[3] + margin)) + 1)
        if u1 > u0 and v1 > v0:
            rects.append((u0, v0, u1, v1))
    rects = _merge(rects)
    return [(u0, v0, u1 - u0, v1 - v0) for u0, v0, u1, v1 in rects]


def _area(r: tuple[int, int, int, int]) -> int:
    return (r[2] - r[0]) * (r[3] - r[1])


def _union(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    return min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])


def _merge(rects: list[tuple[int, int, int, int]]) -> list[tuple[int, int, int, int]]:
    """Greedy: the pair whose union adds least area is merged while it adds little, or while too many
    are left (a few tens of boxes at most: the quadratic search is nothing beside a render)."""
    rects = list(rects)
    while len(rects) > 1:
        best, pair = None, None
        for i in range(len(rects)):
            for j in range(i + 1, len(rects)):
                u = _union(rects[i], rects[j])
                cost = _area(u) - (_area(rects[i]) + _area(rects[j]))
                if best is None or cost < best:
                    best, pair, merged = cost, (i, j), u
        i, j = pair
        if len(rects) <= MAX_REGIONS and _area(merged) > MERGE_SLACK * (_area(rects[i]) + _area(rects[j])):
            break
        rects = [r for k, r in enumerate(rects) if k not in (i, j)] + [merged]
    return rects


def covered(box: np.ndarray, regions: Sequence[Region], size: tuple[int, int]) -> bool:
    """Whether one region holds all of ``box`` (u0, v0, u1, v1) that lies in an image of ``size`` (a
    tracker reads nothing beyond the image: it repeats the border's pixels)."""
    w, h = size
    box = np.clip(box, 0, [w - 1, h - 1, w - 1, h - 1])
    return any(
        box[0] >= u0 and box[1] >= v0 and box[2] <= u0 + w - 1 and box[3] <= v0 + h - 1 for u0, v0, w, h in regions
    )
