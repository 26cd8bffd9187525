"""The experiments of the cameras the hand carries, above the ORU (the paper's fig. 5 set-up).

The goal is taught by example: the hand is put where it should end (2 cm nearer the ORU) once, and
the images its palm cameras take there are the goal. Then the hand starts elsewhere and an operation
must bring it back by its images alone, with a believed calibration of those cameras.

Set-up and error meters know the truth (they place the arm and measure where things really are);
the servo sees only what a SiteIO gives it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from servo.approach import EDGE_GEOMETRY
from servo.calibration import Calibration
from servo.executor import Executor, OperationResult
from servo.kinematics import solve_ik
from servo.operation import EdgeLine, FixedPoint, OperationSpec, TargetPoint
from sim.calibration import CalibrationError, CalibrationErrorMagnitudes, true_calibration
from sim.catalogue import load_catalogue
from sim.draws import random_unit
from sim.meters import feature_world, targets_in_view
from sim.render import Renderer, mujoco_camera
from sim.site import SiteIO
from sim.world import ARM_JOINTS, World
from tracking.edges import EdgeSegment
from tracking.targets import TargetDetector

SCENARIO = "oru"
PALM = ("palm_left", "palm_right")
APPROACH_IDS = (0, 1, 9)  # around the ORU, seen by the left palm camera from above it
POSITIONING_ID = 0  # the target the palm pair's positioning brings onto the hand's taught point
# the one-camera approach on targets, the same with the ORU's markings too (6 DOF), the palm pair's
# positioning (3 DOF)
HAND_KINDS = ("approach", "marking approach", "palm positioning")
MARKING_EDGES = ("oru.marking.l1_edge", "oru.marking.l2_edge")  # the paper's fig. 5 lines
MARKING_CLICK_AT = 0.25  # along each edge: clear of the markings' cross and of the handle


@dataclass
class HandTrial:
    seed: int
    kind: str  # one of HAND_KINDS
    error_mm: float  # approach: the palm from its taught pose; positioning: the target from the taught point
    error_deg: float  # approach only
    start_mm: float
    status: str
    reason: str
    cycles: int
    sim_time_s: float


class HandExperiment:
    """One world and renderer above the ORU; the goal taught once at construction."""

    def __init__(self, world: World | None = None, renderer: Renderer | None = None) -> None:
        self.world = world or World()
        self.world.reset(SCENARIO)
        self._own_renderer = renderer is None
        self.renderer = renderer or Renderer(self.world.model)
        self.truth = true_calibration(self.world.model)
        self.catalogue = load_catalogue()
        self.detector = TargetDetector()
        p0, R0 = self.world.body_pose("palm")
        self.goal = (p0 + 0.02 * R0[:, 2], R0)
        q_goal = solve_ik(self.truth.kinematics, self.world.arm_q, "palm", *self.goal, ARM_JOINTS)
        if q_goal is None:
            raise RuntimeError("the taught pose above the ORU is out of the arm's reach")
        self.q_goal = q_goal
        self.world.place_arm(q_goal)
        # the teach: where the targets are in the palm images with the hand at the goal
        self.taught = {c: self._seen(c) for c in PALM}
        self.taught_in_palm = self.in_palm(POSITIONING_ID)
        # the markings' edges as the left palm camera sees them there (tracked from a click)
        image = self.renderer.render(self.world.data, PALM[0])
        self.taught_lines = {}
        for label in MARKING_EDGES:
            e = EdgeSegment(EDGE_GEOMETRY)
            v = e.initialise(image, *self.edge_click(label))
            if not v:
                raise RuntimeError(f"the taught image has no edge at {label}: {v.reason}")
            self.taught_lines[label] = e.state.line

    def _seen(self, camera: str) -> dict[int, np.ndarray]:
        return {d.target_id: d.centre for d in self.detector.detect(self.renderer.render(self.world.data, camera))}

    # -- specs ----------------------------------------------------------------------------------------
    def approach_spec(self, ids: tuple[int, ...] = APPROACH_IDS) -> OperationSpec:
        feats = tuple(TargetPoint(f"T{i}", i) for i in ids)
        goal = {f"T{i}": self.taught[PALM[0]][i].tolist() for i in ids if i in self.taught[PALM[0]]}
        return OperationSpec("approach", feats, {}, rig=PALM, tolerance_px=0.2, settle_cycles=8, extra={"goal": goal})

    def edge_click(self, label: str, t: float = MARKING_CLICK_AT) -> tuple[np.ndarray, float]:
        """Where an operator drags along a marking's edge in the left palm image: a little off it,
        a few degrees askew. (point, angle in radians)"""
        cam = mujoco_camera(self.world.model, self.world.data, PALM[0])
        P, _ = feature_world(self.world, self.catalogue[label])
        uv = cam.project(P)
        p, d = uv[0] + t * (uv[1] - uv[0]), uv[1] - uv[0]
        return p + 1.0 * np.array([-d[1], d[0]]) / np.linalg.norm(d), float(np.arctan2(d[1], d[0])) + np.radians(2.0)

    def marking_spec(self, ids: tuple[int, ...] = APPROACH_IDS) -> OperationSpec:
        """The approach on the targets and on the ORU's two markings, clicked in the present image."""
        spec = self.approach_spec(ids)
        picks = [self.edge_click(label) for label in MARKING_EDGES]
        lines = tuple(
            EdgeLine(f"m{k}", ((PALM[0], float(p[0]), float(p[1]), float(np.degrees(a))),))
            for k, (p, a) in enumerate(picks, 1)
        )
        goal = {
            **spec.extra["goal"],
            **{f.name: self.taught_lines[lb].tolist() for f, lb in zip(lines, MARKING_EDGES, strict=True)},
        }
        return dataclasses.replace(spec, features=(*spec.features, *lines), extra={"goal": goal})

    def taught_point(self, name: str, tid: int) -> FixedPoint:
        """The hand's point where target ``tid`` appeared in each palm camera at the goal."""
        return FixedPoint(name, tuple((c, *map(float, self.taught[c][tid])) for c in PALM))

    def positioning_spec(self, tid: int = POSITIONING_ID) -> OperationSpec:
        feats = (TargetPoint("Q", tid), self.taught_point("P", tid))
        # 0.05 px, not the fixed rig's 0.12: with 6 cm between the cameras, 0.1 px of disparity is
        # 0.3 mm of depth at the ORU (measured: 0.12-0.69 mm at 0.12 px, 0.03-0.26 mm at 0.05 px)
        return OperationSpec("positioning", feats, {"P": "P", "Q": "Q"}, rig=PALM, tolerance_px=0.05, settle_cycles=8)

    # -- placing and measuring (truth) ----------------------------------------------------------------
    def place(self, dx: float, dy: float, back: float, deg: float, axis: np.ndarray | None = None) -> None:
        """The hand ``back`` m behind the goal along its approach axis, (dx, dy) aside, turned ``deg``."""
        gp, gR = self.goal
        axis = np.array([0.6, 0.0, 0.8]) if axis is None else np.asarray(axis, float)
        start = gp + gR[:, 0] * dx + gR[:, 1] * dy - gR[:, 2] * back
        R = pin.exp3(np.radians(deg) * axis) @ gR
        q = solve_ik(self.truth.kinematics, self.q_goal, "palm", start, R, ARM_JOINTS)
        if q is None:
            raise RuntimeError("that start is out of the arm's reach")
        self.world.place_arm(q)

    def pose_error(self) -> tuple[float, float]:
        """The palm from the taught pose: (mm, degrees)."""
        gp, gR = self.goal
        p, R = self.world.body_pose("palm")
        return 1000 * float(np.linalg.norm(p - gp)), float(np.degrees(np.linalg.norm(pin.log3(R @ gR.T))))

    def in_palm(self, tid: int) -> np.ndarray:
        p, R = self.world.body_pose("palm")
        return R.T @ (feature_world(self.world, self.catalogue.target(tid))[0][0] - p)

    def point_error(self) -> float:
        """The positioning's target from the hand's taught point, mm."""
        return 1000 * float(np.linalg.norm(self.in_palm(POSITIONING_ID) - self.taught_in_palm))

    def site(self, believed: Calibration) -> SiteIO:
        return SiteIO(self.world, self.renderer, believed)

    # -- trials ---------------------------------------------------------------------------------------
    def start_pose(self, rng: np.random.Generator, spec: OperationSpec) -> None:
        """3-4 cm back, up to 1 cm aside, 3-4 degrees turned; the spec's targets seen at the start."""
        ids = {f.target_id for f in spec.features if isinstance(f, TargetPoint)}
        for _ in range(200):
            dx, dy = rng.uniform(-0.01, 0.01, 2)
            self.place(dx, dy, rng.uniform(0.03, 0.04), rng.uniform(3.0, 4.0), random_unit(rng, 3))
            if self.world.arm_contacts():
                continue
            cams = spec.rig[: 1 if spec.kind == "approach" else 2]
            if not targets_in_view(self.world, self.renderer, self.catalogue, cams, ids, self.detector):
                continue
            # and still once the hand has settled for half a second (the fingers move a little)
            q = self.world.arm_q
            self.world.step(round(0.5 / self.world.timestep))
            settled = targets_in_view(self.world, self.renderer, self.catalogue, cams, ids, self.detector)
            self.world.place_arm(q)
            if settled:
                return
        raise RuntimeError("no start pose above the ORU with the targets in view")

    def run(self, spec: OperationSpec, believed: Calibration) -> OperationResult:
        return Executor(self.site(believed)).run(spec)

    def trial(self, seed: int, kind: str, magnitudes: CalibrationErrorMagnitudes | None = None) -> HandTrial:
        """One run from a seeded start: ``kind`` is one of HAND_KINDS."""
        pose = kind != "palm positioning"  # the approaches end at a pose, the positioning at a point
        spec = self.positioning_spec() if not pose else self.approach_spec()
        self.start_pose(np.random.default_rng(seed), spec)
        if kind == "marking approach":
            spec = self.marking_spec()  # the markings clicked in the start's image
        before = self.pose_error()[0] if pose else self.point_error()
        believed = CalibrationError.sample(seed, magnitudes).believed(self.truth)
        r = self.run(spec, believed)
        mm, deg = self.pose_error() if pose else (self.point_error(), float("nan"))
        return HandTrial(seed, kind, mm, deg, before, r.status, r.reason, r.cycles, r.sim_time_s)

    def close(self) -> None:
        if self._own_renderer:
            self.renderer.close()
