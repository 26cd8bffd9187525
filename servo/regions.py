"""The regions of an image a cycle reads: its trackers' windows with their searches and a margin.

Rendering in software is paid per pixel, and a servo cycle reads a fraction of its frames: the
windows of its edges, corners, markers and patterns, each with its search. A site asked for these
regions draws only them (``Site.capture(regions=)``), and the measurement checks, once the hand's motion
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


def regions_for(boxes: Iterable[np.ndarray], size: tuple[int, int], margin: float = MARGIN_PX) -> list[Region]:
    """Whole-pixel rectangles (u0, v0, w, h) inside an image of ``size`` (w, h), one for each box
    (u0, v0, u1, v1) grown by ``margin``. How they are drawn (merged, rounded up) is the site's to say."""
    w, h = size
    rects = []
    for b in boxes:
        u0, v0 = max(0, int(np.floor(b[0] - margin))), max(0, int(np.floor(b[1] - margin)))
        u1, v1 = min(w, int(np.ceil(b[2] + margin)) + 1), min(h, int(np.ceil(b[3] + margin)) + 1)
        if u1 > u0 and v1 > v0:
            rects.append((u0, v0, u1 - u0, v1 - v0))
    return rects


def covered(box: np.ndarray, regions: Sequence[Region], size: tuple[int, int]) -> bool:
    """Whether one region holds all of ``box`` (u0, v0, u1, v1) that lies in an image of ``size`` (a
    tracker reads nothing beyond the image: it repeats the border's pixels)."""
    w, h = size
    box = np.clip(box, 0, [w - 1, h - 1, w - 1, h - 1])
    return any(
        box[0] >= u0 and box[1] >= v0 and box[2] <= u0 + w - 1 and box[3] <= v0 + h - 1 for u0, v0, w, h in regions
    )
