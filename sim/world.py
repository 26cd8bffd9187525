"""A MuJoCo instance of the workcell: physics, joint-velocity commands with limits, state and sensors.

A World is the truth of the site it runs on. On the remote site it is the true world (with a
:class:`sim.world_error.WorldError` applied); on the ground station it is the nominal predictive
model. Controllers never hold a World: they see a :class:`sim.site.SiteIO`, the
:class:`servo.site.Site` that the executor takes.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from servo.site import ARM_JOINTS, CommandReport, LimitEvent, Sensors
from sim.assets import load_model
from sim.mj import mujoco
from sim.scenarios import DiskHolder, scenario

if TYPE_CHECKING:
    from sim.world_error import WorldError

HEADS: dict[str, tuple[str, str]] = {
    "left": ("head_l_pan", "head_l_tilt"),
    "right": ("head_r_pan", "head_r_tilt"),
}
HEAD_JOINTS: tuple[str, ...] = tuple(j for pair in HEADS.values() for j in pair)
FINGER_JOINTS: tuple[str, ...] = ("finger_l", "finger_r")
RANGEFINDERS: tuple[str, ...] = ("rf_l_front", "rf_l_back", "rf_r_front", "rf_r_back")

_HOLD_GAIN = 20.0  # 1/s: a held joint 1 mrad off is sent back at 20 mrad/s
# a stopped arm this slow is at rest, and its brake holds it; one that a payload sags (the ORU's at 0.004
# rad/s) is held where it is a moment after the stop
_AT_REST_RAD_S = 1e-3
_BRAKE_AFTER_S = 0.2
# Approaching a position limit, the allowed speed toward it shrinks in proportion to the distance left,
# so a joint brakes to rest at the limit instead of hitting the hard stop.
_LIMIT_BRAKE_S = 0.05


@dataclass
class WorldState:
    """Everything needed to put a World back exactly where it was."""

    time: float
    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    ctrl: np.ndarray
    eq_active: np.ndarray
    arm_command: np.ndarray
    disk_holder: DiskHolder


@dataclass
class _Limits:
    lower: np.ndarray
    upper: np.ndarray
    speed: np.ndarray


class World:
    """The workcell simulated in MuJoCo."""

    def __init__(self, error: WorldError | None = None, model: mujoco.MjModel | None = None) -> None:
        self.model = model if model is not None else load_model()
        self.error = error
        if error is not None:
            error.apply(self.model)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._arm_jnt = np.array([m.joint(j).id for j in ARM_JOINTS])
        self._arm_qadr = m.jnt_qposadr[self._arm_jnt]
        self._arm_dadr = m.jnt_dofadr[self._arm_jnt]
        self._arm_act = np.array([m.actuator(j).id for j in ARM_JOINTS])
        self._limits = _Limits(
            lower=m.jnt_range[self._arm_jnt, 0].copy(),
            upper=m.jnt_range[self._arm_jnt, 1].copy(),
            speed=m.actuator_ctrlrange[self._arm_act, 1].copy(),
        )
        self._gripper_act = m.actuator("gripper").id
        self._head_act = {j: m.actuator(j).id for j in HEAD_JOINTS}
        self._weld = {"gripper": m.equality("disk_in_gripper").id, "rack": m.equality("disk_in_rack").id}
        self._disk_qadr = m.jnt_qposadr[m.joint("disk").id]
        self._disk_dadr = m.jnt_dofadr[m.joint("disk").id]
        self.arm_command = np.zeros(len(ARM_JOINTS))
        self._hold: np.ndarray | None = None  # joints a stop holds (None: the command runs)
        self._braking: float | None = None  # when a stop came, while the arm is not yet held
        self.disk_holder: DiskHolder = "rack"
        self._under_palm: dict[str, bool] = {}  # the body tree's answer, once per body (it never changes)
        self.events: deque[LimitEvent] = deque(maxlen=200)
        self._active_position_stops: set[str] = set()
        self.reset("home")

    # --- scenario and state -------------------------------------------------------------------
    def reset(self, name: str = "home", seed: int | None = None, jitter_deg: float = 0.0) -> None:
        """Put the cell in a named start state; with a seed, jitter the arm joints by up to jitter_deg."""
        sc = scenario(name)
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, m.key(sc.name).id)
        if seed is not None and jitter_deg > 0:
            rng = np.random.default_rng(seed)
            d.qpos[self._arm_qadr] += np.radians(rng.uniform(-jitter_deg, jitter_deg, len(ARM_JOINTS)))
        self.arm_command[:] = 0.0
        d.ctrl[self._arm_act] = 0.0
        self._hold, self._braking = d.qpos[self._arm_qadr].copy(), None
        self.events.clear()
        self._active_position_stops.clear()
        self._hold_disk(sc.disk_holder)

    def _hold_disk(self, holder: DiskHolder) -> None:
        """Activate one weld and place the disk exactly where it requires, so nothing jumps."""
        m, d = self.model, self.data
        for name, eq in self._weld.items():
            d.eq_active[eq] = name == holder
        self.disk_holder = holder
        eq = self._weld[holder]
        mujoco.mj_kinematics(m, d)
        parent = m.eq_obj1id[eq]
        rel_pos, rel_quat = m.eq_data[eq, 3:6], m.eq_data[eq, 6:10]
        pos = d.xpos[parent] + d.xmat[parent].reshape(3, 3) @ rel_pos
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, d.xquat[parent], rel_quat)
        d.qpos[self._disk_qadr : self._disk_qadr + 3] = pos
        d.qpos[self._disk_qadr + 3 : self._disk_qadr + 7] = quat
        d.qvel[self._disk_dadr : self._disk_dadr + 6] = 0.0
        mujoco.mj_forward(m, d)

    def place_arm(self, q: np.ndarray) -> None:
        """Put the arm at joint positions (order ARM_JOINTS), at rest, the disk held where it is held."""
        q = np.asarray(q, dtype=float).reshape(len(ARM_JOINTS))
        lo, hi = self._limits.lower, self._limits.upper
        if np.any(q < lo) or np.any(q > hi):
            bad = [ARM_JOINTS[i] for i in np.flatnonzero((q < lo) | (q > hi))]
            raise ValueError(f"joint positions outside their limits: {', '.join(bad)}")
        self.data.qpos[self._arm_qadr] = q
        self.data.qvel[self._arm_dadr] = 0.0
        self.arm_command[:] = 0.0
        self._hold, self._braking = q.copy(), None
        self._hold_disk(self.disk_holder)

    def place_head(self, head: str, pan_rad: float, tilt_rad: float) -> None:
        """Put a pan-tilt head at an aim at once (and hold it there), as if it had been aimed and settled."""
        m, d = self.model, self.data
        self.aim_head(head, pan_rad, tilt_rad)
        for joint in HEADS[head]:
            d.qpos[m.jnt_qposadr[m.joint(joint).id]] = d.ctrl[self._head_act[joint]]
            d.qvel[m.jnt_dofadr[m.joint(joint).id]] = 0.0
        mujoco.mj_forward(m, d)

    def get_state(self) -> WorldState:
        d = self.data
        return WorldState(
            time=float(d.time),
            qpos=d.qpos.copy(),
            qvel=d.qvel.copy(),
            act=d.act.copy(),
            ctrl=d.ctrl.copy(),
            eq_active=d.eq_active.copy(),
            arm_command=self.arm_command.copy(),
            disk_holder=self.disk_holder,
        )

    def set_state(self, s: WorldState) -> None:
        d = self.data
        d.time = s.time
        d.qpos[:] = s.qpos
        d.qvel[:] = s.qvel
        d.act[:] = s.act
        d.ctrl[:] = s.ctrl
        d.eq_active[:] = s.eq_active
        self.arm_command[:] = s.arm_command
        self._hold = None if np.any(s.arm_command) else d.qpos[self._arm_qadr].copy()
        self._braking = None
        self.disk_holder = s.disk_holder
        mujoco.mj_forward(self.model, d)

    # --- commands --------------------------------------------------------------------------------
    def command_joint_velocity(self, qdot: np.ndarray) -> CommandReport:
        """Set the arm's joint-velocity command (rad/s, order ARM_JOINTS), clipped to the speed limits.

        The command holds until the next one. Position limits are enforced at every physics step.
        """
        req = np.asarray(qdot, dtype=float).reshape(len(ARM_JOINTS))
        if not np.all(np.isfinite(req)):
            raise ValueError("joint-velocity command contains NaN or infinity")
        lim = self._limits.speed
        applied = np.clip(req, -lim, lim)
        events = tuple(
            LimitEvent(self.time, ARM_JOINTS[i], "speed", float(req[i]), float(applied[i]), float(lim[i]))
            for i in np.flatnonzero(applied != req)
        )
        self.events.extend(events)
        self.arm_command[:] = applied
        self._hold, self._braking = None, None
        return CommandReport(req, applied, events)

    def stop(self) -> None:
        """Zero joint velocity, and hold the joints where the arm comes to rest: the safe state (a brake)."""
        self.arm_command[:] = 0.0
        self._hold = None
        self._braking = self.time

    def set_gripper(self, opening_m: float) -> None:
        """Per-finger opening in metres (0 = closed on a 3 mm disk, 0.04 = fully open)."""
        lo, hi = self.model.actuator_ctrlrange[self._gripper_act]
        self.data.ctrl[self._gripper_act] = float(np.clip(opening_m, lo, hi))

    def aim_head(self, head: str, pan_rad: float, tilt_rad: float) -> None:
        """Command a pan-tilt head ("left" or "right"); zero looks at the workspace centre."""
        for joint, value in zip(HEADS[head], (pan_rad, tilt_rad), strict=True):
            act = self._head_act[joint]
            lo, hi = self.model.actuator_ctrlrange[act]
            self.data.ctrl[act] = float(np.clip(value, lo, hi))

    # --- stepping --------------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance physics n steps, braking any joint commanded into a position limit."""
        m, d = self.model, self.data
        for _ in range(n):
            q = d.qpos[self._arm_qadr]
            up = np.maximum(0.0, (self._limits.upper - q) / _LIMIT_BRAKE_S)
            down = np.minimum(0.0, (self._limits.lower - q) / _LIMIT_BRAKE_S)
            # a stopped arm holds its joints: a velocity servo alone sags under a load (2 mm/s with the
            # ORU in the hand), so the hold commands the speed back to where it stopped
            if self._braking is not None and (
                np.abs(d.qvel[self._arm_dadr]).max() < _AT_REST_RAD_S or d.time - self._braking > _BRAKE_AFTER_S
            ):
                self._hold, self._braking = q.copy(), None
            cmd = self.arm_command if self._hold is None else -_HOLD_GAIN * (q - self._hold)
            ctrl = np.clip(cmd, down, up)
            self._note_position_stops(ctrl)
            d.ctrl[self._arm_act] = ctrl
            mujoco.mj_step(m, d)

    def _note_position_stops(self, ctrl: np.ndarray) -> None:
        # Report a stop once when it begins, not at every step it lasts.
        cmd = self.arm_command
        braked = np.abs(ctrl - cmd) > 1e-9
        for i, name in enumerate(ARM_JOINTS):
            if braked[i] and abs(ctrl[i]) < 0.5 * abs(cmd[i]):
                if name not in self._active_position_stops:
                    limit = self._limits.upper[i] if cmd[i] > 0 else self._limits.lower[i]
                    self.events.append(
                        LimitEvent(self.time, name, "position", float(cmd[i]), float(ctrl[i]), float(limit))
                    )
                    self._active_position_stops.add(name)
            else:
                self._active_position_stops.discard(name)

    # --- readings --------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def speed_limits(self) -> np.ndarray:
        return self._limits.speed.copy()

    @property
    def position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return self._limits.lower.copy(), self._limits.upper.copy()

    def joint_positions(self, names: tuple[str, ...] | list[str]) -> np.ndarray:
        m = self.model
        return np.array([self.data.qpos[m.jnt_qposadr[m.joint(n).id]] for n in names])

    @property
    def arm_q(self) -> np.ndarray:
        return self.data.qpos[self._arm_qadr].copy()

    @property
    def arm_qdot(self) -> np.ndarray:
        return self.data.qvel[self._arm_dadr].copy()

    def sensors(self) -> Sensors:
        d = self.data
        return Sensors(
            wrist_force=d.sensor("wrist_force").data.copy(),
            wrist_torque=d.sensor("wrist_torque").data.copy(),
            ranges={r: float(d.sensor(r).data[0]) for r in RANGEFINDERS},
        )

    def arm_contacts(self) -> list[tuple[str, str]]:
        """Geom pairs in contact where one belongs to the arm (its base and everything it carries)
        and the other does not, as the state stands now: (the other's geom, the arm's)."""
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        base = m.body("base").id

        def on_arm(b: int) -> bool:
            if self.disk_holder == "gripper" and b == m.body("disk").id:
                return True
            while b > 0:
                if b == base:
                    return True
                b = m.body_parentid[b]
            return False

        out = []
        for c in d.contact[: d.ncon]:
            g1, g2 = (c.geom1, c.geom2) if on_arm(m.geom_bodyid[c.geom2]) else (c.geom2, c.geom1)
            if on_arm(m.geom_bodyid[g2]) and not on_arm(m.geom_bodyid[g1]):
                out.append((m.geom(g1).name, m.geom(g2).name))  # (what it touches, the arm's)
        return out

    def moves_with_hand(self, name: str) -> bool:
        """Whether a body moves with the hand: the palm, what it carries, and the disk while held."""
        if name == "disk" and self.disk_holder == "gripper":
            return True
        if name not in self._under_palm:
            m = self.model
            b, palm = m.body(name).id, m.body("palm").id
            while b > 0 and b != palm:
                b = m.body_parentid[b]
            self._under_palm[name] = b == palm
        return self._under_palm[name]

    def body_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix of a body frame."""
        b = self.data.body(name)
        return b.xpos.copy(), b.xmat.reshape(3, 3).copy()

    def site_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        s = self.data.site(name)
        return s.xpos.copy(), s.xmat.reshape(3, 3).copy()
