"""The ORU grasp (paper 3.3.1, fig. 5): one palm camera, shared control, the fingertip rangefinders,
touchdown on the wrist's force sensor, then the gripper closes on the handle and lifts the ORU.

The manipulator's setpoints are the fingertips' horizon H (the left fingertip's front edge) and the
gap's edge P2 where it meets the left finger's inner edge F. The palm camera rides with the fingers, so
they stand still in its image: they are measured once, on the operation's first image, from the edges
the operator clicked (the believed hand-eye calibration puts them 70-210 px away at the default errors,
too far to seed anything). The goal is the marking l1 (its edge, the role L) and the point P1 where it
meets l2's edge (the role Q). The markings lie where the fingertips land on a centred grasp, so at
touchdown, fingertips and markings in one plane, image coincidence is coincidence in space: the grasp
is as good as the images, whatever the calibration.

Vision holds three directions of the palm: translation across its approach axis and rotation about
it. Its error is three pixel distances: l1 from H at two points either side of P2, and P1 from P2
along H. The other three are never asked of it (the paper's warning: the horizon is parallel to the
cameras' baseline, so no depth comes from it): the approach speed is the operator's, and so is the
attitude until the four rangefinders see the surface, when they take it over and turn the palm square
to it. Each cycle the vision twist cancels what the operator's part does to the image error, so the
operator's input never pulls the features off their goal (the partitioned form of the null-space
law: the operator's three directions are given, vision solves for its own three).

Phases, each ending in a sentence when it fails: approach -> attitude (rangefinders) -> touchdown
(the axial force) -> relieve and close -> lift -> held (the wrist carries the ORU's weight).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from servo.control import saturate
from servo.site import TWIST_FRAME, Frame, Site
from tracking.edges import EdgeGeometry, EdgeSegment, track_edges
from tracking.window import to_grey

if TYPE_CHECKING:  # the spec imports this module's plan
    from servo.operation import OperationSpec

GRASP = "grasp"
RANGEFINDERS = ("rf_l_front", "rf_l_back", "rf_r_front", "rf_r_back")
# every edge of the grasp (the fingers', the markings'): the markings are 10 mm stripes, 17-40 px wide
# from the start to touchdown, so +-4 px across
GRASP_EDGE = EdgeGeometry(length=20, search=4, mask=5)


def edge_problem(image: np.ndarray, uv: np.ndarray, angle_deg: float, name: str = "edge") -> str:
    """Why the grasp's own window cannot take the edge at (uv, angle) in ``image`` ("" when it can): the
    session asks before dispatch what the remote would answer on its first image."""
    v = EdgeSegment(GRASP_EDGE, name=name).initialise(to_grey(image), np.asarray(uv, float), np.radians(angle_deg))
    return "" if v else v.reason


LEVER_PX = 30.0  # l1's distance from H is read this far either side of P2 along H
GAIN = 2.0  # 1/s on the image error
ATTITUDE_GAIN = 2.0  # 1/s on the palm's angle from the surface's normal
STEP_PX = 1.5  # the most image motion a cycle of vision may ask: under half the edges' search
MAX_LINEAR = 0.03  # m/s
MAX_ANGULAR = 0.3  # rad/s
NEAR_M = 0.003  # every fingertip this close to the surface at touchdown
RANGE_MAX_M = 0.5  # the rangefinders see nothing further


@dataclass(frozen=True)
class GraspPlan:
    """What the spec asks of a grasp (its ``extra``), in metres, m/s and newtons."""

    approach_m_s: float = 0.0  # the approach speed when no operator input is held (a script's)
    take_over_m: float = 0.06  # the rangefinders take attitude when the nearest sees this close
    touchdown_n: float = 3.0  # the axial force that says the fingertips are down
    force_limit_n: float = 12.0
    close_to_m: float = -0.02  # the gripper's target opening: 20 mm past closed, so it squeezes about 9 N
    close_s: float = 1.5
    lift_m: float = 0.05
    lift_m_s: float = 0.015
    held_n: float = 1.0  # the least weight the wrist must carry after the lift to call it held

    KEYS = (
        "approach_mm_s",
        "take_over_mm",
        "touchdown_n",
        "force_limit_n",
        "close_s",
        "lift_mm",
        "lift_mm_s",
        "held_n",
    )

    @classmethod
    def from_extra(cls, extra: Mapping[str, Any]) -> GraspPlan | str:
        unknown = set(extra) - set(cls.KEYS)
        if unknown:
            return f"unknown grasp settings: {', '.join(sorted(unknown))}; known: {', '.join(cls.KEYS)}"
        try:
            d = cls()
            plan = cls(
                float(extra.get("approach_mm_s", 1000 * d.approach_m_s)) / 1000,
                float(extra.get("take_over_mm", 1000 * d.take_over_m)) / 1000,
                float(extra.get("touchdown_n", d.touchdown_n)),
                float(extra.get("force_limit_n", d.force_limit_n)),
                d.close_to_m,
                float(extra.get("close_s", d.close_s)),
                float(extra.get("lift_mm", 1000 * d.lift_m)) / 1000,
                float(extra.get("lift_mm_s", 1000 * d.lift_m_s)) / 1000,
                float(extra.get("held_n", d.held_n)),
            )
        except (TypeError, ValueError):
            return "the grasp settings must be numbers"
        if not 0.0 <= plan.approach_m_s <= 0.03:
            return f"approach_mm_s must be 0 to 30 mm/s, not {1000 * plan.approach_m_s:g}"
        if not 0.02 <= plan.take_over_m <= 0.2:
            return f"take_over_mm must be 20 to 200 mm, not {1000 * plan.take_over_m:g}"
        if not 0.5 <= plan.touchdown_n < plan.force_limit_n <= 40.0:
            return "the touchdown force must be at least 0.5 N and under the force limit, which is at most 40 N"
        if not 0.0 <= plan.lift_m <= 0.1 or not 0.002 <= plan.lift_m_s <= 0.03:
            return "a lift is 0 to 100 mm at 2 to 30 mm/s"
        if not 0.2 <= plan.close_s <= 5.0:
            return f"close_s must be 0.2 to 5 s, not {plan.close_s:g}"
        return plan


def grasp_spec(clicks: Mapping[str, tuple[float, float, float]], camera: str = "palm_left", **extra) -> OperationSpec:
    """The grasp from four edges clicked in ``camera`` (u, v, angle in degrees): the horizon h and the
    finger's inner edge f give P2, l1's and l2's edges give P1; ``extra`` is the plan's settings."""
    from servo.operation import EdgeLine, Meet, OperationSpec  # the spec module imports this one's plan

    feats = tuple(EdgeLine(n, ((camera, *map(float, clicks[n])),)) for n in ("h", "f", "l1", "l2"))
    feats += (Meet("P2", "h", "f"), Meet("P1", "l1", "l2"))
    return OperationSpec(
        "grasp",
        feats,
        {"H": "h", "P": "P2", "L": "l1", "Q": "P1"},
        rig=(camera, "palm_right" if camera == "palm_left" else "palm_left"),
        timeout_s=60.0,
        extra=dict(extra),
    )


def point_rows(R: np.ndarray, c: np.ndarray, K: np.ndarray, X: np.ndarray, p: np.ndarray) -> np.ndarray:
    """d(u, v)/d(v, omega): how a scene point X moves in the image of a camera (rotation R, centre c,
    intrinsics K) carried by a frame at p, for that frame's twist in world axes (2 x 6).

    In the camera, X_c = R^T (X - c) moves at -R^T (v + omega x (X - p)); the pixel is f X_c / Z_c.
    """
    Xc = R.T @ (X - c)
    x, y, z = Xc
    D = np.array([[K[0, 0] / z, 0.0, -K[0, 0] * x / z**2], [0.0, K[1, 1] / z, -K[1, 1] * y / z**2]])
    r = X - p
    return D @ np.hstack([-R.T, R.T @ pin.skew(r)])


def _meet(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    x = np.cross(a, b)
    return None if abs(x[2]) < 1e-9 else x[:2] / x[2]


@dataclass
class GraspState:
    """What the grasp has measured on its way (reported with its result)."""

    phase: str = "approach"
    cycles: int = 0
    image_error_px: float = float("nan")
    take_over_range_mm: float | None = None
    touchdown_joints: dict[str, float] | None = None
    touchdown_force_n: float | None = None
    peak_force_n: float = 0.0
    lifted_mm: float = 0.0
    load_n: float | None = None

    def summary(self) -> dict[str, Any]:
        return {
            "phase": self.phase,
            "image_error_px": self.image_error_px,
            "take_over_range_mm": self.take_over_range_mm,
            "touchdown_joints": self.touchdown_joints,
            "touchdown_force_n": self.touchdown_force_n,
            "peak_force_n": self.peak_force_n,
            "lifted_mm": self.lifted_mm,
            "load_n": self.load_n,
        }


class Grasp:
    """One grasp on a site: ``initialise`` on the first image, then ``step`` once a cycle."""

    def __init__(self, site: Site, spec: OperationSpec) -> None:
        self.site, self.spec = site, spec
        self.camera = spec.rig[0]
        plan = GraspPlan.from_extra(spec.extra)
        if isinstance(plan, str):
            raise ValueError(plan)
        self.plan = plan
        by_name = {f.name: f for f in spec.features}
        r = spec.roles
        P, Q = by_name[r["P"]], by_name[r["Q"]]
        self.h_name = r["H"]
        self.f_name = P.b if P.a == r["H"] else P.a
        self.l_name = r["L"]
        self.m_name = Q.b if Q.a == r["L"] else Q.a
        self.by_name = by_name
        self.scene: list[EdgeSegment] = []
        self.H = self.P2 = None
        self.state = GraspState()
        self._last_twist = np.zeros(6)
        # the palm's motion since the last image: the last twist over the time it was held for. Not this
        # cycle's dt: a loop that keeps the wall clock holds each command for as long as its cycle took,
        # and after a short hold a long one predicted six times the motion (an edge 9 px off its window,
        # lost beyond a 4 px search, in a browser test on a loaded machine)
        self._last_motion = np.zeros(6)
        self._plane: tuple[np.ndarray, np.ndarray] | None = None  # (point, unit normal), world
        self._t_phase = 0.0
        self._lift_from: np.ndarray | None = None
        self._relieved = 0.0

    # -- the first image ----------------------------------------------------------------------------
    def initialise(self, image: np.ndarray) -> str:
        """The hand's setpoints measured and the scene's edges found; a sentence when one is not."""
        grey = to_grey(image)
        lines = {}
        for name in (self.h_name, self.f_name):
            e = EdgeSegment(GRASP_EDGE, name=name)
            u, v, a = self.by_name[name].click(self.camera)
            v_ = e.initialise(grey, np.array([u, v]), np.radians(a))
            if not v_:
                return v_.reason
            lines[name] = e.state.line
        self.H = lines[self.h_name]
        self.P2 = _meet(self.H, lines[self.f_name])
        if self.P2 is None:
            return f"{self.h_name} and {self.f_name} are parallel in the image: they give no gap point P2"
        for name in (self.l_name, self.m_name):
            e = EdgeSegment(GRASP_EDGE, name=name)
            u, v, a = self.by_name[name].click(self.camera)
            v_ = e.initialise(grey, np.array([u, v]), np.radians(a))
            if not v_:
                return v_.reason
            self.scene.append(e)
        P1 = _meet(self.scene[0].state.line, self.scene[1].state.line)
        if P1 is None:
            return f"{self.l_name} and {self.m_name} are parallel in the image: they give no goal point P1"
        self._P1 = P1
        # each window's place along its edge, from P1: kept as the image grows, so it never drifts
        # along the edge into the other marking or the handle (its across motion the edge measures)
        self._along = [float((e.window.centre - P1) @ e.state.direction) for e in self.scene]
        self._depth0: float | None = None
        if not self._ranges_ok(self.site.sensors().ranges):
            return "the fingertip rangefinders see nothing within 0.5 m: the hand is not over anything"
        return ""

    # -- one cycle ----------------------------------------------------------------------------------
    def step(
        self,
        frames: Mapping[str, Frame],
        enc: dict[str, float],
        operator: np.ndarray | None,
        f_env: np.ndarray,
        dt: float,
    ) -> np.ndarray | tuple[str, str]:
        """The palm's twist (world axes) for this cycle, or (status, sentence) when the grasp ends.
        ``f_env`` is the force the world puts on the hand (N, world axes), ``operator`` the operator's
        twist held now (world axes, None when released)."""
        st, plan = self.state, self.plan
        st.cycles += 1
        kin = self.site.believed.kinematics
        q = kin.q(enc)
        p, R = kin.frame_pose(q, TWIST_FRAME)
        z = R[:, 2]
        ranges = self.site.sensors().ranges
        force = float(np.linalg.norm(f_env))
        st.peak_force_n = max(st.peak_force_n, force)
        axial = float(-f_env @ z)  # the surface pushing the fingertips back along the approach
        if st.phase in ("approach", "attitude"):
            if force > plan.force_limit_n:
                return "failed", (
                    f"stopped: {force:.0f} N on the hand before touchdown, over the {plan.force_limit_n:.0f} N limit"
                )
            if axial > plan.touchdown_n:
                near = max((r for r in ranges.values() if r > 0), default=np.inf)
                if near > NEAR_M:
                    return "failed", (
                        f"stopped: the hand met something {1000 * near:.0f} mm above the ORU's surface "
                        f"({axial:.1f} N along the approach) before the fingertips touched down"
                    )
                st.phase, self._t_phase = "touchdown", self.site.time
                st.touchdown_joints = dict(enc)
                st.touchdown_force_n = axial
                return np.zeros(6)
            return self._servo(frames, enc, q, p, R, ranges, operator, dt)
        if st.phase == "touchdown":
            # off the surface by a millimetre, so the fingers slide in freely and the press is not held
            self._relieved += 0.005 * dt
            if self._relieved >= 0.001:
                st.phase, self._t_phase = "closing", self.site.time
                self.site.set_gripper(plan.close_to_m)
            return np.r_[-0.005 * z, np.zeros(3)]
        if st.phase == "closing":
            if self.site.time - self._t_phase >= plan.close_s:
                st.phase, self._lift_from = "lifting", p.copy()
                self._force_before_lift = f_env.copy()
            return np.zeros(6)
        if st.phase == "lifting":
            if force > plan.force_limit_n + 10.0:
                return "failed", f"stopped: {force:.0f} N on the hand while lifting: the ORU is caught on something"
            st.lifted_mm = 1000 * float(p[2] - self._lift_from[2])
            if st.lifted_mm >= 1000 * plan.lift_m:
                st.phase, self._t_phase = "holding", self.site.time
                return np.zeros(6)
            return np.r_[0.0, 0.0, plan.lift_m_s, 0.0, 0.0, 0.0]
        # holding: half a second still, then the wrist says whether the ORU came up with the hand
        if self.site.time - self._t_phase < 0.5:
            return np.zeros(6)
        st.load_n = float(-(f_env[2] - self._force_before_lift[2]))
        if st.load_n < plan.held_n:
            return "failed", (
                f"the grasp slipped: lifted {st.lifted_mm:.0f} mm, the wrist carries {st.load_n:.1f} N "
                f"(at least {plan.held_n:.1f} N says the ORU came up)"
            )
        return "converged", ""

    def _servo(self, frames, enc, q, p, R, ranges, operator, dt) -> np.ndarray | tuple[str, str]:
        st, plan = self.state, self.plan
        kin = self.site.believed.kinematics
        cam = self.site.believed.camera(self.camera, enc)
        self._update_plane(kin, q, ranges, p, R)
        self._predict(cam, p)
        if self.camera not in frames:  # the remote's cycle renders its external pair; this one is ours
            frames = self.site.capture((self.camera,))
        image = frames[self.camera].image
        states = track_edges(to_grey(image), self.scene)
        for s in states:
            if s.lost:
                return "failed", f"{s.reason} in {self.camera}: the grasp stopped with the arm at rest"
        L1, L2 = states[0].line, states[1].line
        P1 = _meet(L1, L2)
        if P1 is None:
            return "failed", "l1 and l2 run parallel in the image: no P1"
        self._P1 = P1
        e, J = self._error(cam, p, L1, P1)
        st.image_error_px = float(np.max(np.abs(e)))
        x, y, z = R[:, 0], R[:, 1], R[:, 2]
        S_v = np.array([np.r_[x, 0, 0, 0], np.r_[y, 0, 0, 0], np.r_[0, 0, 0, z]]).T
        S_o = np.array([np.r_[z, 0, 0, 0], np.r_[0, 0, 0, x], np.r_[0, 0, 0, y]]).T
        A, B = J @ S_v, J @ S_o
        if st.cycles == 1:
            s = np.linalg.svd(A, compute_uv=False)
            if s[-1] < 1e-3 * s[0]:
                return "rejected", "l1 and P1 do not hold the hand's rotation and sideways position: pick them again"
        # the operator's (or the rangefinders') three directions, in the palm's own axes
        b = np.zeros(3)
        op = np.zeros(6) if operator is None else np.asarray(operator, float)
        b[0] = op[:3] @ z if operator is not None else plan.approach_m_s
        b[1:] = op[3:] @ x, op[3:] @ y
        near = min((r for r in ranges.values() if 0 < r < RANGE_MAX_M), default=np.inf)
        if st.phase == "approach" and near < plan.take_over_m:
            far = {k: r for k, r in ranges.items() if not 0 < r < 2 * plan.take_over_m}
            if far:
                k = next(iter(far))
                return "failed", (
                    f"{k} sees no surface within {2000 * plan.take_over_m:.0f} mm while another sees it at "
                    f"{1000 * near:.0f} mm: the fingertips are not all over the ORU's top, so the rangefinders "
                    "cannot take the attitude over; stopped"
                )
            st.phase, st.take_over_range_mm = "attitude", 1000 * near
        if st.phase == "attitude":
            n = self._plane[1]  # square to the approach when the four do not agree on one surface
            w = ATTITUDE_GAIN * np.cross(z, -n)  # turn the approach axis onto the surface's inward normal
            b[1:] = w @ x, w @ y
        # near the surface the approach slows with the distance left, so the edges' image motion stays
        # trackable and the touchdown soft; the operator may hold it back, never push it faster
        if np.isfinite(near):
            b[0] = min(b[0], max(0.004, 0.5 * near))
        a = np.linalg.solve(A, -GAIN * e - B @ b)
        u, _ = saturate(S_v @ a + S_o @ b, MAX_LINEAR, MAX_ANGULAR)
        # every scene edge's predicted motion across itself this cycle within what its window can follow
        # (a turn about the axis sweeps the windows far from P2 faster than the error rows show)
        across = max(
            abs(float(s.line[:2] @ self._window_rows(cam, p, w) @ u)) for s, w in zip(states, self.scene, strict=True)
        )
        if across * dt > STEP_PX:
            u = u * (STEP_PX / (across * dt))
        self._last_twist = u
        self._last_motion = self._last_twist * dt
        return self._last_twist

    def _window_rows(self, cam, p: np.ndarray, e: EdgeSegment) -> np.ndarray:
        return point_rows(cam.R, cam.c, cam.K, self._on_plane(cam, e.window.centre), p)

    def _error(self, cam, p: np.ndarray, L1: np.ndarray, P1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The three pixel distances and their rows (3 x 6, the palm's world-axes twist)."""
        H = self.H / np.hypot(self.H[0], self.H[1])
        t = np.array([H[1], -H[0]])  # along H
        n = H[:2]
        L = L1 / np.hypot(L1[0], L1[1])
        slope_den = L[:2] @ n
        e, rows = [], []
        for s in (-LEVER_PX, LEVER_PX):
            foot = self.P2 + s * t
            perp = np.r_[t, -t @ foot]  # the image line through foot, perpendicular to H
            qa = _meet(L, perp)
            e.append(float(np.r_[qa, 1.0] @ H))
            # the intersection moves as L does across itself: its motion along n, less the slide along t
            Xa = self._on_plane(cam, qa)
            J2 = point_rows(cam.R, cam.c, cam.K, Xa, p)
            slope = -(L[:2] @ t) / slope_den if abs(slope_den) > 1e-6 else 0.0
            rows.append((n - slope * t) @ J2)
        e.append(float(t @ (P1 - self.P2)))
        rows.append(t @ point_rows(cam.R, cam.c, cam.K, self._on_plane(cam, P1), p))
        return np.array(e), np.vstack(rows)

    def _on_plane(self, cam, uv: np.ndarray) -> np.ndarray:
        """The world point on the believed surface that the pixel sees."""
        d = cam.backproject(np.asarray(uv, float))
        X0, n = self._plane
        s = ((X0 - cam.c) @ n) / (d @ n)
        return cam.c + max(s, 0.02) * d

    def _update_plane(self, kin, q, ranges, p, R) -> None:
        """The surface from the four ranges (their hits through the believed kinematics); before they
        all see it, a plane square to the approach at the nearest range (or 0.2 m)."""
        hits = []
        for k in RANGEFINDERS:
            r = ranges.get(k, -1.0)
            if 0 < r < RANGE_MAX_M:
                o, Rs = kin.frame_pose(q, k)
                hits.append(o + r * Rs[:, 2])
        if len(hits) == 4:
            H = np.array(hits)
            c = H.mean(axis=0)
            _, sv, Vt = np.linalg.svd(H - c)
            n = Vt[-1] if Vt[-1] @ R[:, 2] < 0 else -Vt[-1]  # facing the hand
            # one flat surface under all four (not the handle under one of them, nor the floor)
            if sv[-1] < 0.002 and -n @ R[:, 2] > np.cos(np.radians(20.0)):
                self._plane = (c, n)
                return
        d = float(np.median([(h - p) @ R[:, 2] for h in hits])) if hits else 0.3
        self._plane = (p + d * R[:, 2], -R[:, 2])

    def _predict(self, cam, p: np.ndarray) -> None:
        """The down-link: P1 is predicted from the last cycle's motion (its point on the surface moved
        through the believed camera), each window's place along its edge kept from P1 (scaled as the
        surface comes nearer), and across its edge moved as its own surface point is predicted to."""
        depth = float((self._plane[0] - cam.c) @ -self._plane[1])
        if self._depth0 is None:
            self._depth0 = depth
        u = self._last_motion
        P1 = self._P1 + point_rows(cam.R, cam.c, cam.K, self._on_plane(cam, self._P1), p) @ u
        for e, s in zip(self.scene, self._along, strict=True):
            c = e.window.centre
            c = c + self._window_rows(cam, p, e) @ u
            d = e.state.direction
            c = c + ((P1 + s * self._depth0 / depth * d - c) @ d) * d
            e.predict(c)

    @staticmethod
    def _ranges_ok(ranges: Mapping[str, float]) -> bool:
        return any(0 < r < RANGE_MAX_M for r in ranges.values())
