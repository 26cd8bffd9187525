"""A plate's outline (the floppy disk): which of its two faces' edges each camera sees.

A plate of thickness t seen from beyond one of its sides shows that side as a sliver, and its outline
there is the back face's edge, not the front's. At the floppy's slot mouth the right camera sees the
disk's side nearer the slot's right end that way, and the left camera the other side: the tracked
edges lay on the back face's edges in those images (within 0.03 px) and on the front face's in the
others, 0.15-0.3 px apart. The servo, putting those outlines on L and M, left the disk 0.3-0.8 mm off
the insertion axis towards the cameras on most seeds and turned it 0.7-0.9 degrees about it.

The thickness is the disk's, known like its size; the face's plane comes from the corners triangulated
with the believed rig. In each image the outline is whichever face's edge lies farther out, and the
servo is given the front face's edge: the measured line moved in by the back edge's lead over it. The
lead is a fraction of a pixel, and the believed calibration's error a fraction of that (with the
default errors, 40-97 % of the offset is taken out, none made worse: tests/servo/test_outline.py).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from servo.tasks import Measurement, Rig

GRAZING = 0.1  # |cos| between a ray and the face's normal under which the face is seen edge on
ALONG_PX = 30.0  # the two points of each image line taken to the face, either side of the plate's middle


def outline_shifts(
    rig: Rig, m: Measurement, edges: Sequence[str], corners: Sequence[str], thickness_m: float
) -> dict[tuple[str, int], float]:
    """For each outline edge and camera (index), what to add to the measured line's c so that it runs
    along the front face's edge: 0 where that edge is the outline already. ``corners`` are points of
    the front face (three or more, not on one line); with fewer, or a degenerate face, nothing moves."""
    X = [rig.point(m, n) for n in corners if n in m.points]
    if len(X) < 3:
        return {}
    n = np.cross(X[1] - X[0], X[2] - X[0])
    if np.linalg.norm(n) < 1e-9:
        return {}
    n /= np.linalg.norm(n)
    if n @ (np.mean([c.c for c in rig.cams], axis=0) - X[0]) < 0:
        n = -n  # the front face looks at the cameras
    # the plate's side of each line from the images themselves: the believed cameras reproject the
    # triangulated corners tens of pixels off (3 degrees of pose error), onto the wrong side of an edge
    seen = [name for name in corners if name in m.points]
    centres = [np.mean([np.asarray(m.points[name][i], float)[:2] for name in seen], axis=0) for i in range(2)]
    out: dict[tuple[str, int], float] = {}
    for e in edges:
        if e not in m.lines:
            continue
        for i, cam in enumerate(rig.cams):
            l, centre = np.asarray(m.lines[e][i], float), centres[i]
            s = -1.0 if l[:2] @ centre + l[2] > 0 else 1.0  # s * (l . p) > 0 outside the plate
            foot = centre - (l[:2] @ centre + l[2]) * l[:2]
            along = np.array([-l[1], l[0]])
            rays = cam.backproject(np.array([foot - ALONG_PX * along, foot + ALONG_PX * along]))
            facing = rays @ n
            if np.any(np.abs(facing) < GRAZING):
                out[(e, i)] = 0.0  # the face seen edge on: where its edges are says nothing of its thickness
                continue
            front = cam.c + (((X[0] - cam.c) @ n) / facing)[:, None] * rays  # the line's points on the front face
            if np.any(cam.depth(front) <= 0):
                out[(e, i)] = 0.0
                continue
            back = cam.project(front - thickness_m * n)
            lead = s * float(np.mean(back @ l[:2] + l[2]))
            # never more than the thickness itself seen square on (a bad triangulation on the way in)
            most = thickness_m * cam.K[0, 0] / float(np.min(cam.depth(front)))
            out[(e, i)] = s * min(lead, most) if lead > 0 else 0.0
    return out
