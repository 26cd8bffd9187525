"""What the page draws over each camera image, as pixel segments and labels (the screens draw them).

- ``model``: the registered objects' edges and the targets' squares, projected with the believed
  calibration at the encoders the image was taken at: where the ground believes things are, so the
  operator sees at a glance whether the calibration holds (paper 3.3).
- ``phantom``: the hand as the local model predicts it *now* (its tool plate and fingertips), over the
  delayed image: the motion still in flight, and whether the prediction agrees with what came down.
- ``picks``: the session's features with their names; lines drawn across the image; a vanishing point
  off the image as an arrow at the border, towards it.
- ``proposal``: the epipolar line of a pick awaiting its match, and the numbered candidates.
- ``alternatives``: what else fitted the last click, numbered as the session offers them ("alt 1" ...).
"""

from __future__ import annotations

import numpy as np

from app.page.screens import SIZE
from app.session import Session
from servo.calibration import Calibration
from sim.catalogue import Catalogue
from tracking.network import finite

MODEL_RGB = (255, 60, 255)
PHANTOM_RGB = (60, 220, 255)
PICK_RGB = (255, 230, 0)
LINE_RGB = (120, 255, 120)
EPIPOLAR_RGB = (255, 140, 0)
RUN_RGB = (255, 80, 80)
ALTERNATIVE_RGB = (90, 170, 255)
CROSS_PX = 7.0

Segment = tuple[np.ndarray, np.ndarray, tuple]
Label = tuple[np.ndarray, str]


class _Poses:
    """Body poses at one set of encoders, each computed once (one drawing asks for each body many times)."""

    def __init__(self, model, joints: dict) -> None:
        self.model, self.joints = model, joints
        self._pose: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self._hand: dict[str, bool] = {}

    def __call__(self, body: str) -> tuple[np.ndarray, np.ndarray]:
        if body not in self._pose:
            self._pose[body] = self.model.body_pose_at(body, self.joints)
        return self._pose[body]

    def on_hand(self, body: str) -> bool:
        if body not in self._hand:
            self._hand[body] = self.model.moves_with_hand(body)
        return self._hand[body]


def _cross(uv: np.ndarray, rgb: tuple, r: float = CROSS_PX) -> list[Segment]:
    return [(uv - [r, 0], uv + [r, 0], rgb), (uv - [0, r], uv + [0, r], rgb)]


def clip_line(l: np.ndarray, size: tuple[int, int] = SIZE) -> tuple[np.ndarray, np.ndarray] | None:
    """The part of the image line l (a u + b v + c = 0) inside the image, as two end points."""
    w, h = size
    a, b, c = l
    pts = []
    for u in (-0.5, w - 0.5):
        if abs(b) > 1e-12:
            v = -(a * u + c) / b
            if -0.5 <= v <= h - 0.5:
                pts.append((u, v))
    for v in (-0.5, h - 0.5):
        if abs(a) > 1e-12:
            u = -(b * v + c) / a
            if -0.5 <= u <= w - 0.5:
                pts.append((u, v))
    if len(pts) < 2:
        return None
    return np.array(pts[0]), np.array(pts[1])


def model_wireframe(catalogue: Catalogue, model, believed: Calibration, camera: str, joints: dict) -> list[Segment]:
    cam = believed.camera(camera, joints)
    out: list[Segment] = []
    poses = _Poses(model, joints)
    for f in catalogue:
        if f.kind not in ("edge", "target"):
            continue
        p, R = poses(f.body)
        if f.kind == "edge":
            pts = f.points @ R.T + p
        else:
            h = f.size / 2
            n = f.normal
            a = np.cross(n, [0.0, 0.0, 1.0] if abs(n[2]) < 0.9 else [1.0, 0.0, 0.0])
            a /= np.linalg.norm(a)
            b = np.cross(n, a)
            sq = np.array([f.points[0] + h * (sa * a + sb * b) for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
            pts = sq @ R.T + p
        if np.any(cam.depth(pts) <= 0):
            continue
        uv = cam.project(pts)
        loop = [(0, 1)] if len(uv) == 2 else [(0, 1), (1, 2), (2, 3), (3, 0)]
        out += [(uv[i], uv[j], MODEL_RGB) for i, j in loop]
    return out


def phantom(
    catalogue: Catalogue, model, believed: Calibration, camera: str, joints_now: dict, joints_then: dict
) -> list[Segment]:
    """The hand's targets and fingertips where the model predicts them now, seen by the camera as it was."""
    cam = believed.camera(camera, joints_then)
    out: list[Segment] = []
    poses = _Poses(model, joints_now)
    for f in catalogue:
        if f.kind not in ("target", "point", "edge") or not poses.on_hand(f.body):
            continue
        p, R = poses(f.body)
        pts = f.points @ R.T + p
        if np.any(cam.depth(pts) <= 0):
            continue
        uv = cam.project(pts)
        if f.kind == "edge":
            out.append((uv[0], uv[1], PHANTOM_RGB))
        else:
            out += _cross(uv[0], PHANTOM_RGB, 5.0)
    return out


def picks(s: Session, camera: str) -> tuple[list[Segment], list[Label]]:
    segs: list[Segment] = []
    labels: list[Label] = []
    w, h = SIZE
    for f in list(s.features.values()):
        v = f.values.get(camera)
        if v is None:
            continue
        role = next((r for r, n in s.roles.items() if n == f.name), None)
        text = f.name if role is None or role == f.name else f"{role} = {f.name}"
        if f.kind == "line":
            ends = clip_line(v.h)
            if ends is not None:
                segs.append((*ends, LINE_RGB))
                labels.append((ends[0] + 0.15 * (ends[1] - ends[0]), text))
            continue
        uv = finite(v.h)
        if uv is None:
            continue
        if -0.5 <= uv[0] <= w - 0.5 and -0.5 <= uv[1] <= h - 0.5:
            segs += _cross(uv, PICK_RGB)
            labels.append((uv + [8.0, -8.0], text))
        else:  # off the image (a vanishing point): an arrow at the border, pointing to it
            centre = np.array([w / 2, h / 2])
            d = (uv - centre) / np.linalg.norm(uv - centre)
            t = min((w / 2 - 10) / max(abs(d[0]), 1e-9), (h / 2 - 10) / max(abs(d[1]), 1e-9))
            tip = centre + t * d
            back = tip - 25 * d
            side = np.array([-d[1], d[0]]) * 8
            segs += [(back, tip, PICK_RGB), (tip, tip - 10 * d + side, PICK_RGB), (tip, tip - 10 * d - side, PICK_RGB)]
            labels.append((back - 12 * d, f"{text} (off the image)"))
    return segs, labels


def proposal(s: Session, camera: str) -> tuple[list[Segment], list[Label]]:
    """In the camera of a pick awaiting its match, the pick; in the other, its epipolar line and candidates."""
    first = s.pending_pick
    if first is not None and first.camera == camera:
        return _cross(first.uv, EPIPOLAR_RGB), [(first.uv + [8.0, -8.0], "awaiting its match")]
    p = s.pending
    if p is None or p.camera != camera:
        return [], []
    segs: list[Segment] = []
    ends = clip_line(p.line)
    if ends is not None:
        segs.append((*ends, EPIPOLAR_RGB))
    labels = []
    for n, c in enumerate(p.candidates, 1):
        segs += _cross(c.uv, EPIPOLAR_RGB, 5.0)
        labels.append((c.uv + [6.0, 6.0], str(n)))
    return segs, labels


def alternatives(s: Session, camera: str) -> tuple[list[Segment], list[Label]]:
    """The features the last pick fitted besides (or instead of) the one taken, numbered as the session
    offers them: each edge drawn along its line where it was found, each corner with its two arms."""
    if s.alternatives_camera != camera:
        return [], []
    segs: list[Segment] = []
    labels: list[Label] = []
    for n, a in enumerate(s.alternatives, 1):
        c = a.snapped
        if c.line is None:
            segs += _cross(c.uv, ALTERNATIVE_RGB, 5.0)
            # a corner offered as a pair of its vertex's arms: the two arms drawn, so the pairs differ
            for deg in (c.arms or ())[:2]:
                d = np.array([np.cos(np.radians(deg)), np.sin(np.radians(deg))])
                segs.append((c.uv + 3.0 * d, c.uv + 16.0 * d, ALTERNATIVE_RGB))
            labels.append((c.uv + [8.0, 8.0], f"alt {n}"))
            continue
        d = np.array([-c.line[1], c.line[0]])
        segs.append((c.uv - 18.0 * d, c.uv + 18.0 * d, ALTERNATIVE_RGB))
        # parallel edges a few pixels apart: their numbers at alternate ends, clear of each other
        end = (1.0 if n % 2 else -1.0) * (24.0 + 6.0 * (n // 2)) * d
        labels.append((c.uv + end, f"alt {n}"))
    return segs, labels


def running(
    tracked: dict[str, list], roles: dict[str, str], kind: str, camera_index: int
) -> tuple[list[Segment], list[Label]]:
    """During a run, from telemetry: the tracked points, and for a positioning the image error vector
    from the hand's P to the goal Q."""
    segs: list[Segment] = []
    labels: list[Label] = []
    pts = {n: np.asarray(v[camera_index], float) for n, v in tracked.items() if len(v) > camera_index}
    for n, uv in pts.items():
        segs += _cross(uv, RUN_RGB, 4.0)
        labels.append((uv + [6.0, 6.0], n))
    p, q = pts.get(roles.get("P", "")), pts.get(roles.get("Q", ""))
    if kind == "positioning" and p is not None and q is not None and np.linalg.norm(q - p) > 1.0:
        d = (q - p) / np.linalg.norm(q - p)
        side = np.array([-d[1], d[0]]) * 5
        segs += [(p, q, RUN_RGB), (q, q - 9 * d + side, RUN_RGB), (q, q - 9 * d - side, RUN_RGB)]
    return segs, labels
