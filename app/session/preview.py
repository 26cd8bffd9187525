"""The operation re-picked on the local model's own images, for the preview and the prediction.

The model renders the nominal world through the believed cameras, so a feature picked on the remote's
images is not where the operator clicked in the model's: each is found again in the model's images by
what it is (a target by its identity, a corner or an edge by its model label), and the constructions
are built again on them. A feature the model does not know (a textured spot) has no counterpart there.
"""

from __future__ import annotations

from app.session.session import FrameSet, Session
from servo.operation import OperationSpec
from servo.site import Frame
from sim.local import LocalModel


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
            # by its model label where it has one (a fixed point kept from an earlier operation too: the
            # model's images show it elsewhere); a fixed point of no model feature at its pixels
            r = m.pick_label(f.label, name) if f.label is not None else None
            if (r is None or not r.ok) and f.type == "fixed":
                a, b = m.rig
                r = m.pick(a, *f.picks[a].uv, type="fixed", name=name)
                r = m.pick(b, *f.picks[b].uv, type="fixed") if r.ok else r
            elif r is None:
                return f"{name} (a {f.type} with no model counterpart) cannot be found in the model's images"
        else:
            r = m.construct(f.type, f.of, name, f.height_mm)
        if not r.ok:
            return f"in the model's images: {r.text}"
    for role, name in s.roles.items():
        if m.roles.get(role) != name:
            m.assign(role, name)
    m.extra = dict(s.extra)
    return m.spec(**options)


def model_frames(local: LocalModel, cams: tuple[str, str]) -> tuple[FrameSet, dict[str, Frame]]:
    """The model's own images of ``cams`` now, as a frame set to pick on and as the executor's frames."""
    f = local.capture(cams)
    first = f[cams[0]]
    return FrameSet(first.index, first.time, {c: f[c].image for c in cams}, local.joints()), f


def for_model(s: Session, local: LocalModel, **options) -> tuple[OperationSpec, list[dict[str, Frame]]] | str:
    """What the local model runs for the session's operation (preview or prediction): the spec re-picked
    on the model's own frame, with that frame; or why it cannot."""
    fs, raw = model_frames(local, s.rig)
    spec = model_spec(s, fs, **options)
    return spec if isinstance(spec, str) else (spec, [raw])


def model_goal(s: Session, local: LocalModel) -> dict[str, tuple[float, float]] | None:
    """The approach's goal taught on the model too: where its own palm camera sees the targets (its
    images are not the remote's, so the remote's goal image would be out of its reach)."""
    fs, _ = model_frames(local, ("palm_left", "palm_right"))
    model = Session(s.believed, s.catalogue, local)
    return model.goal_image if model.teach(fs).ok else None
