"""The checks before dispatch, as sentences (paper section 4: a feature specification that leads to a
singular system "should be detected and the feature specification rejected with an appropriate
explanation of the problem").

They are the executor's own checks run on the held images with the believed calibration (the remote
repeats them on its first cycle), and the ones only the ground can make: which body each picked feature
is on, from the model, so a goal that moves with the hand is refused before anything moves.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from servo.executor import MIN_CONDITIONING
from servo.guarded import InsertionPlan, measured_axis
from servo.operation import basics_under, goal_on_hand
from servo.operations import build_task
from servo.site import ARM_JOINTS, TWIST_FRAME
from servo.tasks import Measurement, Rig
from tracking.network import finite

if TYPE_CHECKING:
    from app.session.session import Check, Session


def check_operation(s: Session) -> list[Check]:
    from app.session.session import Check

    spec = s.spec()
    if isinstance(spec, str):
        return [Check("refuse", spec)]
    out = [Check("refuse", p) for p in spec.problems()]
    if out:
        return out
    out += [Check("warn", w) for w in spec.invariance_warnings()]
    out += [Check("warn", f"{f.name}: {f.note}") for f in s.features.values() if f.type == "midpoint"]
    if spec.kind == "approach":
        return out + [Check("ok", f"ready: {len(spec.features)} taught targets seen by {spec.rig[0]}")]
    out += _sides(s, spec)
    if any(c.level == "refuse" for c in out):
        return out
    if spec.kind == "grasp":  # one camera: its conditioning is the remote's first cycle's to judge
        return out + [Check("ok", f"ready: the grasp on {len(spec.features)} features in {spec.rig[0]}")]
    out += _insertion_geometry(s, spec) if spec.kind == "guarded-insertion" else _geometry(s, spec)
    if not any(c.level == "refuse" for c in out):
        out.append(
            Check(
                "ok",
                f"ready: {s.operation.kind} on {len(spec.features)} features, each tracked in both "
                "images and the task well posed",
            )
        )
    return out


def _sides(s: Session, spec) -> list[Check]:
    """Each role on the right side: the hand's on bodies that move with it, the goal's on bodies that
    do not (as the model knows them)."""
    from app.session.session import Check

    out = []
    by_name = s.features
    spec_features = {f.name: f for f in spec.features}
    for slot in s.operation.slots:
        for b in basics_under(s.roles[slot.role], spec_features):
            body = by_name[b].body
            if body is None:
                if by_name[b].type != "fixed":
                    out.append(
                        Check(
                            "warn",
                            f"{slot.role} ({b}, a {by_name[b].type}) has no counterpart in the model: "
                            "whether it moves with the hand is the operator's word",
                        )
                    )
                continue
            moves = s.model.moves_with_hand(body)
            if slot.side == "hand" and not moves:
                out.append(
                    Check(
                        "refuse",
                        f"{slot.role} ({b}) is on the {body}, which does not move with the hand: "
                        "the hand's features must be on the hand or what it holds",
                    )
                )
            if slot.side == "scene" and moves:
                out.append(Check("refuse", goal_on_hand(slot.role, b, body)))
    return out


def held_measurement(s: Session) -> tuple[Measurement, Rig, dict[str, float]]:
    """The operation's features on the held images, and the believed rig at the frames' joints."""
    a, b = s.rig
    m = Measurement()
    for f in s.features.values():
        va, vb = f.values[a], f.values[b]
        if f.kind == "point":
            pa, pb = finite(va.h), finite(vb.h)
            if pa is not None and pb is not None:
                m.points[f.name] = (pa, pb)
        else:
            m.lines[f.name] = (va.h, vb.h)
            if f.type == "line-through":  # judged through its two points, as the remote's measure has it
                m.through[f.name] = (f.of[0], f.of[1])
    joints = dict(s.frames.joints)
    cams = (s.believed.camera(a, joints), s.believed.camera(b, joints))
    kin = s.believed.kinematics
    return m, Rig(cams, (a, b), kin.carried_by(a, ARM_JOINTS)), joints


def _insertion_geometry(s: Session, spec) -> list[Check]:
    """The guarded insertion's axis as the remote will find it: L, Q and Q2 triangulated on the held
    images with the believed rig, the hand above Q along L."""
    from app.session.session import Check

    m, rig, joints = held_measurement(s)
    kin = s.believed.kinematics
    r = spec.roles
    got = measured_axis(rig, m, r, kin.point(kin.q(joints), TWIST_FRAME))
    if isinstance(got, str):
        return [Check("refuse", got)]
    plan = InsertionPlan.from_extra(spec.extra)
    tilt = float(np.degrees(np.arccos(min(1.0, abs(got.into[2])))))
    return [
        Check(
            "ok",
            f"the axis: {tilt:.1f} deg from the vertical as the believed cameras see it; the hand goes "
            f"{1000 * plan.centre_across_m:.1f} mm towards the cameras and {1000 * plan.centre_along_m:.1f} mm "
            f"towards {r['Q2']}, then {1000 * plan.travel_m:.0f} mm along L, stopping at "
            f"{plan.seat_force_n:g} N against it or {plan.force_limit_n:g} N any way",
        )
    ]


def _geometry(s: Session, spec) -> list[Check]:
    """The task's own checks on the held images (triangulation, satisfiability) and its conditioning."""
    from app.session.session import Check

    m, rig, joints = held_measurement(s)
    kin = s.believed.kinematics
    task = build_task(spec)
    why = task.check(m, rig)
    if why:
        return [Check("refuse", why)]
    origin = kin.point(kin.q(joints), TWIST_FRAME)
    J = task.jacobian(m, rig, origin)
    sigma = np.linalg.svd(J, compute_uv=False)
    if sigma[-1] < 1e-6 * sigma[0]:
        return [Check("refuse", "the features constrain fewer directions than the task needs (J is singular)")]
    if sigma[-1] < MIN_CONDITIONING * sigma[0]:
        return [
            Check(
                "refuse",
                f"the features hold one direction of the hand only weakly (1:{sigma[0] / sigma[-1]:.0f} "
                "against the strongest): pick features farther apart, or cameras farther apart",
            )
        ]
    used = set().union(*(basics_under(n, {f.name: f for f in spec.features}) for n in spec.roles.values()))
    return [
        Check(
            "ok",
            f"well conditioned: weakest direction 1:{sigma[0] / sigma[-1]:.0f} of the strongest, "
            f"on {len(used)} tracked features",
        )
    ]
