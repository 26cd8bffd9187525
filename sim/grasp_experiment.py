"""The ORU grasp's experiment on one site, no link: the ORU off its modelled pose, the hand started above
where the model has it, the operator's clicks where the features are in the palm image, the approach
input held, and the grasp measured in the true world at touchdown (the paper's fig. 5 task).

Set-up and meters know the truth (they place the arm and measure); the grasp sees what a SiteIO gives.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from servo.calibration import Calibration
from servo.executor import Executor, OperationResult
from servo.grasp import GraspPlan, edge_problem, grasp_spec
from servo.kinematics import Kinematics, solve_ik
from servo.operation import OperationSpec
from sim.calibration import CalibrationError, CalibrationErrorMagnitudes, true_calibration
from sim.catalogue import Catalogue, load_catalogue
from sim.draws import random_unit
from sim.meters import feature_world
from sim.render import Renderer, mujoco_camera
from sim.site import SiteIO
from sim.world import ARM_JOINTS, World
from sim.world_error import WorldError, WorldErrorMagnitudes
from tracking.window import to_grey

CAMERA = "palm_left"
PALM = ("palm_left", "palm_right")
# what the operator clicks (paper fig. 5), the model feature each is, and where along it, first choice
# first: the fingers' edges near the tip corner, l1 between the finger and the handle, l2 in front of
# the fingertips; refused (an edge beside it), he clicks again further along
CLICKS: tuple[tuple[str, str, tuple[float, ...]], ...] = (
    ("h", "gripper.finger_l.tip_edge", (0.45, 0.6)),
    ("f", "gripper.finger_l.inner_edge", (0.7, 0.5, 0.3, 0.85)),
    ("l1", "oru.marking.l1_edge", (0.32, 0.28, 0.36)),
    ("l2", "oru.marking.l2_edge", (0.2, 0.15, 0.25)),
)
START_HEIGHT_M = 0.13  # the fingertips above the ORU's top (as the model has it) at the start
APPROACH_M_S = 0.02
# where the grasp's gap centre belongs: on the ORU's top, under the handle's centre (ORU frame)
GRASP_POINT = np.array([0.0, 0.0, 0.0702])
GAP_CENTRE = np.array([0.0, 0.0, 0.1])  # palm frame: between the fingertips


def ideal_grasp(oru_p: np.ndarray, oru_R: np.ndarray, like: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The palm pose of a centred grasp on an ORU at (oru_p, oru_R): fingers across the handle (palm x
    along the ORU's y), square to its top, the fingertips on it; the one of the two that faces like
    the rotation ``like``."""
    R = np.column_stack([oru_R[:, 1], oru_R[:, 0], -oru_R[:, 2]])
    if R[:, 0] @ like[:, 0] < 0:
        R = np.column_stack([-R[:, 0], -R[:, 1], R[:, 2]])
    return oru_p + oru_R @ GRASP_POINT - R @ GAP_CENTRE, R


@dataclass(frozen=True)
class GraspError:
    """The palm at touchdown against the handle's true centre and axis."""

    across_mm: float  # along the handle's across direction (the fingers' closing direction)
    along_mm: float  # along the handle
    angle_deg: float  # the palm's rotation from the centred grasp

    @property
    def mm(self) -> float:
        return float(np.hypot(self.across_mm, self.along_mm))


def grasp_error(palm: tuple[np.ndarray, np.ndarray], oru: tuple[np.ndarray, np.ndarray]) -> GraspError:
    (p, R), (po, Ro) = palm, oru
    gap = p + R @ GAP_CENTRE
    d = Ro.T @ (gap - (po + Ro @ GRASP_POINT))
    _, Ri = ideal_grasp(po, Ro, R)
    return GraspError(1000 * float(d[1]), 1000 * float(d[0]), float(np.degrees(np.linalg.norm(pin.log3(Ri.T @ R)))))


def palm_at(kin: Kinematics, joints: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """The palm's pose at joint positions, through ``kin`` (the true kinematics, for a meter)."""
    return kin.frame_pose(kin.q(joints), "palm")


def operator_clicks(
    world: World, renderer: Renderer, catalogue: Catalogue, rng: np.random.Generator
) -> tuple[dict[str, tuple[float, float, float]], int] | str:
    """Where an operator clicks each edge in the palm image (u, v, angle in degrees): on it at its
    place, a pixel or so off, a few degrees askew, again further along when the edge found there is
    refused (as the page tells him). The clicks and how many it took; or the last refusal."""
    cam = mujoco_camera(world.model, world.data, CAMERA)
    grey = to_grey(renderer.render(world.data, CAMERA))
    out, clicks = {}, 0
    for name, label, places in CLICKS:
        P, _ = feature_world(world, catalogue[label])
        uv = cam.project(P)
        d = uv[1] - uv[0]
        n = np.array([-d[1], d[0]]) / np.linalg.norm(d)
        why = ""
        for t in places:
            clicks += 1
            p = uv[0] + t * d + rng.uniform(-1.0, 1.0) * n
            angle = float(np.degrees(np.arctan2(d[1], d[0])) + rng.uniform(-3, 3))
            why = edge_problem(grey, p, angle, name)
            if not why:
                out[name] = (float(p[0]), float(p[1]), angle)
                break
        else:
            return why
    return out, clicks


def place_start(world: World, kin: Kinematics, rng: np.random.Generator, nominal_oru: tuple) -> None:
    """The hand START_HEIGHT_M above where the model has the ORU, up to 10 mm aside, turned up to 5
    degrees about its axis and tilted 2-4 degrees (set-up: the true kinematics place it)."""
    _, R = world.body_pose("palm")
    gp, gR = ideal_grasp(*nominal_oru, R)
    off = np.r_[rng.uniform(-0.01, 0.01, 2), 0.0]
    tilt = np.r_[random_unit(rng, 2), 0.0] * np.radians(rng.uniform(2.0, 4.0))
    yaw = np.radians(rng.uniform(-5.0, 5.0))
    Rs = gR @ pin.exp3(tilt + np.r_[0.0, 0.0, yaw])
    ps = gp - START_HEIGHT_M * gR[:, 2] + gR @ off
    q = solve_ik(kin, world.arm_q, "palm", ps, Rs, ARM_JOINTS)
    if q is None:
        raise RuntimeError("the start above the ORU is out of the arm's reach")
    world.place_arm(q)


class GraspRun:
    """One grasp on a site, stepping its physics: the operator's approach input held throughout, the
    true palm pose recorded at the cycle the grasp reports touchdown."""

    def __init__(
        self, world: World, renderer: Renderer, believed: Calibration, site_type: type[SiteIO] = SiteIO
    ) -> None:
        self.world = world
        self.site = site_type(world, renderer, believed)
        self.executor = Executor(self.site)
        self.palm_at_touchdown: tuple[np.ndarray, np.ndarray] | None = None

    def run(
        self, spec: OperationSpec, approach_m_s: float = APPROACH_M_S, holds: Sequence[float] = ()
    ) -> OperationResult:
        """``holds``: each cycle's command held this long in turn (s; one period when empty), as a loop
        that keeps the wall clock holds it for as long as its cycle took."""
        ex = self.executor
        done = ex.begin(spec)
        k = 0
        while done is None:
            ex.operator_twist = np.r_[0.0, 0.0, -approach_m_s, 0.0, 0.0, 0.0]  # held: straight down
            if holds:
                ex.dt, k = holds[k % len(holds)], k + 1
            done = ex.cycle()
            so_far = ex.progress
            if self.palm_at_touchdown is None and so_far is not None and so_far.measured.get("touchdown_joints"):
                self.palm_at_touchdown = self.world.body_pose("palm")
            if done is None:
                self.site.advance(ex.dt)
        return done


@dataclass
class GraspTrial:
    seed: int
    status: str
    reason: str
    grasp: GraspError | None  # at touchdown, in the true world
    lifted_mm: float  # how far the ORU itself came up (true world)
    held: bool  # converged and the ORU came up with the hand
    clicks: int
    sim_time_s: float
    peak_force_n: float
    at_rest: bool = True  # the arm commanded to rest when it ended


ORU_ERROR = WorldErrorMagnitudes(object_mm=20.0, object_deg=5.0)  # the world: the ORU off its pose


def trial(
    seed: int,
    magnitudes: CalibrationErrorMagnitudes | None = None,
    site_type: type[SiteIO] = SiteIO,
    holds: Sequence[float] = (),
    **extra,
) -> GraspTrial:
    """One grasp: the ORU displaced by ``ORU_ERROR`` drawn from the seed, the palm cameras' believed
    calibration with the default errors (or ``magnitudes``), a start the operator can pick on. A
    ``site_type`` can put faults between the grasp and the world (a dead sensor, a hidden marking);
    ``holds`` vary the cycle's period (``GraspRun.run``); ``extra`` goes into the spec (the grasp's settings)."""
    catalogue = load_catalogue()
    nominal = World()
    nominal.reset("oru")
    nominal_oru = nominal.body_pose("oru")
    world = World(error=WorldError.sample(seed, ORU_ERROR, objects=("oru",)))
    world.reset("oru")
    renderer = Renderer(world.model)
    try:
        truth = true_calibration(world.model)
        rng = np.random.default_rng(seed)
        for _ in range(20):
            place_start(world, truth.kinematics, rng, nominal_oru)
            world.step(round(0.3 / world.timestep))  # the fingers settle where the gripper holds them
            got = operator_clicks(world, renderer, catalogue, rng)
            if not isinstance(got, str):
                break
        else:
            return GraspTrial(seed, "rejected", got, None, 0.0, False, 0, 0.0, 0.0)
        clicks, n = got
        oru0 = world.body_pose("oru")
        believed = CalibrationError.sample(seed, magnitudes).believed(truth)
        run = GraspRun(world, renderer, believed, site_type)
        r = run.run(grasp_spec(clicks, **extra), holds=holds)
        at_rest = run.executor.running is False and not np.any(world.arm_command)
        err = grasp_error(run.palm_at_touchdown, oru0) if run.palm_at_touchdown is not None else None
        up = 1000 * float(world.body_pose("oru")[0][2] - oru0[0][2])
        held = r.status == "converged" and up > 0.8 * 1000 * GraspPlan().lift_m
        peak = float(r.measured.get("peak_force_n", 0.0))
        return GraspTrial(seed, r.status, r.reason, err, up, held, n, r.sim_time_s, peak, at_rest)
    finally:
        renderer.close()
