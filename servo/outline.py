"""A plate's outline (the floppy disk): which of its two faces' edges each camera sees.

A plate of thickness t seen from beyond one of its sides shows that side as a sliver, and its outline
there is the back face's edge, not the front's. At the floppy's slot mouth the right camera sees the
disk's side nearer the slot's right end that way, and the left camera the other side: the tracked
edges lay on the back face's edges in those images (within 0.03 px) and on the front face's in the
others, 0.15-0.3 px apart. The servo, putting those outlines on L and M, left the disk 0.3-0.8 mm off
the insertion axis towards the cameras on most seeds and turned it 0.7-0.9 degrees about it.

In each image the outline is whichever face's edge lies farther out, and the servo is given the front
face's edge: the measured line moved in by the back edge's lead over it. The lead is a fraction of a
pixel, and it is found in each camera from that camera's own image of the plate (``Face``): the face's
normal from its vanishing line (two pairs of its edges parallel on the plate), its distance from two of
its points a known width apart, and only the camera's intrinsics. The thickness and the width are the
disk's, known like its size. The face's plane triangulated with the believed rig was the first way, and
its normal came out up to 20 degrees off (bench seed 9; the vanishing line's, 3-4): the leads were
then 3 times the true one or none, and turned the disk 0.23 degrees about L.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from servo.tasks import Measurement, Rig

GRAZING = 0.1  # |cos| between a ray and the face's normal under which the face is seen edge on
ALONG_PX = 30.0  # the two points of each image line taken to the face, either side of the plate's middle


@dataclass(frozen=True)
class Face:
    """What the servo knows of a plate's face, in the operation's feature names: two pairs of its edges
    that are parallel on the plate (their image meets span its vanishing line), and two of its points
    ``width_m`` apart (its distance from the camera)."""

    parallel: tuple[tuple[str, str], tuple[str, str]]
    across: tuple[str, str]
    width_m: float

    @classmethod
    def from_extra(cls, face: dict) -> Face:
        """From an operation's ``extra["face"]``: {"parallel": [[a, b], [c, d]], "across": [p, q],
        "across_mm": w}."""
        (a, b), (c, d) = face["parallel"]
        p, q = face["across"]
        return cls(((a, b), (c, d)), (p, q), float(face["across_mm"]) / 1000)

    def names(self) -> tuple[set[str], set[str]]:
        """The lines and the points it is measured on."""
        return {*self.parallel[0], *self.parallel[1]}, set(self.across)


def outline_shifts(
    rig: Rig, m: Measurement, edges: Sequence[str], corners: Sequence[str], thickness_m: float, face: Face
) -> dict[tuple[str, int], float]:
    """For each outline edge and camera (index), what to add to the measured line's c so that it runs
    along the front face's edge: 0 where that edge is the outline already. ``corners`` are points of
    the front face, whose mean tells the plate's side of each line; with a line or a point of ``face``
    unmeasured, or a degenerate face, nothing moves."""
    lines, points = face.names()
    if not lines <= set(m.lines) or not points <= set(m.points):
        return {}
    seen = [name for name in corners if name in m.points]
    if not seen:
        return {}
    out: dict[tuple[str, int], float] = {}
    for i, cam in enumerate(rig.cams):
        img_lines = {k: np.asarray(v[i], float) for k, v in m.lines.items()}
        centre = np.mean([np.asarray(m.points[name][i], float)[:2] for name in seen], axis=0)
        across = [np.asarray(m.points[name][i], float)[:2] for name in face.across]
        leads = _leads(cam.K, img_lines, face, across, [e for e in edges if e in m.lines], centre, thickness_m)
        out.update({(e, i): v for e, v in leads.items()})
    return out


def _leads(
    K: np.ndarray,
    lines: dict[str, np.ndarray],
    face: Face,
    across: list[np.ndarray],
    edges: Sequence[str],
    centre: np.ndarray,
    thickness_m: float,
) -> dict[str, float]:
    """One camera's shifts, in its own frame: the face's plane n . X = -d from the image alone."""
    (a, b), (c, d) = face.parallel
    vanishing = np.cross(np.cross(lines[a], lines[b]), np.cross(lines[c], lines[d]))
    n = K.T @ vanishing  # the plane's normal: K^T of its vanishing line (Hartley & Zisserman 8.6)
    if np.linalg.norm(n) < 1e-12:
        return {}
    n /= np.linalg.norm(n)
    Kinv = np.linalg.inv(K)

    def ray(p: np.ndarray) -> np.ndarray:
        return Kinv @ np.array([p[0], p[1], 1.0])

    def edge_on(p: np.ndarray) -> bool:  # the face seen edge on there: its edges say nothing of its thickness
        r = ray(p)
        return abs(n @ r) < GRAZING * np.linalg.norm(r)

    if n @ ray(centre) > 0:
        n = -n  # the front face looks at the camera
    if any(edge_on(p) for p in (*across, centre)):
        return {}

    def on_face(p: np.ndarray) -> np.ndarray:  # on the plane n . X = -1, scaled below
        r = ray(p)
        return -r / (n @ r)

    span = float(np.linalg.norm(on_face(across[0]) - on_face(across[1])))
    if span < 1e-12:
        return {}
    scale = face.width_m / span
    out = {}
    for e in edges:
        l = lines[e] / np.hypot(lines[e][0], lines[e][1])
        s = -1.0 if l[:2] @ centre + l[2] > 0 else 1.0  # s * (l . p) > 0 outside the plate
        foot = centre - (l[:2] @ centre + l[2]) * l[:2]
        along = np.array([-l[1], l[0]])
        ends = (foot - ALONG_PX * along, foot + ALONG_PX * along)
        if any(edge_on(p) for p in ends):
            out[e] = 0.0
            continue
        front = [scale * on_face(p) for p in ends]  # the line's points on the front face
        back = [K @ (X - thickness_m * n) for X in front]
        lead = s * float(np.mean([l[:2] @ (h[:2] / h[2]) + l[2] for h in back]))
        # never more than the thickness itself seen square on (a bad face on the way in)
        most = thickness_m * K[0, 0] / min(X[2] for X in front)
        out[e] = s * min(lead, most) if lead > 0 else 0.0
    return out
