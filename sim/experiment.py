"""The experiment of the paper's claim: image-level servoing is as accurate as the images, whatever the
calibration; look-then-move is as accurate as the calibration.

Set-up and error meters know the truth (they place the arm and measure where things really are);
the servo sees only what a SiteIO gives it. Tasks use the tool plate's targets P, R, S (ids 10-12)
and the alignment fixture (13-16): L through A and B, M through C and D, Q where they cross.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from servo.calibration import Calibration
from servo.executor import Executor, OperationResult
from servo.fixture import PLATE, RIG, spec
from servo.geometry import pose_onto_lines, triangulate
from servo.kinematics import solve_ik
from sim.calibration import CalibrationError, CalibrationErrorMagnitudes, true_calibration
from sim.catalogue import Catalogue, load_catalogue
from sim.draws import random_unit
from sim.meters import feature_world, point_line_distance, targets_in_view
from sim.render import Renderer
from sim.site import SiteIO
from sim.world import ARM_JOINTS, World
from tracking.targets import TargetDetector

SCENARIO = "home"
HEAD_TILT_DEG = -4.0  # both heads aimed a little down, so the whole fixture is in view


# -- truth: where the features are -------------------------------------------------------------------
def _centre(world: World, catalogue: Catalogue, tid: int) -> np.ndarray:
    return feature_world(world, catalogue.target(tid))[0][0]


def crossing(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Where the lines AB and CD cross: the midpoint of their closest points (they may miss a little)."""
    u, v = (B - A) / np.linalg.norm(B - A), (D - C) / np.linalg.norm(D - C)
    w = A - C
    b, d, e = u @ v, u @ w, v @ w
    s = (b * e - d) / (1 - b * b)
    t = (e - b * d) / (1 - b * b)
    return (A + s * u + C + t * v) / 2


def goal_lines(
    world: World, catalogue: Catalogue
) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray], np.ndarray]:
    """True L, M (point, unit direction) and Q, the point where they cross."""
    A, B, C, D = (_centre(world, catalogue, i) for i in (13, 14, 15, 16))
    L = (A, (B - A) / np.linalg.norm(B - A))
    M = (C, (D - C) / np.linalg.norm(D - C))
    return L, M, crossing(A, B, C, D)


def true_errors(world: World, catalogue: Catalogue, kind: str) -> tuple[float, float]:
    """Task error in the true world: (mm, degrees)."""
    (Lp, Lv), (Mp, Mv), Q = goal_lines(world, catalogue)
    P, R, S = (_centre(world, catalogue, PLATE[k]) for k in "PRS")
    if kind == "positioning":
        return 1000 * float(np.linalg.norm(P - Q)), 0.0
    dP, dR = point_line_distance(P, Lp, Lv), point_line_distance(R, Lp, Lv)
    u = (R - P) / np.linalg.norm(R - P)
    tilt = np.degrees(np.arccos(min(1.0, abs(u @ Lv))))
    if kind == "alignment":
        return 1000 * max(dP, dR), float(tilt)
    dS = point_line_distance(S, Mp, Mv)
    # orientation: the hand's rotation away from the one pose that satisfies all three constraints
    _, R_goal = goal_palm_pose(world, catalogue)
    R_now = world.body_pose("palm")[1]
    return 1000 * max(dP, dR, dS), float(np.degrees(np.linalg.norm(pin.log3(R_now @ R_goal.T))))


# -- placing the arm ---------------------------------------------------------------------------------
def plate_points_in_palm(world: World, catalogue: Catalogue) -> np.ndarray:
    p, R = world.body_pose("palm")
    return np.array([R.T @ (_centre(world, catalogue, PLATE[k]) - p) for k in "PRS"])


def goal_palm_pose(world: World, catalogue: Catalogue) -> tuple[np.ndarray, np.ndarray]:
    """The palm pose that puts P, R on L and S on M exactly (true world)."""
    (Lp, Lv), (Mp, Mv), _ = goal_lines(world, catalogue)
    local = plate_points_in_palm(world, catalogue)
    return pose_onto_lines(world.body_pose("palm"), local, [(Lp, Lv), (Lp, Lv), (Mp, Mv)])


@dataclass
class Trial:
    seed: int
    kind: str
    magnitude: float
    servo_mm: float
    servo_deg: float
    baseline_mm: float
    status: str
    reason: str
    cycles: int
    sim_time_s: float
    start_offset_mm: float
    start_offset_deg: float
    hand: str = "points"  # which side the hand holds: its points (the paper's roles) or the lines


class Experiment:
    """One world, renderer and catalogue reused across trials (the model is rebuilt per calibration)."""

    def __init__(self) -> None:
        self.world = World()
        self.renderer = Renderer(self.world.model)
        self.catalogue = load_catalogue()
        self.truth = true_calibration(self.world.model)
        self.true_kin = self.truth.kinematics
        self.reset()
        self.goal = goal_palm_pose(self.world, self.catalogue)
        q_goal = solve_ik(self.true_kin, self.world.arm_q, "palm", *self.goal, ARM_JOINTS)
        if q_goal is None:
            raise RuntimeError("the fixture's goal pose is out of the arm's reach")
        self.q_goal = q_goal
        self.detector = TargetDetector()

    def reset(self, q: np.ndarray | None = None) -> None:
        self.world.reset(SCENARIO)
        for head in ("left", "right"):
            self.world.place_head(head, 0.0, np.radians(HEAD_TILT_DEG))
        if q is not None:
            self.world.place_arm(q)

    def all_seen(self) -> bool:
        """Every task target in view of both cameras and found by the detector (as an operator checks)."""
        return targets_in_view(self.world, self.renderer, self.catalogue, RIG, range(10, 17), self.detector)

    def start_pose(self, rng: np.random.Generator) -> tuple[np.ndarray, float, float]:
        """Arm joints 10-20 cm and 10-20 degrees from the goal, every target in view of both cameras."""
        pos_g, R_g = self.goal
        for _ in range(1000):
            d = random_unit(rng, 3) * rng.uniform(0.10, 0.20)
            a = random_unit(rng, 3) * np.radians(rng.uniform(10, 20))
            q = solve_ik(self.true_kin, self.q_goal, "palm", pos_g + d, pin.exp3(a) @ R_g, ARM_JOINTS)
            if q is None:
                continue
            self.reset(q)
            if self.world.arm_contacts() or not self.all_seen():
                continue
            # the heads settle under gravity by a few hundredths of a pixel: a target that this
            # loses was on the edge of being hidden, and an operator would not pick it
            self.world.step(round(0.5 / self.world.timestep))
            seen = self.all_seen()
            self.reset(q)
            if seen:
                return q, 1000 * float(np.linalg.norm(d)), float(np.degrees(np.linalg.norm(a)))
        raise RuntimeError("no start pose with every target in view")

    def site(self, believed: Calibration) -> SiteIO:
        return SiteIO(self.world, self.renderer, believed)

    def servo(self, kind: str, believed: Calibration, q_start: np.ndarray, hand: str = "points") -> OperationResult:
        self.reset(q_start)
        return Executor(self.site(believed)).run(spec(kind, hand))

    def look_then_move(self, believed: Calibration, q_start: np.ndarray) -> float:
        """Baseline for positioning: triangulate Q and P with the believed rig, move P there open loop.

        The move uses the believed kinematics for where P is on the hand and how joints move it; the
        arm is placed exactly at the joints asked for (a perfect joint controller), so all of the
        error is calibration. Returns the true final |P - Q| in mm.
        """
        self.reset(q_start)
        site = self.site(believed)
        frames = site.capture(RIG)
        enc = site.encoders()
        cams = [believed.camera(c, enc) for c in RIG]
        found = [{d.target_id: d.centre for d in self.detector.detect(frames[c].image)} for c in RIG]
        needed = (10, 13, 14, 15, 16)
        if not all(tid in f for f in found for tid in needed):
            return float("nan")
        pts = {tid: triangulate(*cams, found[0][tid], found[1][tid]) for tid in needed}
        # Q from the triangulated fixture: where the believed lines AB and CD come closest
        Q = crossing(*(pts[i] for i in (13, 14, 15, 16)))
        # P's place on the hand, as the believed model sees it at the start pose
        kin = believed.kinematics
        q_full = kin.q(enc)
        p0, R0 = kin.frame_pose(q_full, "palm")
        P_local = R0.T @ (pts[10] - p0)
        q_arm = np.array([enc[j] for j in ARM_JOINTS])
        target_pos = Q - R0 @ P_local  # keep the hand's orientation, move it so P lands on Q
        q_new = solve_ik(kin, q_arm, "palm", target_pos, R0, ARM_JOINTS)
        if q_new is None:
            return float("nan")
        self.world.place_arm(q_new)
        return true_errors(self.world, self.catalogue, "positioning")[0]

    def trial(self, seed: int, kind: str, magnitude: float = 1.0, hand: str = "points") -> Trial:
        rng = np.random.default_rng(seed)
        q0, dmm, ddeg = self.start_pose(rng)
        mags = CalibrationErrorMagnitudes().scaled(magnitude)
        believed = CalibrationError.sample(seed, mags).believed(self.truth)
        base = self.look_then_move(believed, q0) if kind == "positioning" else float("nan")
        r = self.servo(kind, believed, q0, hand)
        mm, deg = true_errors(self.world, self.catalogue, kind)
        return Trial(seed, kind, magnitude, mm, deg, base, r.status, r.reason, r.cycles, r.sim_time_s, dmm, ddeg, hand)

    def close(self) -> None:
        self.renderer.close()
