"""Task encodings (paper section 2.1.1): errors in pixels and their Jacobians in the manipulator's twist.

A task is a set of image-level constraints between features on the manipulator (which move with its
twist) and features in the scene (which do not); which of a constraint's features is which is the
task's role assignment, and either side may hold the points or the lines. Measurements are what the
trackers report, per camera of the rig: image points by name and image lines by name. The Jacobian
needs the robot points' 3-D positions, which come from triangulation with the believed calibration:
calibration shapes the Jacobian, never the goal, so where the error is zero the task holds whatever
the calibration.

The twist is (v, omega) in world axes, v the velocity of ``origin`` (the tool point).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from servo.camera import PinholeCamera
from servo.geometry import E_matrix, dg_dP, line_conditioning, point_velocity_map, triangulate, triangulate_line

MIN_POINT_SEPARATION_PX = 5.0
MIN_PLANE_SINE = np.sin(np.radians(3.0))
# Satisfiability is judged on geometry triangulated with the believed calibration, whose relative
# distances are off by about the focal error (10 %) and a few millimetres: a margin past both.
SATISFY_SLACK_FRACTION = 0.25
SATISFY_SLACK_M = 0.01
PARALLEL_SINE = np.sin(np.radians(3.0))
# below this angle between a line's two back-projected planes its believed triangulation is not worth
# judging by: the floppy's slot line, 25 degrees off the baseline, is seen at 10-12 and came out 360 mm
# off on one seed's calibration
SATISFY_MIN_CONDITIONING = np.sin(np.radians(15.0))


def _line_distance(p1: np.ndarray, d1: np.ndarray, p2: np.ndarray, d2: np.ndarray) -> tuple[float, float]:
    """Distance between two 3-D lines and the sine of the angle between them."""
    d1, d2 = d1 / np.linalg.norm(d1), d2 / np.linalg.norm(d2)
    n = np.cross(d1, d2)
    sine = float(np.linalg.norm(n))
    w = p2 - p1
    if sine < 1e-9:
        return float(np.linalg.norm(w - (w @ d1) * d1)), sine
    return float(abs(w @ n) / sine), sine


def _point_line_distance(X: np.ndarray, p: np.ndarray, d: np.ndarray) -> float:
    d = d / np.linalg.norm(d)
    w = X - p
    return float(np.linalg.norm(w - (w @ d) * d))


@dataclass
class Measurement:
    """What the trackers see in the rig's two images: points (u, v) and lines (a, b, c) by name."""

    points: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    lines: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    # lines constructed through two of the points (the floppy's M through its stand-off points)
    through: dict[str, tuple[str, str]] = field(default_factory=dict)
    cache: dict = field(default_factory=dict, repr=False)  # triangulations, per rig


@dataclass(frozen=True)
class Rig:
    cams: tuple[PinholeCamera, PinholeCamera]  # believed cameras, at the current encoders
    names: tuple[str, str] = ("left", "right")
    # Carried by the manipulator (the palm pair): then the hand's features stand still in the
    # images and the scene's move, with the opposite of the hand's twist.
    on_hand: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "_P", (self.cams[0].projection_matrix, self.cams[1].projection_matrix))

    def motion(self, hand: bool) -> float:
        """How a feature moves in the images per unit of the hand's twist: +1, 0 or -1 times the
        velocity map of the point (the hand's features, or the scene's, relative to the cameras)."""
        if hand:
            return 0.0 if self.on_hand else 1.0
        return -1.0 if self.on_hand else 0.0

    def line_points(self, m: Measurement, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Two world points of the line seen as ``name`` (triangulated: their images are the line)."""
        key = (name, id(self), "line")
        if key not in m.cache:
            X, d = triangulate_line(*self.cams, *m.lines[name])
            m.cache[key] = (X, X + 0.05 * d)
        return m.cache[key]

    def built_line_points(self, m: Measurement, name: str) -> tuple[np.ndarray, np.ndarray]:
        """``line_points``, except that a line constructed through two points is those points
        (``Measurement.through``): the intersection of its back-projected planes, 10-12 degrees apart
        for the floppy's M, ran 4 to 52 cm from the points it was drawn through with the default
        calibration errors, and the first cycle's check found M 123 mm from L on one bench seed."""
        ends = m.through.get(name)
        if ends is not None and all(n in m.points for n in ends):
            return self.point(m, ends[0]), self.point(m, ends[1])
        return self.line_points(m, name)

    def point(self, m: Measurement, name: str) -> np.ndarray:
        """The point's 3-D estimate, triangulated once per measurement and rig."""
        key = (name, id(self))
        if key not in m.cache:
            p1, p2 = m.points[name]
            m.cache[key] = triangulate(self.cams[0], self.cams[1], p1, p2, self._P)
        return m.cache[key]


class Task(ABC):
    """Base of every encoding: ``error`` (pixels), ``jacobian`` (rows x 6) and a well-posedness check."""

    dof: int = 0
    invariant: bool = True  # projectively invariant: verifiable exactly by a weakly calibrated rig

    @abstractmethod
    def error(self, m: Measurement, rig: Rig | None = None) -> np.ndarray: ...

    @abstractmethod
    def jacobian(self, m: Measurement, rig: Rig, origin: np.ndarray) -> np.ndarray: ...

    def check(self, m: Measurement, rig: Rig) -> str | None:
        """A sentence saying why the task is ill posed with these features, or None."""
        return None

    def describe(self) -> str:
        return type(self).__name__


@dataclass
class PointToPoint(Task):
    """Positioning (3 DOF): bring the manipulator's point onto the goal point, E (g(P) - g(Q)) = 0."""

    robot: str
    goal: str
    dof: int = 3

    def error(self, m: Measurement, rig: Rig | None = None) -> np.ndarray:
        p, q = m.points[self.robot], m.points[self.goal]
        e4 = np.concatenate([p[0] - q[0], p[1] - q[1]])
        if rig is None:
            return e4
        return E_matrix(*rig.cams, rig.point(m, self.robot)) @ e4

    def jacobian(self, m: Measurement, rig: Rig, origin: np.ndarray) -> np.ndarray:
        P = rig.point(m, self.robot)
        J = np.zeros((3, 6))
        # e = E (g(P) - g(Q)): the hand's P moves with a fixed rig, the scene's Q with a carried one
        for name, sign in ((self.robot, rig.motion(True)), (self.goal, -rig.motion(False))):
            if sign:
                X = rig.point(m, name)
                J4 = np.vstack([dg_dP(rig.cams[0], X), dg_dP(rig.cams[1], X)])
                J += sign * (E_matrix(*rig.cams, P) @ J4 @ point_velocity_map(X, origin))
        return J

    def check(self, m: Measurement, rig: Rig) -> str | None:
        for name in (self.robot, self.goal):
            if name not in m.points:
                return f"{name} is not seen in both images"
        P = rig.point(m, self.robot)
        if any(c.depth(P[None])[0] <= 0 for c in rig.cams):
            return f"{self.robot} triangulates behind a camera: the two picks are not the same point"
        s = np.linalg.svd(np.vstack([dg_dP(c, P) for c in rig.cams]), compute_uv=False)
        if s[2] < 1e-3 * s[0]:
            return f"{self.robot}'s depth is unobservable from this rig (it lies near the baseline)"
        return None

    def describe(self) -> str:
        return f"{self.robot} onto {self.goal}"


@dataclass
class PointOnLine(Task):
    """A point on a line: l_i . g_i(P) = 0 in each camera (2 constraints), l with unit (a, b) so the
    error is the point's distance from the line in pixels.

    The paper's roles: the point is the manipulator's, the line the scene's. With ``through`` the
    roles are swapped: the line is the manipulator's, the image line through two of its points,
    and the point is the scene's; the error is the same, the Jacobian is the line's motion.
    """

    point: str
    line: str
    through: tuple[str, str] | None = None  # the manipulator's two points the line runs through
    dof: int = 2

    def error(self, m: Measurement, rig: Rig | None = None) -> np.ndarray:
        p, l = m.points[self.point], m.lines[self.line]
        return np.array([l[i][:2] @ p[i] + l[i][2] for i in range(2)])

    def jacobian(self, m: Measurement, rig: Rig, origin: np.ndarray) -> np.ndarray:
        # Which of the two moves in the images: the hand's one with a fixed rig, the scene's one
        # with a rig on the hand (then opposite to the hand's twist). Both terms are kept general.
        point_hand = self.through is None
        J = np.zeros((2, 6))
        sign = rig.motion(point_hand)
        if sign:
            P = rig.point(m, self.point)
            G = point_velocity_map(P, origin)
            l = m.lines[self.line]
            J += sign * np.array([l[0][:2] @ dg_dP(rig.cams[0], P), l[1][:2] @ dg_dP(rig.cams[1], P)]) @ G
        sign = rig.motion(not point_hand)
        if sign:
            if self.through is not None:
                A, B = (rig.point(m, n) for n in self.through)
            else:
                A, B = rig.line_points(m, self.line)
            J += sign * self._line_jacobian(m, rig, A, B, origin)
        return J

    def _line_jacobian(self, m: Measurement, rig: Rig, A: np.ndarray, B: np.ndarray, origin: np.ndarray) -> np.ndarray:
        """d/dtwist of e = (l . q) / |l_ab| with l = a x b, a and b the images of world points A and
        B of the line moving with the twist, q the point's image."""
        GA, GB = point_velocity_map(A, origin), point_velocity_map(B, origin)
        rows = []
        for i, cam in enumerate(rig.cams):
            a, b = (np.array([*cam.project(X[None])[0], 1.0]) for X in (A, B))
            q = np.array([*m.points[self.point][i], 1.0])
            da = np.vstack([dg_dP(cam, A) @ GA, np.zeros(6)])
            db = np.vstack([dg_dP(cam, B) @ GB, np.zeros(6)])
            l = np.cross(a, b)
            dl = np.cross(da.T, b).T + np.cross(a, db.T).T  # d(a x b) = da x b + a x db
            n = np.hypot(l[0], l[1])
            row = q @ dl / n - (l @ q) * (l[:2] @ dl[:2]) / n**3
            # the measured line may run the other way round (its sign is the error's sign)
            rows.append(row if l @ m.lines[self.line][i] >= 0 else -row)
        return np.array(rows)

    def check(self, m: Measurement, rig: Rig) -> str | None:
        if self.point not in m.points:
            return f"{self.point} is not seen in both images"
        if self.line not in m.lines:
            return f"{self.line} is not seen in both images"
        l1, l2 = m.lines[self.line]
        if line_conditioning(*rig.cams, l1, l2) < MIN_PLANE_SINE:
            return f"{self.line} is parallel to the camera baseline: depth along it is unobservable - pick another edge"
        return None

    def describe(self) -> str:
        return f"{self.point} on {self.line}"


@dataclass
class Stack(Task):
    """Several encodings servoed together; its DOF is the rank of the stacked Jacobian."""

    tasks: list[Task]
    name: str = "stack"

    @property
    def dof(self) -> int:  # type: ignore[override]
        return sum(t.dof for t in self.tasks)

    @property
    def invariant(self) -> bool:  # type: ignore[override]
        return all(t.invariant for t in self.tasks)

    def error(self, m: Measurement, rig: Rig | None = None) -> np.ndarray:
        return np.concatenate([t.error(m, rig) for t in self.tasks])

    def jacobian(self, m: Measurement, rig: Rig, origin: np.ndarray) -> np.ndarray:
        return np.vstack([t.jacobian(m, rig, origin) for t in self.tasks])

    def check(self, m: Measurement, rig: Rig) -> str | None:
        for t in self.tasks:
            why = t.check(m, rig)
            if why:
                return why
        # two points on one line must be distinct in both images, or the line through them is undefined
        on_line: dict[str, list[str]] = {}
        for t in self.tasks:
            if isinstance(t, PointOnLine):
                on_line.setdefault(t.line, []).append(t.point)
        for line, pts in on_line.items():
            for a in range(len(pts)):
                for b in range(a + 1, len(pts)):
                    for i, cam in enumerate(rig.names):
                        d = np.linalg.norm(m.points[pts[a]][i] - m.points[pts[b]][i])
                        if d < MIN_POINT_SEPARATION_PX:
                            return (
                                f"{pts[a]} and {pts[b]} coincide in the {cam} image ({d:.1f} px apart): "
                                f"the line through them is undefined, so their alignment with {line} is too"
                            )
        return self._unsatisfiable(m, rig, on_line)

    def _unsatisfiable(self, m: Measurement, rig: Rig, on_line: dict[str, list[str]]) -> str | None:
        """Eq. (4) asks P and R onto L and S onto M. With P, R on L the hand may still turn about L
        and slide along it, so S sweeps the cylinder about L of radius r = d(S, PR): M must reach it
        (d(L, M) <= r when they are skew, = r when parallel), or no pose satisfies the task and the
        servo would only push the hand away (M the same line as L is the plain case). Judged on the
        triangulated geometry, with a margin for the believed calibration. The same holds with the
        roles swapped: then L and M are the hand's lines and P, R, S the scene's points."""
        two = [l for l, p in on_line.items() if len(p) == 2]
        one = [l for l, p in on_line.items() if len(p) == 1]
        if len(two) != 1 or len(one) != 1:
            return None
        L, M = two[0], one[0]
        (P, R), (S,) = on_line[L], on_line[M]
        through = {t.line: t.through for t in self.tasks if isinstance(t, PointOnLine)}

        def world_line(name: str) -> tuple[np.ndarray, np.ndarray]:
            if through.get(name) is not None:
                A, B = (rig.point(m, n) for n in through[name])
            else:
                A, B = rig.built_line_points(m, name)
            return A, B - A

        # a line seen from nearly within its own back-projected plane triangulates poorly (a short
        # baseline, the palm pair's 6 cm): the conditioning check judges such a task, not this one
        for name in (L, M):
            if through.get(name) is None and line_conditioning(*rig.cams, *m.lines[name]) < SATISFY_MIN_CONDITIONING:
                return None

        XP, XR, XS = (rig.point(m, n) for n in (P, R, S))
        r = _point_line_distance(XS, XP, XR - XP)
        d, sine = _line_distance(*world_line(L), *world_line(M))
        slack = SATISFY_SLACK_FRACTION * r + SATISFY_SLACK_M
        if sine < PARALLEL_SINE and abs(d - r) > slack:
            same = " (the same line)" if d < SATISFY_SLACK_M else ""
            return (
                f"no pose satisfies this task: {M} runs parallel to {L}{same} {1000 * d:.0f} mm from it, "
                f"while {S} stands {1000 * r:.0f} mm from the line through {P} and {R}; "
                f"with {P} and {R} on {L}, {S} can only reach lines {1000 * r:.0f} mm from {L} - pick another {M}"
            )
        if sine >= PARALLEL_SINE and d > r + slack:
            return (
                f"no pose satisfies this task: {M} passes {1000 * d:.0f} mm from {L}, farther than {S} can reach "
                f"({1000 * r:.0f} mm from the line through {P} and {R}) - pick another {M}"
            )
        return None

    def describe(self) -> str:
        return ", ".join(t.describe() for t in self.tasks)


def regulator_6dof(
    P: str, R: str, S: str, L: str, M: str, hand_lines: dict[str, tuple[str, str]] | None = None
) -> Stack:
    """Eq. (4): P and R on L, S on M: all six degrees of freedom. ``hand_lines`` swaps the roles:
    the lines named in it are the manipulator's, through the two points given for each."""
    through = hand_lines or {}
    return Stack(
        [PointOnLine(P, L, through.get(L)), PointOnLine(R, L, through.get(L)), PointOnLine(S, M, through.get(M))],
        name="6-DOF regulator",
    )


def alignment_4dof(P: str, R: str, L: str, hand_lines: dict[str, tuple[str, str]] | None = None) -> Stack:
    """P and R on L: four DOF; rotation about L and translation along it are left to the operator."""
    through = (hand_lines or {}).get(L)
    return Stack([PointOnLine(P, L, through), PointOnLine(R, L, through)], name="4-DOF alignment")
