"""The guarded insertion: the held object along the insertion axis into its slot, under position and
force control, after the operator has checked the mouth pose on the final images (paper 3.3.1: "the
system proceeds to perform the insertion operation, presumably under position and force control").

Vision has done its part: eq. 4 left the object at the slot's mouth, parallel to it, on the axis L
through one end Q of the slot. The remote triangulates L and the slot's two ends Q, Q2 once, with the
believed rig, on the images the operator confirmed. That is enough here: the slot leaves millimetres of
clearance, and a direction a few degrees off costs a millimetre or two over the travel, which the
wrist's force sensor takes up. The object moves

1. to the slot's centre line: ``centre_across`` towards the cameras (the object was put in the plane of
   the slot's back lip) and ``centre_along`` from Q towards Q2 (its side was put over Q, the end);
2. along L into the slot, giving way sideways to the force the walls put on it (an admittance), its
   orientation held, slower over the last ``SLOW_LAST_M``;

and stops with a sentence: seated when the resistance along L rises within ``SEAT_WINDOW_M`` of the
expected travel; jammed when it rises before; over its limit when any force passes ``force_limit_n``;
past the seat when it travels on without meeting one. Every motion is a twist of the palm (world axes),
every distance from the encoders through the believed kinematics.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from servo.tasks import Measurement, Rig

SEAT_WINDOW_M = 0.008  # the stand-off's height comes from the calibration: 6-13 mm were measured for 10
SLOW_LAST_M = 0.012  # the last stretch before the seat, at a third of the speed
ADMITTANCE_M_S_PER_N = 0.002  # sideways give per newton of side force (2 mm/s per N)
MAX_SIDE_M_S = 0.005
# further sideways than this, the axis is off, not the walls: the believed axis came out up to 5 degrees
# off (6.2 mm over the travel) on the floppy's 20 seeds, and the walls took it up
MAX_SIDE_TRAVEL_M = 0.01
CENTRE_TOLERANCE_M = 0.0001
POSITION_GAIN = 3.0  # 1/s, the centring move and the held orientation
MAX_ANGULAR_RAD_S = 0.05


@dataclass(frozen=True)
class InsertionPlan:
    """What the spec asks of a guarded insertion (its ``extra``), in metres, m/s and newtons."""

    travel_m: float  # from the mouth to the seat: the stand-off plus the slot's depth (the model's)
    centre_across_m: float = 0.0  # towards the cameras, out of the plane of L and the slot
    centre_along_m: float = 0.0  # along the slot from Q towards Q2
    speed_m_s: float = 0.01
    seat_force_n: float = 3.0
    force_limit_n: float = 15.0

    @classmethod
    def from_extra(cls, extra: dict[str, Any]) -> InsertionPlan | str:
        """The plan the spec's extra gives; a sentence when it gives none that can be run."""
        keys = {"travel_mm", "centre_across_mm", "centre_along_mm", "speed_mm_s", "seat_force_n", "force_limit_n"}
        unknown = set(extra) - keys
        if unknown:
            return f"unknown guarded-insertion settings: {', '.join(sorted(unknown))}; known: {', '.join(sorted(keys))}"
        try:
            plan = cls(
                float(extra["travel_mm"]) / 1000,
                float(extra.get("centre_across_mm", 0.0)) / 1000,
                float(extra.get("centre_along_mm", 0.0)) / 1000,
                float(extra.get("speed_mm_s", 10.0)) / 1000,
                float(extra.get("seat_force_n", 3.0)),
                float(extra.get("force_limit_n", 15.0)),
            )
        except KeyError:
            return "a guarded insertion needs travel_mm: how far from the mouth to the seat"
        except (TypeError, ValueError):
            return "the guarded-insertion settings must be numbers"
        if not 0.005 <= plan.travel_m <= 0.3:
            return f"travel_mm must be 5 to 300 mm, not {1000 * plan.travel_m:.0f}"
        if max(abs(plan.centre_across_m), abs(plan.centre_along_m)) > 0.01:
            return "a centring move is at most 10 mm each way: it is a correction, not a motion"
        if not 0.001 <= plan.speed_m_s <= 0.03:
            return f"speed_mm_s must be 1 to 30 mm/s, not {1000 * plan.speed_m_s:g}"
        if not 0.5 <= plan.seat_force_n < plan.force_limit_n <= 40.0:
            return "the seat force must be at least 0.5 N and under the force limit, which is at most 40 N"
        return plan


@dataclass(frozen=True)
class InsertionAxis:
    """The insertion's directions in the world, as the believed rig sees them (unit vectors)."""

    into: np.ndarray  # along L, into the slot
    across: np.ndarray  # normal to the plane of L and the slot, towards the cameras
    along: np.ndarray  # along the slot, from Q towards Q2


def insertion_axis(
    L_point: np.ndarray, L_dir: np.ndarray, Q: np.ndarray, Q2: np.ndarray, hand: np.ndarray, cameras: np.ndarray
) -> InsertionAxis | str:
    """The axis from L (triangulated), the slot's ends Q and Q2 and where the hand and cameras are: into
    the slot is along L away from the hand; along the slot is Q to Q2 with L's part taken out."""
    d = np.asarray(L_dir, float) / np.linalg.norm(L_dir)
    if (Q - hand) @ d < 0:
        d = -d
    if (Q - hand) @ d < 0.002:
        return "the hand is not above the slot's end along L: phase 1 did not leave it at the mouth"
    s = (Q2 - Q) - ((Q2 - Q) @ d) * d
    if np.linalg.norm(s) < 0.01:
        return "the slot's two ends lie along L as seen: they give no direction across it"
    s /= np.linalg.norm(s)
    n = np.cross(d, s)
    if (cameras - Q) @ n < 0:
        n = -n
    return InsertionAxis(d, n, s)


def measured_axis(rig: Rig, m: Measurement, roles: Mapping[str, str], hand: np.ndarray) -> InsertionAxis | str:
    """The axis as the believed rig triangulates the roles L, Q and Q2 of ``m`` (the remote on its confirmed
    images, the session's checks on the held ones)."""
    try:
        a, b = rig.line_points(m, roles["L"])
    except ValueError as e:
        return f"L: {e}"
    cameras = (rig.cams[0].c + rig.cams[1].c) / 2
    return insertion_axis(a, b - a, rig.point(m, roles["Q"]), rig.point(m, roles["Q2"]), hand, cameras)


@dataclass
class InsertionState:
    """Where the insertion stands, for the report (mm, N)."""

    phase: str = "centring"
    travel_mm: float = 0.0
    side_mm: float = 0.0
    axial_force_n: float = 0.0
    peak_force_n: float = 0.0


class GuardedInsertion:
    """One guarded insertion from the hand's pose at its start: ``step`` each cycle gives the palm's twist
    (world axes: linear, angular), or the end as (status, reason)."""

    def __init__(self, plan: InsertionPlan, axis: InsertionAxis, p0: np.ndarray, R0: np.ndarray) -> None:
        self.plan, self.axis = plan, axis
        self.R0 = np.asarray(R0, float)
        self.centre = np.asarray(p0, float) + plan.centre_across_m * axis.across + plan.centre_along_m * axis.along
        self.start: np.ndarray | None = None  # where the travel along L starts (after centring)
        self.state = InsertionState()

    def step(self, p: np.ndarray, R: np.ndarray, f_env: np.ndarray) -> np.ndarray | tuple[str, str]:
        """The twist for this cycle from the palm's believed pose and the environment's force on the hand
        (world axes, the start's bias removed); or ("converged" | "failed", why) once it ended."""
        plan, ax, st = self.plan, self.axis, self.state
        force = float(np.linalg.norm(f_env))
        st.peak_force_n = max(st.peak_force_n, force)
        st.axial_force_n = float(-f_env @ ax.into)  # the resistance along L
        if force > plan.force_limit_n:
            return "failed", (
                f"stopped: the force on the hand reached {force:.1f} N, over its {plan.force_limit_n:g} N limit, "
                f"{self._where()}"
            )
        omega = np.clip(POSITION_GAIN * pin.log3(self.R0 @ R.T), -MAX_ANGULAR_RAD_S, MAX_ANGULAR_RAD_S)
        if self.start is None:
            gap = self.centre - p
            if np.linalg.norm(gap) > CENTRE_TOLERANCE_M:
                v = POSITION_GAIN * gap
                n = np.linalg.norm(v)
                return np.r_[v if n <= plan.speed_m_s else v * plan.speed_m_s / n, omega]
            self.start, st.phase = np.asarray(p, float).copy(), "inserting"
        moved = p - self.start
        s = float(moved @ ax.into)
        side = moved - s * ax.into
        st.travel_mm, st.side_mm = 1000 * s, 1000 * float(np.linalg.norm(side))
        if st.axial_force_n > plan.seat_force_n:
            if s >= plan.travel_m - SEAT_WINDOW_M:
                st.phase = "seated"
                return "converged", ""
            return "failed", (
                f"jammed: {st.axial_force_n:.1f} N against the motion {self._where()}, short of the seat: stopped; "
                "check the mouth pose on the images and go again"
            )
        if s > plan.travel_m + SEAT_WINDOW_M:
            return "failed", (
                f"no seat met: moved {st.travel_mm:.0f} mm along L, past the {1000 * plan.travel_m:.0f} mm it "
                "should take, without the resistance of one: stopped"
            )
        if np.linalg.norm(side) > MAX_SIDE_TRAVEL_M:
            return "failed", (
                f"the walls pushed the hand {st.side_mm:.1f} mm sideways {self._where()}: the axis is off, stopped"
            )
        speed = plan.speed_m_s if s < plan.travel_m - SLOW_LAST_M else plan.speed_m_s / 3
        f_side = f_env - (f_env @ ax.into) * ax.into
        give = ADMITTANCE_M_S_PER_N * f_side
        n = np.linalg.norm(give)
        if n > MAX_SIDE_M_S:
            give *= MAX_SIDE_M_S / n
        return np.r_[speed * ax.into + give, omega]

    def _where(self) -> str:
        return f"{self.state.travel_mm:.1f} mm into its {1000 * self.plan.travel_m:.0f} mm travel"

    def summary(self) -> dict[str, float | str]:
        st = self.state
        return {
            "phase": st.phase,
            "travel_mm": st.travel_mm,
            "side_mm": st.side_mm,
            "axial_force_n": st.axial_force_n,
            "peak_force_n": st.peak_force_n,
        }
