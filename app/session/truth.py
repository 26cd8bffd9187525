"""The true world of a scripted session, and the meters its report reads (truth: reports only).

A session's features are what the operator picked; the meter resolves each to the model feature the
pick was identified as (a target by its identity, a corner or an edge by its label) and evaluates the
operation's constraint on where those really are in the true world: the distance from the true point to
the true line, never an estimate. A feature with no model counterpart (a textured spot) cannot be
measured so, and the report says so.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from app.session.picking import Snapped
from app.session.session import Feature, Session
from servo.geometry import pose_onto_lines
from sim.calibration import CalibrationError, CalibrationErrorMagnitudes, true_calibration
from sim.catalogue import Catalogue
from sim.experiment import crossing
from sim.grasp_experiment import GraspError, palm_at
from sim.grasp_experiment import grasp_error as measure_grasp
from sim.meters import feature_world, point_line_distance
from sim.render import Renderer, camera_renderer
from sim.world import World
from sim.world_error import WorldError, WorldErrorMagnitudes


@dataclass
class TrueWorld:
    world: World
    renderer: Renderer
    error: WorldError
    calibration_error: CalibrationError

    def close(self) -> None:
        self.renderer.close()


def build_true_world(world: dict) -> TrueWorld:
    """The scene of a script's [world] table, with its world errors and the believed calibration's."""
    seed = int(world.get("seed", 0))
    scene = world.get("scene", "fixture")
    mags = WorldErrorMagnitudes(
        world.get("object_mm", 0.0),
        world.get("object_deg", 0.0),
        world.get("grasp_mm", 0.0),
        world.get("grasp_deg", 0.0),
    )
    err = WorldError.sample(seed, mags)
    cal = CalibrationErrorMagnitudes().scaled(world.get("calibration_scale", 1.0))
    if world.get("calibration"):
        cal = CalibrationErrorMagnitudes(**{**cal.__dict__, **world["calibration"]})
    if scene == "fixture":
        from sim.experiment import Experiment

        ex = Experiment()  # the fixture has no displaceable object: its world error is the grasp's only
        q, *_ = ex.start_pose(np.random.default_rng(seed))
        ex.reset(q)
        w, r = ex.world, ex.renderer
    else:
        w = World(error=err)
        w.reset(scene)
        r = camera_renderer(w.model)
    return TrueWorld(w, r, err, CalibrationError.sample(seed, cal))


def believed_for(tw: TrueWorld):
    return tw.calibration_error.believed(true_calibration(tw.world.model))


class TruthMeter:
    def __init__(self, world: World, catalogue: Catalogue) -> None:
        self.world = world
        self.catalogue = catalogue
        self.taught_palm: tuple[np.ndarray, np.ndarray] | None = None  # where the hand was when taught

    def teach(self) -> None:
        self.taught_palm = self.world.body_pose("palm")

    def _resolve(self, s: Session, name: str):
        f: Feature = s.features[name]
        if f.picks:
            if f.label is None:
                return None
            cf = self.catalogue[f.label]
            pts, d = feature_world(self.world, cf)
            if cf.kind == "edge":
                return (pts[0], d / np.linalg.norm(d))
            return pts[0]
        ins = [self._resolve(s, x) for x in f.of]
        if any(x is None for x in ins):
            return None
        if f.type == "line-through":
            a, b = ins
            return (a, (b - a) / np.linalg.norm(b - a))
        if f.type == "intersection":
            (p, u), (q, v) = ins
            return crossing(p, p + u, q, q + v)
        if f.type == "vanishing-point":
            return ("dir", ins[0][1])
        if f.type in ("towards", "parallel-line"):
            p = ins[-1] if f.type == "parallel-line" else ins[0]
            v = ("dir", ins[0][1]) if f.type == "parallel-line" else ins[1]
            if isinstance(v, tuple) and v[0] == "dir":
                return (p, v[1])
            return (p, (v - p) / np.linalg.norm(v - p))
        if f.type == "midpoint":
            return (ins[0] + ins[1]) / 2
        return None

    def task_error(self, s: Session) -> tuple[float, float, str]:
        """The operation's error in the true world: (mm, degrees, a note when it cannot be measured)."""
        kind = s.operation.spec_kind
        if kind == "approach":
            if self.taught_palm is None:
                return float("nan"), float("nan"), "no goal was taught in this session: measured in pixels only"
            (gp, gR), (p, R) = self.taught_palm, self.world.body_pose("palm")
            deg = float(np.degrees(np.linalg.norm(pin.log3(R @ gR.T))))
            return 1000 * float(np.linalg.norm(p - gp)), deg, "the palm from where it was when the goal was taught"
        if kind == "guarded-insertion":
            return float("nan"), float("nan"), "a guarded insertion is judged by where the object seats, not by lines"
        if kind == "grasp":
            return float("nan"), float("nan"), "a grasp is judged at its touchdown (grasp_error)"
        geo = {}
        for role, name in s.roles.items():
            g = self._resolve(s, name)
            if g is None:
                return (
                    float("nan"),
                    float("nan"),
                    f"{role} ({name}) has no model counterpart: not measured in the world",
                )
            geo[role] = g
        if kind == "positioning":
            return 1000 * float(np.linalg.norm(geo["P"] - geo["Q"])), 0.0, ""
        (lp, lv) = geo["L"]
        dP, dR = point_line_distance(geo["P"], lp, lv), point_line_distance(geo["R"], lp, lv)
        u = (geo["R"] - geo["P"]) / np.linalg.norm(geo["R"] - geo["P"])
        tilt = float(np.degrees(np.arccos(min(1.0, abs(u @ lv)))))
        if kind == "alignment":
            return 1000 * max(dP, dR), tilt, ""
        mp, mv = geo["M"]
        dS = point_line_distance(geo["S"], mp, mv)
        # orientation: the palm's rotation away from the one pose that satisfies all three constraints
        pos, R = self.world.body_pose("palm")
        local = np.array([R.T @ (geo[k] - pos) for k in "PRS"])
        _, R_goal = pose_onto_lines((pos, R), local, [(lp, lv), (lp, lv), (mp, mv)])
        return 1000 * max(dP, dR, dS), float(np.degrees(np.linalg.norm(pin.log3(R @ R_goal.T)))), ""


class OperatorEye:
    """Where a person looking at the images sees a model feature: its true image, give or take the
    steadiness of a hand on a mouse. It stands in for the operator of a headless demo, whose clicks
    the session then snaps like any other (they are not handed to the trackers as coordinates).

    A person takes a few seconds a click (``pace_s``, drawn per click): with ``pace``, that much of the
    link's time passes (the sites run on) before each click lands. A person judges a highlight on a
    screen at about 0.9 screen px an image px: right when it lies within ``TOLERANCE_PX`` of the feature
    meant, along its whole length."""

    TOLERANCE_PX = 3.0

    def __init__(
        self,
        world: World,
        catalogue: Catalogue,
        seed: int,
        jitter_px: float = 1.5,
        pace: Callable[[float], None] | None = None,
        pace_s: tuple[float, float] = (2.0, 6.0),
    ) -> None:
        self.world, self.catalogue = world, catalogue
        self.truth = true_calibration(world.model)
        self.rng = np.random.default_rng(seed)
        self.jitter = jitter_px
        self.pace, self.pace_s = pace, pace_s
        self._thinking = np.random.default_rng(seed + 7919)  # its own draws: the clicks' places stay the seed's
        self.thought_s = 0.0  # the time the clicks took, in all

    def _image(self, label: str, camera: str) -> np.ndarray:
        names = self.truth.kinematics.joint_names
        cam = self.truth.camera(camera, dict(zip(names, self.world.joint_positions(names).tolist(), strict=True)))
        return cam.project(feature_world(self.world, self.catalogue[label])[0])

    def click(self, label: str, camera: str, along: float = 0.5) -> tuple[float, float]:
        """A click on ``label`` in ``camera``: a corner or point where it is, an edge ``along`` its length."""
        if self.pace is not None:
            t = float(self._thinking.uniform(*self.pace_s))
            self.thought_s += t
            self.pace(t)
        uv = self._image(label, camera)
        at = uv[0] + along * (uv[1] - uv[0]) if len(uv) > 1 else uv[0]
        at = at + self.rng.uniform(-self.jitter, self.jitter, 2)
        return float(at[0]), float(at[1])

    def beside(self, label: str, camera: str, snapped: Snapped | None, within_px: float = 8.0) -> bool:
        """Whether a highlighted edge runs right beside the one meant (within 10 degrees of it and a few
        pixels across): what a person puts right by stroking along the edge meant, where one lit
        somewhere else is clicked again elsewhere."""
        if snapped is None or snapped.line is None:
            return False
        uv = self._image(label, camera)
        if len(uv) < 2:
            return False
        d = (uv[1] - uv[0]) / np.linalg.norm(uv[1] - uv[0])
        turned = np.degrees(np.arcsin(min(1.0, abs(snapped.line[:2] @ d))))
        return bool(turned <= 10.0 and abs(snapped.line[:2] @ uv.mean(axis=0) + snapped.line[2]) <= within_px)

    def sees(self, label: str, camera: str, snapped: Snapped, tolerance_px: float | None = None) -> bool:
        """Whether what the page highlights for a pick is the feature the operator meant (a person looks;
        a highlighted edge more than a few pixels off the one meant, or another corner, gets undone)."""
        tol = self.TOLERANCE_PX if tolerance_px is None else tolerance_px
        uv = self._image(label, camera)
        if snapped.line is not None:
            return max(abs(snapped.line[:2] @ p + snapped.line[2]) for p in uv) <= tol
        return float(np.linalg.norm(snapped.uv - uv[0])) <= tol


@dataclass
class MouthError:
    """The disk against the pose at the slot's mouth that its features define, in the drive's axes."""

    across_mm: float  # off the insertion axis, across the slot (towards or away from the cameras)
    along_slot_mm: float  # off the insertion axis, along the slot
    stand_off_mm: float  # how high the leading edge stands above the slot's lip (asked: a few mm)
    angle_deg: float  # the disk's rotation away from parallel to the slot and its axis

    @property
    def lateral_mm(self) -> float:
        return float(np.hypot(self.across_mm, self.along_slot_mm))


def mouth_error(world: World, catalogue: Catalogue, corner: str = "drive.slot.end_right") -> MouthError:
    """The disk's true pose at the end of phase 1 against the one at the mouth: its face in the plane of
    the slot's back lip, its side on the vertical through the lip's end (``corner``), its leading edge
    above the lip, the disk parallel to the slot's plane and its axis (what eq. 4 on its features asks)."""
    _, Rd = world.body_pose("drive")
    X, _ = feature_world(world, catalogue[corner])
    P, _ = feature_world(world, catalogue["disk.corner.lead_b"])
    d = Rd.T @ (P[0] - X[0])
    _, Rk = world.body_pose("disk")
    goal = Rd @ np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # the disk's axes at the mouth
    angle = float(np.degrees(np.linalg.norm(pin.log3(Rk @ goal.T))))
    return MouthError(1000 * float(d[1]), 1000 * float(d[0]), 1000 * float(d[2]), angle)


@dataclass
class SeatError:
    """Where the disk's leading edge ended in the drive's slot (true world)."""

    depth_mm: float  # the shallower leading corner below the slot's back lip
    floor_gap_mm: float  # the deeper leading corner above the slot's floor (0 when it rests on it)
    inside: bool  # both leading corners between the slot's walls and ends

    @property
    def seated(self) -> bool:
        return self.inside and abs(self.floor_gap_mm) <= 1.0


def seat_error(world: World, catalogue: Catalogue, lip: str = "drive.slot.end_right") -> SeatError:
    """The disk against the seat: its leading corners in the drive's frame against the slot's floor (the
    ``slot_floor`` geom's top) and walls, and below its back lip."""
    pd, Rd = world.body_pose("drive")
    floor = world.model.geom("slot_floor")
    centre, half = np.asarray(floor.pos, float), np.asarray(floor.size, float)  # a thin plate on the floor
    z_lip = (Rd.T @ (feature_world(world, catalogue[lip])[0][0] - pd))[2]
    leading = ("disk.corner.lead_a", "disk.corner.lead_b")
    corners = [Rd.T @ (feature_world(world, catalogue[c])[0][0] - pd) for c in leading]
    inside = all(np.all(np.abs(c[:2] - centre[:2]) <= half[:2] + 1e-4) for c in corners)
    z = [c[2] for c in corners]
    return SeatError(1000 * float(z_lip - max(z)), 1000 * float(min(z) - (centre[2] + half[2])), bool(inside))


def oru_pose(world: World) -> tuple[np.ndarray, np.ndarray]:
    """Where the ORU truly is (for the grasp's meter)."""
    return world.body_pose("oru")


def grasp_error(world: World, joints: dict[str, float] | None, oru: tuple[np.ndarray, np.ndarray]) -> GraspError | None:
    """The true palm at the joints the remote reported at touchdown against the true handle of an ORU
    at ``oru`` (its pose before the grasp touched it); None without a touchdown."""
    if not joints:
        return None
    return measure_grasp(palm_at(true_calibration(world.model).kinematics, joints), oru)
