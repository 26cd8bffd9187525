"""`teleservo demo oru --headless`: the ORU grasp (paper 3.3.1, fig. 5) played by a simulated operator,
through the link, both sites on one simulated clock as in `teleservo run`.

The operator first sends the hand above where the model has the ORU (joint targets, solved with the
believed kinematics on the nominal model); then clicks the four edges of the grasp in the left palm
image that came down: the left fingertip's front edge (the horizon H) and its inner edge (their meet
is P2), l1's edge (L) and l2's edge (their meet is P1). The grasp goes up the link; the operator holds
the approach input down (a velocity command renewed every second, so it stops within two when he lets
go); the remote servoes, takes the attitude from the rangefinders, touches down, closes and lifts on its
own. The report's grasp error is the true palm at touchdown against the true handle.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from app.session import Reply
from app.session.run import ScriptedSession
from app.session.script import OperatorInput, Script, ScriptOperation
from app.session.truth import OperatorEye, grasp_error, oru_pose
from servo.grasp import GraspPlan
from servo.kinematics import Kinematics, solve_ik
from servo.site import ARM_JOINTS

if TYPE_CHECKING:
    from sim.local import LocalModel

# the world: the ORU off its modelled pose by 20 mm and 5 degrees (the drive too, out of view)
ORU_WORLD = {"scene": "oru", "object_mm": 20.0, "object_deg": 5.0}
ORU_WORLD_ERROR = "20,5,0,0"
GRASP_MM, GRASP_DEG = 1.0, 1.0  # the bound on the grasp at touchdown
CAMERA = "palm_left"
START_HEIGHT_M = 0.13  # the fingertips above the ORU's top, as the model has it
APPROACH_M_S = 0.02  # the operator's approach input, held down
TIMEOUT_S = 60.0
# where a centred grasp puts the palm on the ORU's own axes: the gap centre on the top under the handle
GRASP_POINT = np.array([0.0, 0.0, 0.0702])
GAP_CENTRE = np.array([0.0, 0.0, 0.1])


# What the guided mode asks for, in order: the pick's name, the model feature the simulated operator
# looks for, and where along it he clicks first (further along if the page refuses the first place).
STEPS: tuple[tuple[str, str, str, tuple[float, ...]], ...] = (
    (
        "h",
        "gripper.finger_l.tip_edge",
        "click the left fingertip's front edge near its inner corner: the fingertips' horizon H",
        (0.45, 0.6),
    ),
    (
        "f",
        "gripper.finger_l.inner_edge",
        "click the left finger's inner edge just below the tip: it meets H at the gap's edge P2",
        (0.7, 0.5, 0.3, 0.85),
    ),
    (
        "l1",
        "oru.marking.l1_edge",
        "click the lower edge of the marking l1 between the finger and the handle: it goes onto H",
        (0.32, 0.28, 0.36),
    ),
    (
        "l2",
        "oru.marking.l2_edge",
        "click the right edge of the marking l2 in front of the fingertips: it meets l1 at P1, which goes onto P2",
        (0.2, 0.15, 0.25),
    ),
)


def start_joints(
    local: LocalModel,
    kin: Kinematics,
    joints: dict[str, float],
    rng: np.random.Generator | None = None,
    height_m: float = START_HEIGHT_M,
) -> np.ndarray | None:
    """Where the operator sends the hand first: START_HEIGHT_M above the ORU as the ground's model has it
    (the local model's nominal world, never the remote's), solved with the believed kinematics from the
    arm's ``joints`` now; with ``rng``, up to 10 mm aside, turned up to 5 degrees and tilted 2-4 (a
    start drawn per seed). At ``height_m`` 0 it is the grasp itself as the model has it: the peer's goal."""
    po, Ro = local.world.body_pose("oru")
    q0 = np.array([joints[j] for j in ARM_JOINTS])
    _, R_now = kin.frame_pose(kin.q(joints), "palm")
    R = np.column_stack([Ro[:, 1], Ro[:, 0], -Ro[:, 2]])
    if R[:, 0] @ R_now[:, 0] < 0:
        R = np.column_stack([-R[:, 0], -R[:, 1], R[:, 2]])
    p = po + Ro @ GRASP_POINT - R @ GAP_CENTRE - height_m * R[:, 2]
    if rng is not None:
        a = rng.uniform(0, 2 * np.pi)
        tilt = np.radians(rng.uniform(2.0, 4.0)) * np.array([np.cos(a), np.sin(a), 0.0])
        p = p + R @ np.r_[rng.uniform(-0.01, 0.01, 2), 0.0]
        R = R @ pin.exp3(tilt + np.r_[0.0, 0.0, np.radians(rng.uniform(-5.0, 5.0))])
    return solve_ik(kin, q0, "palm", p, R, ARM_JOINTS)


def _move_to(runner: ScriptedSession, q: np.ndarray, timeout_s: float = 30.0) -> str:
    """Joint targets up the link to the start; a sentence if the arm did not get there."""
    there, note, _ = runner.move_joints(q, timeout_s)
    return "" if there else note or f"the arm did not reach the start above the ORU within {timeout_s:.0f} s"


def pick(runner: ScriptedSession, eye: OperatorEye) -> tuple[int, str]:
    """The grasp built as the page's guide builds it (``app.demo.guide.OruGuide``), on the left palm image
    that came down: each edge clicked (again further along when the session refuses it), then the two
    meets and the roles. How many clicks it took, and the last refusal (empty when it is built)."""
    from app.demo.guide import OruGuide  # the guide reads this module's steps

    s, guide = runner.session, OruGuide()
    frames = runner.frames(("palm_left", "palm_right"))
    got = guide.start(s, frames)
    if not got.ok:
        return 0, got.text
    from app.demo.guide import STROKE_SPAN, look

    n = 0
    while (st := guide.step(s)) is not None:
        name, label, _, places = st
        why = ""
        for t in places:
            n += 1
            r = guide.click(s, CAMERA, *eye.click(label, CAMERA, along=t), frames.index)
            ok, more = look(s, eye, label, CAMERA, r)
            n += more
            lit = (s.features[name].picks[CAMERA] if name in s.features else None) or (
                r.alternatives[0].snapped if r.alternatives else None
            )
            if not ok and eye.beside(label, CAMERA, lit):  # the edge beside the one meant: stroked along it
                if name in s.features:
                    s.undo()
                    n += 1
                a, b = eye.click(label, CAMERA, t - STROKE_SPAN), eye.click(label, CAMERA, t + STROKE_SPAN)
                r = guide.click(s, CAMERA, *a, frames.index, to=b)
                ok, more = look(s, eye, label, CAMERA, r)
                n += 1 + more
            if ok:
                break
            if name in s.features:
                s.undo()
                n += 1
                r = Reply(False, f"{name} snapped to another edge than the one meant")
            why = r.text
        else:
            return n, f"{name}: {why}"
    got = guide.build(s)
    return n, "" if got.ok else got.text


def approach_input(seconds: float) -> list[OperatorInput]:
    """The operator's approach input held down: a velocity renewed every second, good for two, so it
    stops within two when he lets go (and the remote drops it when the grasp ends)."""
    down = (0.0, 0.0, -APPROACH_M_S, 0.0, 0.0, 0.0)
    return [OperatorInput(float(k), 2.0, down) for k in range(round(seconds))]


def run_oru(
    seed: int = 1,
    delay_s: float = 3.0,
    log: Callable[[str], None] = print,
    jitter_s: float = 0.0,
    loss: float = 0.0,
    pace: bool = True,
    world: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The ORU grasp, headless: the report (JSON-ready data). ``jitter_s`` and ``loss`` impair the link
    each way; ``pace``: the operator takes a person's few seconds a click (the link's time runs on).
    ``clicks`` counts every click and every move of the hand to a new start; ``hand_restarts`` those.
    ``world``: a script's ``[world]`` keys over the demo's own (calibration_scale, object_mm, ...)."""
    link = {"delay_s": delay_s, "jitter_s": jitter_s, "loss": loss}
    script = Script(Path("<demo oru>"), {**ORU_WORLD, **(world or {}), "seed": seed}, link, [])
    runner = ScriptedSession(script, log)
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"seed": seed, "held": False}
    try:
        eye = OperatorEye(
            runner.truth.world, runner.catalogue, seed, jitter_px=1.0, pace=runner.sites.run_for if pace else None
        )
        log(f"ORU grasp, seed {seed}, {delay_s:g} s each way")
        runner.frames(("palm_left", "palm_right"))  # telemetry is in: where the arm is
        starts, n, why = 0, 0, ""
        for _ in range(5):
            starts += 1
            q = start_joints(runner.local, runner.believed.kinematics, runner.sites.ground.telemetry["joints"], rng)
            why = "the start above the ORU is out of the arm's reach" if q is None else _move_to(runner, q)
            if why:
                log(f"  start not reached: {why}")
                continue
            runner.sites.run_for(runner.link.downlink.delay_s + 1.0)  # images of the hand at rest come down
            took, why = pick(runner, eye)
            n += took + (starts > 1)  # a move of the hand to a new start is one more gesture
            if not why:
                break
            log(f"  picks refused ({why}): the operator moves the hand and picks again")
        else:
            return out | {"status": "rejected", "reason": why, "clicks": n, "hand_restarts": starts - 1}
        out["hand_restarts"] = starts - 1
        log(f"  picked in {n} clicks ({starts - 1} hand restarts, {eye.thought_s:.0f} s of the operator's time)")
        oru0 = oru_pose(runner.truth.world)
        # the peer, look-then-move: the hand sent open loop to the grasp where the model has the handle
        # (believed kinematics, nominal ORU), measured where it would truly touch down
        joints = dict(runner.sites.ground.telemetry["joints"])
        q_peer = start_joints(runner.local, runner.believed.kinematics, joints, height_m=0.0)
        at = None if q_peer is None else joints | dict(zip(ARM_JOINTS, q_peer.tolist(), strict=True))
        peer = None if at is None else grasp_error(runner.truth.world, at, oru0)
        t0 = runner.sites.clock.now()
        op = ScriptOperation(
            "grasp", 0, preview=False, options={"timeout_s": TIMEOUT_S}, operator=approach_input(TIMEOUT_S)
        )
        rep = runner.run_operation(op, built=True)
        if rep.status == "rejected" and not rep.remote:
            return out | {"status": "rejected", "reason": rep.reason, "clicks": n, "hand_restarts": starts - 1}
        measured = rep.remote.get("measured", {})
        elapsed = runner.sites.clock.now() - runner.link.downlink.delay_s - t0
        err = grasp_error(runner.truth.world, measured.get("touchdown_joints"), oru0)
        lifted = 1000 * float(oru_pose(runner.truth.world)[0][2] - oru0[0][2])
        held = rep.status == "converged" and lifted > 0.8 * 1000 * GraspPlan().lift_m
        log(
            f"  {rep.status}{': ' + rep.reason if rep.reason else ''}; "
            + (f"at touchdown {err.mm:.2f} mm and {err.angle_deg:.2f} deg off the handle; " if err else "")
            + f"the ORU {lifted:.0f} mm up"
        )
        out.update(
            status=rep.status,
            reason=rep.reason,
            clicks=n,
            held=held,
            grasp=(asdict(err) | {"mm": err.mm}) if err else None,
            lifted_mm=lifted,
            peak_force_n=measured.get("peak_force_n"),
            take_over_range_mm=measured.get("take_over_range_mm"),
            remote_sim_time_s=rep.remote.get("sim_time_s"),
            look_then_move_grasp=(asdict(peer) | {"mm": peer.mm}) if peer else None,
            time_s=elapsed if held else None,
            world=runner.truth.error.summary(),
        )
        return out
    finally:
        runner.close()
