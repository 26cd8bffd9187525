"""The model's labels and the registry: features given by their catalogue label (projected with the
believed calibration, corrected by the targets in view, found by their trackers), features kept under a
label and found again in later operations, the scene's features carried on to the next operation, and
the approach's taught goal image."""

from __future__ import annotations

from dataclasses import replace

from app.session.model import ModelImages
from app.session.operations import OPERATIONS
from app.session.picking import Snapped, snap, target_by_id
from app.session.types import Feature, FrameSet, Reply
from servo.site import ARM_JOINTS

# what a catalogue feature of each kind is picked as
LABEL_TYPES = {"target": "target", "corner": "corner", "edge": "edge", "point": "fixed"}


class Labels:
    """The session's model labels and registered features (a part of ``Session``)."""

    def _model(self) -> ModelImages:
        if self._model_images is None:
            self._model_images = ModelImages(
                self.catalogue,
                self.model,
                self.believed,
                dict(self.frames.joints),
                {c: self.detections(c) for c in self.rig},
            )
        return self._model_images

    def pick_label(self, label: str, name: str | None = None, _record: bool = True) -> Reply:
        """A feature picked from the model: the label projected into both images (believed calibration,
        corrected by the targets in view) and found there by its tracker."""
        why = self._frame_ok(self.rig[0], None)
        if why:
            return Reply(False, why)
        try:
            f = self.catalogue[label]
        except KeyError as e:
            return Reply(False, str(e).strip("'\""))
        type = LABEL_TYPES.get(f.kind)
        if type is None:
            return Reply(False, f"{label} is a {f.kind}: it cannot be picked as an image feature (pick its edges)")
        picks, notes = {}, []
        for cam in self.rig:
            image = self.frames.images[cam]
            if type == "target":
                got = target_by_id(image, cam, f.target_id, self.detections(cam))
            else:
                pr = self._model().project(label, cam)
                at = pr.uv[0] if type != "edge" else pr.uv.mean(axis=0)
                if type == "fixed":
                    got = Snapped("fixed", cam, at, at)
                else:
                    got = snap(type, cam, image, at, radius_px=pr.search_px)
                    if isinstance(got, Snapped):
                        notes.append(f"{got.moved_px:.1f} px from the projection in {cam}")
            if isinstance(got, str):
                return Reply(False, f"{label}: {got}")
            picks[cam] = got
        named = name is not None
        name = name or self._next_name("line" if type == "edge" else "point")
        if name in self.features:
            return Reply(False, f"{name} is already a feature of this operation: undo it, or give another name")
        note = "found " + ", ".join(notes) if notes else ""
        return self._add_basic(name, type, picks, label=label, note=note, record=_record, named=named)

    def register(self, label: str, name: str) -> Reply:
        """Keep a basic feature of this operation under ``label`` for later operations."""
        f = self.features.get(name)
        if f is None:
            return Reply(False, f"there is no feature {name!r} to register")
        if not f.picks:
            return Reply(False, f"{name} is a construction: register the features it is built on")
        self.registered[label] = f
        return Reply(True, f"{name} registered as {label}")

    def use(self, label: str, name: str | None = None) -> Reply:
        """A registered feature found again in this operation's images: a hand feature where the
        believed kinematics says it has gone since, a scene feature where it was, each re-snapped."""
        why = self._frame_ok(self.rig[0], None)
        if why:
            return Reply(False, why)
        old = self.registered.get(label)
        if old is None:
            return Reply(
                False, f"no feature is registered as {label!r} (registered: {', '.join(self.registered) or 'none'})"
            )
        if set(old.picks) != set(self.rig):
            return Reply(False, f"{label} was picked in {' and '.join(old.picks)}, not this rig's cameras")
        if old.label is not None:
            return self.pick_label(old.label, name or label)
        got = self._find_again(old, name or label, f"registered {label}", named=name is not None)
        return got if got.ok else Reply(False, f"{label}: {got.text}")

    def follow_on(self, kind: str, frames: FrameSet) -> Reply:
        """Begin ``kind`` on newer frames with the scene's features of the operation built last, each found
        again where it was (a fixed rig sees the scene stand still) and the constructions on them rebuilt:
        the next step of a task starts from the images the operator has just checked, with no click."""
        old_op, old = self.operation, self.features
        if old_op is None or not old:
            return Reply(False, "nothing was built before to follow on from: choose an operation and pick")
        op = OPERATIONS.get(kind)
        if op is None:
            return Reply(False, f"unknown operation {kind!r}; this scene offers {', '.join(OPERATIONS)}")
        if op.rig != old_op.rig or self.believed.kinematics.carried_by(op.cameras[0], ARM_JOINTS):
            return Reply(False, f"{kind} follows on only on the same fixed cameras, where the scene stands still")
        keep: set[str] = set()
        for slot in old_op.slots:
            if slot.side == "scene" and slot.role in self.roles:
                keep |= _built_from(old, self.roles[slot.role])
        r = self.begin(kind, frames, self.epipolar)
        if not r.ok:
            return r
        for name, f in old.items():  # in the order they were made: what a construction is built on first
            if name not in keep:
                continue
            if f.type in ("corner", "pattern"):
                # a point's window may now hold the hand beside it (the disk over the slot's end): it
                # stays where it was picked, as a fixed point, which a fixed rig sees the scene do
                picks = {c: replace(p, type="fixed") for c, p in f.picks.items()}
                got = self._add_basic(name, "fixed", picks, label=f.label, note=f"the {f.type} where it was picked")
            elif f.picks:
                got = self._find_again(f, name, "found again", label=f.label)
            else:
                got = self.construct(f.type, f.of, name, f.height_mm)
            if not got.ok:
                return Reply(False, f"{name} of the last operation is not found on frame {frames.index}: {got.text}")
        kept = ", ".join(n for n in old if n in keep)
        return Reply(True, f"{kind}: {kept} kept from the last operation. {self.prompt().text}")

    def _find_again(self, old: Feature, name: str, note: str, label: str | None = None, named: bool = True) -> Reply:
        """A scene feature snapped again where it was on the held frames (a target by its identity)."""
        picks = {}
        for cam, s in old.picks.items():
            if old.type == "target":
                got = target_by_id(self.frames.images[cam], cam, s.target_id, self.detections(cam))
            else:
                got = snap(old.type, cam, self.frames.images[cam], s.uv)
            if isinstance(got, str):
                return Reply(False, f"not found again in {cam}: {got}")
            picks[cam] = got
        return self._add_basic(name, old.type, picks, label=label, note=note, named=named)

    def teach(self, frames: FrameSet, camera: str = "palm_left") -> Reply:
        """The hand is where the approach should end: keep where the palm camera sees the targets."""
        if camera not in frames.images:
            return Reply(False, f"no image from {camera} to teach from")
        found = {d.target_id: d.centre for d in self.detector.detect(frames.images[camera])}
        if len(found) < 3:
            return Reply(
                False, f"{camera} sees {len(found)} targets: the approach needs three or more in its goal image"
            )
        self.goal_image = {str(k): (float(v[0]), float(v[1])) for k, v in found.items()}
        return Reply(True, f"goal image taught: targets {', '.join(sorted(self.goal_image, key=int))} in {camera}")


def _built_from(features: dict[str, Feature], name: str) -> set[str]:
    """A feature and everything it is built on."""
    f = features.get(name)
    if f is None:
        return set()
    return {name}.union(*(_built_from(features, x) for x in f.of))
