"""The operation re-picked on the local model's own images, for the preview and the prediction.

The model renders the nominal world through the believed cameras, so a feature picked on the remote's
images is not where the operator clicked in the model's: each is found again in the model's images by
what it is (a target by its identity, a corner or an edge by its model label), and the constructions
are built again on them. A feature the model does not know (a textured spot) has no counterpart there.
"""

from __future__ import annotations

from app.session.session import FrameSet, Session
from servo.operation import OperationSpec


def model_spec(s: Session, frames: FrameSet, **options) -> OperationSpec | str:
    """The session's operation as the local model's executor would see it on ``frames``; or why not."""
    m = Session(s.believed, s.catalogue, s.model, s.scene)
    m.goal_image = s.model_goal_image or s.goal_image
    got = m.begin(s.operation.kind, frames, s.epipolar)
    if not got.ok:
        return got.text
    for name, f in s.features.items():
        if name in m.features:
            continue
        if f.picks:
            if f.type == "fixed":
                a, b = m.rig
                r = m.pick(a, *f.picks[a].uv, type="fixed", name=name)
                r = m.pick(b, *f.picks[b].uv, type="fixed") if r.ok else r
            elif f.label is not None:
                r = m.pick_label(f.label, name)
            else:
                return f"{name} (a {f.type} with no model counterpart) cannot be found in the model's images"
        else:
            r = m.construct(f.type, f.of, name)
        if not r.ok:
            return f"in the model's images: {r.text}"
    for role, name in s.roles.items():
        if m.roles.get(role) != name:
            m.assign(role, name)
    return m.spec(**options)
