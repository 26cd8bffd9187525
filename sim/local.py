"""The local predictive model: the ground station's own MuJoCo instance of the nominal world.

It knows nothing of how the true world differs: objects stand where the nominal model puts them, its
robot is the believed robot (the believed kinematics' joint zeros and link lengths, its heads' mounts)
and its cameras stand where the believed calibration says they are (pose, focal length, principal
point), so its images are what the ground expects the remote to see. It runs the same executor
as the remote, on those images:

- preview: an operation run to its end from the current state, as fast as the CPU allows, then
  the state put back;
- prediction: every command is applied here at once, an uplink delay before the remote gets it, so
  the model's state at time t predicts the remote's at t + uplink delay;
- drift: when telemetry arrives, the prediction for its time stamp is compared with it, body by body
  through the believed kinematics (mm, degrees), and the model's robot is moved by the difference.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from servo.calibration import Calibration
from servo.executor import Executor, OperationResult
from servo.operation import TRACKED_FROM_FRAME, OperationSpec
from servo.site import Frame
from sim.link.ground import GroundLink
from sim.mj import mujoco
from sim.render import MJ_TO_CV, Renderer
from sim.site import SiteIO
from sim.world import ARM_JOINTS, HEADS, World

DRIFT_BODIES: tuple[str, ...] = ("link3", "link5", "palm", "tool_plate")
MIN_RATE_HZ, MAX_RATE_HZ = 4.0, 25.0  # the remote's loop rates the model follows


@dataclass(frozen=True)
class Drift:
    """Prediction against telemetry at one time stamp, per body: position (mm) and rotation (deg)."""

    time: float
    mm: dict[str, float]
    deg: dict[str, float]

    @property
    def max_mm(self) -> float:
        return max(self.mm.values())

    @property
    def max_deg(self) -> float:
        return max(self.deg.values())


@dataclass
class Preview:
    result: OperationResult
    joints: dict[str, float]  # where the arm ends
    path: list[list[float]] = field(default_factory=list)  # the palm's positions along the way (m)
    measured: object = None  # what the preview's ``measure`` read of the model's world at the end


def drift_between(believed: Calibration, a: dict[str, float], b: dict[str, float], t: float = 0.0) -> Drift:
    """How far apart the bodies are at joints ``a`` and ``b``, through the believed kinematics."""
    kin = believed.kinematics
    qa, qb = kin.q(a), kin.q(b)
    mm, deg = {}, {}
    for body in DRIFT_BODIES:
        pa, Ra = kin.frame_pose(qa, body, body=True)
        pb, Rb = kin.frame_pose(qb, body, body=True)
        mm[body] = 1000.0 * float(np.linalg.norm(pa - pb))
        deg[body] = float(np.degrees(np.linalg.norm(pin.log3(Ra @ Rb.T))))
    return Drift(t, mm, deg)


def place_believed_robot(model: mujoco.MjModel, believed: Calibration) -> None:
    """Give the model's robot the believed kinematics: each joint's body placed on its parent where the
    believed chain has it (its joint zero and link length errors, a head mount's error), so that the
    model's forward kinematics at any joints is the believed one. Bodies without a joint keep their
    place on their parent, as the believed chain keeps them."""
    kin = believed.kinematics
    pm = kin.model
    data = mujoco.MjData(model)
    q0 = kin.q({})
    for jid in range(1, pm.njoints):  # pinocchio's joints come parents first
        body = int(model.joint(pm.names[jid]).bodyid[0])
        mujoco.mj_kinematics(model, data)  # at zero joints, with the bodies before this one placed
        parent = int(model.body_parentid[body])
        pp, Rp = data.xpos[parent], data.xmat[parent].reshape(3, 3)
        pb, Rb = kin.frame_pose(q0, model.body(body).name, body=True)
        model.body_pos[body] = Rp.T @ (pb - pp)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, (Rp.T @ Rb).ravel())
        model.body_quat[body] = quat


def place_believed_cameras(model: mujoco.MjModel, believed: Calibration) -> dict[str, tuple[float, float]]:
    """Move the model's cameras to where ``believed`` puts them on their bodies; returns the principal
    point shifts (px) that rendering must add, since MuJoCo centres it."""
    kin = believed.kinematics
    q = kin.q({})
    shifts = {}
    for cam, intr in believed.intrinsics.items():
        c = model.camera(cam)
        parent = model.body(int(c.bodyid[0])).name
        pb, Rb = kin.frame_pose(q, parent, body=True)
        pc, Rc = kin.frame_pose(q, cam)  # OpenCV axes
        model.cam_pos[c.id] = Rb.T @ (pc - pb)
        mat = Rb.T @ Rc @ MJ_TO_CV
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, mat.ravel())
        model.cam_quat[c.id] = quat
        model.cam_fovy[c.id] = float(np.degrees(2.0 * np.arctan(0.5 * intr.height / intr.fy)))
        shifts[cam] = (intr.cx - (intr.width / 2 - 0.5), intr.cy - (intr.height / 2 - 0.5))
    return shifts


class LocalModel:
    def __init__(self, believed: Calibration, scenario: str = "home", uplink_delay_s: float = 0.0) -> None:
        self.believed = believed
        self.world = World()  # the nominal model: no world error
        place_believed_robot(self.world.model, believed)
        self.world.reset(scenario)  # the state again, on the believed robot
        shifts = place_believed_cameras(self.world.model, believed)
        # Without multisampling: half a frame's cost in software, the model's pair rendered each cycle
        # of every prediction beside the remote's own. Its targets are found within hundredths of a
        # pixel of where they are with it; its edges come a few tenths rougher (measured by the
        # prediction's drift from the remote, in docs/benchmarks.md).
        self.renderer = Renderer(self.world.model, principal_shift=shifts, multisample=False)
        self.site = SiteIO(self.world, self.renderer, believed)
        self.executor = self._executor()
        self.dt = self.executor.dt
        self.uplink_delay_s = uplink_delay_s
        self.history: deque[tuple[float, np.ndarray]] = deque(maxlen=2000)
        self.drifts: deque[Drift] = deque(maxlen=2000)
        self.last_result: OperationResult | None = None
        self.last_joints: dict[str, float] | None = None
        self._compared: float | None = None
        self.resync_rad = 1e-5
        self.synced = False
        self.image_every = 10  # cycles between predicted images for the operator (2.5 Hz at 25 Hz)
        self.last_image: np.ndarray | None = None
        self._cycles = 0

    def close(self) -> None:
        self.renderer.close()

    def reset(self, scenario: str) -> None:
        """The model in another scene: nothing predicted carries over; it re-syncs on the next telemetry."""
        self.executor.abort("the scene changed")
        self.world.reset(scenario)
        self.history.clear()
        self.synced = False

    def set_rate(self, hz: float) -> None:
        """Predict at the control rate the remote reports it sustains: its cycles, not ours, shape the
        path (a slower loop holds each command longer and bounds each step's motion by it)."""
        self.dt = self.executor.dt = 1.0 / float(np.clip(hz, MIN_RATE_HZ, MAX_RATE_HZ))

    # -- state ----------------------------------------------------------------------------------------
    def sync(self, joints: dict[str, float]) -> None:
        """Put the robot where the joints say (telemetry, or the known start), at rest."""
        self.world.place_arm(np.array([joints[j] for j in ARM_JOINTS]))
        for head, (pan, tilt) in HEADS.items():
            if pan in joints and tilt in joints:
                self.world.place_head(head, joints[pan], joints[tilt])

    def joints(self) -> dict[str, float]:
        return self.site.encoders()

    # -- the graphics model, as the operator picks from it ------------------------------------------
    def moves_with_hand(self, body: str) -> bool:
        return self.world.moves_with_hand(body)

    def body_pose_at(self, body: str, joints: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """Where the model has ``body`` with the robot at ``joints`` (an image's encoders): a body the
        hand carries goes with the believed kinematics, the rest stands where the model registers it."""
        p, R = self.world.body_pose(body)
        if not self.world.moves_with_hand(body):
            return p, R
        pm, Rm = self.world.body_pose("palm")
        kin = self.believed.kinematics
        pj, Rj = kin.frame_pose(kin.q(joints), "palm", body=True)
        Rrel, prel = Rm.T @ R, Rm.T @ (p - pm)
        return pj + Rj @ prel, Rj @ Rrel

    def _executor(self, rate_hz: float = 25.0) -> Executor:
        """An executor on the model's site that has only what its trackers read drawn each cycle."""
        ex = Executor(self.site, rate_hz)
        ex.draws_regions = True
        return ex

    def capture(self, cameras: tuple[str, ...]) -> dict[str, Frame]:
        """The model's own images now, as the preview's executor will see them."""
        return self.site.capture(cameras)

    # -- preview --------------------------------------------------------------------------------------
    def preview(
        self,
        spec: OperationSpec,
        between: Callable[[], None] | None = None,
        rate_hz: float | None = None,
        history: list[dict[str, Frame]] | None = None,
        measure: Callable[[World], object] | None = None,
    ) -> Preview:
        """Run ``spec`` to its end on the model now, as fast as it goes, and put the state back.

        ``between`` runs after every cycle: the ground station keeps its link alive with it. A lower
        ``rate_hz`` than the remote's runs fewer, longer cycles: faster than real time on a CPU that
        needs most of a remote cycle to render and track, at the price of a coarser path. Features
        picked on an image must be picked on the model's own (``history``: the frame from
        :meth:`capture` they were picked on); ``measure`` reads the model's world at the end, before
        its state is put back (the preview's own task error)."""
        if history is None and any(isinstance(f, TRACKED_FROM_FRAME) for f in spec.features):
            r = OperationResult(
                spec.kind,
                "rejected",
                "features clicked on the remote's images have no counterpart in the model's own; "
                "the preview cannot follow them",
            )
            return Preview(r, self.joints())
        saved = self.world.get_state()
        ex = self.executor if rate_hz is None else self._executor(rate_hz)
        try:
            path = []
            done = ex.begin(spec, history or ())
            while done is None:
                done = ex.cycle()
                path.append(self.world.body_pose("palm")[0].tolist())
                if between is not None:
                    between()
                if done is None:
                    self.site.advance(ex.dt)
            out = Preview(done, self.joints(), path)
            if measure is not None:
                out.measured = measure(self.world)
            return out
        finally:
            self.world.set_state(saved)

    # -- prediction -----------------------------------------------------------------------------------
    def dispatch(self, spec: OperationSpec, history: list[dict[str, Frame]] | None = None) -> OperationResult | None:
        """Start predicting ``spec`` (the remote will begin it an uplink delay from now); features
        picked on images need the model's own frame they were translated to (``history``)."""
        if history is None and any(isinstance(f, TRACKED_FROM_FRAME) for f in spec.features):
            return None  # nothing to predict it with; the model holds still
        return self.executor.begin(spec, history or ())

    def abort(self, reason: str = "aborted by the operator") -> None:
        r = self.executor.abort(reason)
        if r is not None:
            self.last_result, self.last_joints = r, self.joints()

    def step(self, ground: GroundLink | None = None, now: float | None = None) -> None:
        """One control cycle of the model, then the comparison with any telemetry that arrived."""
        now = now if now is not None else (ground.clock.now() if ground is not None else self.world.time)
        if not self.synced and ground is not None and ground.telemetry is not None:
            # the first word from the remote: start from where it is (a downlink delay ago)
            self.sync(ground.telemetry["joints"])
            self.synced = True
            self._compared = ground.telemetry_sent
            self.history.clear()
        if self.executor.running:
            r = self.executor.cycle()
            if r is not None:
                self.last_result, self.last_joints = r, self.joints()
        self.site.advance(self.dt)
        self.history.append((now, self.world.arm_q))
        self._cycles += 1
        if self._cycles % self.image_every == 0:
            self.last_image = self.renderer.render(self.world.data, "ext_left")
        if ground is not None and ground.telemetry is not None and ground.telemetry_sent != self._compared:
            self._compared = ground.telemetry_sent
            self.compare(ground.telemetry["joints"], ground.telemetry_sent)

    def predicted(self, remote_time: float) -> np.ndarray | None:
        """The arm joints the model predicts the remote had at ``remote_time`` (link clock)."""
        t = remote_time - self.uplink_delay_s
        if not self.history or t < self.history[0][0]:
            return None
        times = np.array([h[0] for h in self.history])
        i = int(np.searchsorted(times, t))
        if i >= len(times):
            return self.history[-1][1]
        if i == 0:
            return self.history[0][1]
        (t0, q0), (t1, q1) = self.history[i - 1], self.history[i]
        w = (t - t0) / (t1 - t0) if t1 > t0 else 1.0
        return q0 + w * (q1 - q0)

    def compare(self, remote_joints: dict[str, float], remote_time: float) -> Drift | None:
        """Drift of the prediction against the remote at ``remote_time``; then re-sync the robot."""
        q_pred = self.predicted(remote_time)
        if q_pred is None:
            return None
        pred = dict(remote_joints)
        pred.update(zip(ARM_JOINTS, q_pred.tolist(), strict=True))
        d = drift_between(self.believed, pred, remote_joints, remote_time)
        self.drifts.append(d)
        dq = np.array([remote_joints[j] for j in ARM_JOINTS]) - q_pred
        # a running prediction is a closed loop on the model's own images: moving its arm under it
        # would jolt the wrist and change its plan, so it is compared but re-synced when it ends
        if np.abs(dq).max() > self.resync_rad and not self.executor.running:
            self._resync(dq, remote_time - self.uplink_delay_s)
        return d

    def _resync(self, dq: np.ndarray, since: float) -> None:
        """Move the model's robot by the prediction's error, and its remembered path since then."""
        cmd = self.world.arm_command.copy()
        lo, hi = self.world.position_limits
        self.world.place_arm(np.clip(self.world.arm_q + dq, lo, hi))
        self.world.arm_command[:] = cmd  # a running prediction keeps its command
        self.history = deque(((t, q + dq if t >= since else q) for t, q in self.history), maxlen=self.history.maxlen)
