"""The operator session: an operation built from picks in the images (paper section 3).

One object holds the operator's state, and the page and `teleservo run` both drive it: everything a
person can click, a script can say. The operator picks an operation; the session prompts for each
feature it needs (which role, point or line, in which camera); a pick snaps to a feature of the asked
type or is refused with the reason; its match in the other camera is proposed along the epipolar line
and accepted or overridden; constructions build what is not directly visible; the model gives features
by label; features can be registered under a label and reused. Before dispatch the session checks the
operation (well-formed, each side on the right body, trackable, well conditioned, satisfiable) and says
so in sentences; then it builds the :class:`OperationSpec` that crosses the link.

The images are held while an operation is built (a delayed frame set, both cameras of one instant): the
paper's operator chooses features on a single static image, and the spec names that frame so the remote
can find them there and follow them to the present.
"""

from __future__ import annotations

import numpy as np

from app.session import constructions
from app.session.build import SpecBuilding
from app.session.labels import Labels
from app.session.matching import Picks
from app.session.model import ModelImages, SceneModel
from app.session.operations import HAND_AXIS_LABELS, OPERATIONS, RIGS, Operation, Slot
from app.session.picking import Snapped
from app.session.proposals import EPIPOLAR_SOURCES, Proposal
from app.session.types import (
    AddedFeature,
    AssignedRole,
    Check,
    Feature,
    FrameSet,
    Offer,
    Pending,
    Prompt,
    Reply,
    UndoStep,
)
from servo.calibration import Calibration
from sim.catalogue import Catalogue
from tracking.targets import TargetDetection, TargetDetector

__all__ = ["Check", "Feature", "FrameSet", "Offer", "Prompt", "Reply", "Session"]


class Session(Picks, Labels, SpecBuilding):
    def __init__(self, believed: Calibration, catalogue: Catalogue, model: SceneModel, scene: str = "fixture") -> None:
        self.believed = believed
        self.catalogue = catalogue
        self.model = model
        self.scene = scene
        self.detector = TargetDetector()
        self.registered: dict[str, Feature] = {}
        self.goal_image: dict[str, tuple[float, float]] | None = None  # the approach's taught targets
        # the same goal as the local model's own palm camera saw it (its images are not the remote's)
        self.model_goal_image: dict[str, tuple[float, float]] | None = None
        self.operation: Operation | None = None
        self.frames: FrameSet | None = None
        self.epipolar = "auto"
        self._reset_operation()

    def _reset_operation(self) -> None:
        self.features: dict[str, Feature] = {}
        self.roles: dict[str, str] = {}
        self.extra: dict[str, float] = {}  # the operation's settings that are not features (a guarded insertion's)
        self.warnings: list[str] = []
        self._pending: Pending | None = None
        self._choice = None  # the alternatives the last pick offers (app.session.choices)
        self._undo: list[UndoStep] = []
        self._detections: dict[str, list[TargetDetection]] = {}
        self._F: dict[tuple[str, str], tuple[np.ndarray, float, str]] = {}
        self._model_images: ModelImages | None = None

    def offers(self) -> list[Offer]:
        """The operations of this scene, each available or not with the reason."""
        out = []
        for op in OPERATIONS.values():
            why = ""
            if op.kind == "approach" and self.goal_image is None:
                why = (
                    "no taught goal image: put the hand where it should end, then teach the goal from the session "
                    "(the palm camera keeps where the targets appear)"
                )
            out.append(Offer(op.kind, not why, why, op.summary))
        return out

    def begin(self, kind: str, frames: FrameSet, epipolar: str = "auto") -> Reply:
        """Start building ``kind`` on the held frame set; what was being built is dropped."""
        op = OPERATIONS.get(kind)
        if op is None:
            return Reply(False, f"unknown operation {kind!r}; this scene offers {', '.join(OPERATIONS)}")
        offer = next(o for o in self.offers() if o.kind == kind)
        if not offer.available:
            return Reply(False, f"{kind} is not available: {offer.why}")
        missing = [c for c in op.cameras if c not in frames.images]
        if missing:
            return Reply(False, f"no image from {', '.join(missing)} yet: wait for the first frames")
        if epipolar not in EPIPOLAR_SOURCES:
            return Reply(
                False,
                f"epipolar geometry comes from the 'believed' calibration, the 'targets' both cameras see, or "
                f"'auto' (the targets when they fix it), not {epipolar!r}",
            )
        # begun again on the same held frames (the same images), their targets and epipolar geometry stand
        same = (
            self.frames is not None
            and self.frames.index == frames.index
            and all(self.frames.images.get(c) is im for c, im in frames.images.items())
        )
        kept = (self._detections, self._F if epipolar == self.epipolar else {}) if same else ({}, {})
        self._reset_operation()
        self.operation, self.frames, self.epipolar = op, frames, epipolar
        self._detections, self._F = kept
        if kind == "manipulator-aligned approach":
            for role, label in HAND_AXIS_LABELS.items():
                got = self.pick_label(label, name=role, _record=False)
                if not got.ok:
                    self.operation = None
                    return Reply(False, f"{kind}: the hand's axis is not seen: {got.text}")
        return Reply(True, f"{kind}: {op.summary}. {self.prompt().text}")

    @property
    def pending(self) -> Proposal | None:
        """The proposal for the pick awaiting its match in the other camera, if one is."""
        return None if self._pending is None else self._pending.proposal

    @property
    def pending_pick(self) -> Snapped | None:
        """The pick awaiting its match, as snapped in its own camera."""
        return None if self._pending is None else self._pending.first

    @property
    def rig(self) -> tuple[str, str]:
        return self.operation.cameras if self.operation is not None else RIGS["external"]

    def _slot(self) -> Slot | None:
        if self.operation is None:
            return None
        return next((s for s in self.operation.slots if s.role not in self.roles), None)

    def prompt(self) -> Prompt:
        if self.operation is None:
            return Prompt(
                "choose an operation: " + ", ".join(o.kind for o in self.offers() if o.available), awaiting="idle"
            )
        if self._pending is not None:
            p = self._pending
            best = p.proposal.best
            offer = (
                f"accept the proposed match ({len(p.proposal.candidates)} candidates, best first) or pick it yourself"
                if best is not None
                else p.proposal.note
            )
            return Prompt(
                f"{p.name}: now its match in the {p.proposal.camera.replace('_', ' ')} image: {offer}",
                p.name,
                p.first.kind,
                p.proposal.camera,
                (p.first.type,),
                "match",
            )
        slot = self._slot()
        if slot is None:
            return Prompt("every feature is picked: read the checks, then preview or dispatch", awaiting="checks")
        return Prompt(slot.prompt(self.rig[0]), slot.role, slot.kind, self.rig[0], slot.types)

    def construct(
        self, kind: str, of: list[str] | tuple[str, ...], name: str | None = None, height_mm: float | None = None
    ) -> Reply:
        """A construction on features of this operation (or registered ones), checked in both images
        (a stand-off takes its height up the line)."""
        if self.operation is None:
            return Reply(False, "choose an operation first")
        want = constructions.INPUT_KINDS.get(kind)
        if want is None:
            return Reply(False, f"unknown construction {kind!r}; known: {', '.join(constructions.INPUT_KINDS)}")
        if len(of) != len(want):
            return Reply(False, f"{kind} is built on {len(want)} features ({', '.join(want)}), not {len(of)}")
        inputs = []
        for x, k in zip(of, want, strict=True):
            f = self.features.get(x)
            if f is None:
                return Reply(False, f"{kind}: there is no feature {x!r} (picked: {', '.join(self.features) or 'none'})")
            if f.kind != k:
                return Reply(False, f"{kind} is built on {', '.join(want)}: {x} is a {f.kind}")
            inputs.append(f.values)
        built = constructions.evaluate(kind, inputs, self._cameras(), self._targets_F(), height_mm)
        if isinstance(built, str):
            return Reply(False, built)
        named = name is not None
        name = name or self._next_name(constructions.OUTPUT_KIND[kind])
        if name in self.features:
            return Reply(False, f"{name} is already a feature of this operation")
        kind_out = constructions.OUTPUT_KIND[kind]
        f = Feature(name, kind, kind_out, built.values, of=tuple(of), note=built.warning, height_mm=height_mm)
        self.features[name] = f
        self._undo.append(AddedFeature(name))
        filled = self._fill(f, named)
        return Reply(
            True,
            f"{name}: {kind} of {', '.join(of)}"
            + (f"; it is {filled}" if filled else "")
            + (f"; warning: {built.warning}" if built.warning else ""),
            feature=f,
        )

    def assign(self, role: str, name: str) -> Reply:
        """Give the feature ``name`` the role ``role`` (P, R, S, Q, L, M) of the operation."""
        if self.operation is None:
            return Reply(False, "choose an operation first")
        slots = {s.role: s for s in self.operation.slots}
        if role not in slots:
            return Reply(False, f"a {self.operation.kind} has no role {role!r}; its roles: {', '.join(slots)}")
        f = self.features.get(name)
        if f is None:
            return Reply(False, f"there is no feature {name!r}")
        if f.kind != slots[role].kind:
            return Reply(False, f"{role} is a {slots[role].kind} and {name} is a {f.kind}")
        self._undo.append(AssignedRole(role, self.roles.get(role, "")))
        self.roles[role] = name
        return Reply(True, f"{role} is {name}")

    def configure(self, **settings: float) -> Reply:
        """The operation's settings that are not features (a guarded insertion's travel, centring, speed,
        forces); the checks say what is wrong with them."""
        if self.operation is None:
            return Reply(False, "choose an operation first")
        self.extra.update(settings)
        return Reply(True, ", ".join(f"{k} {v:g}" for k, v in self.extra.items()))

    def undo(self) -> Reply:
        self._choice = None  # what the last pick offered goes with it
        if self._pending is not None:
            name = self._pending.name
            self._pending = None
            return Reply(True, f"{name}'s pick undone")
        if not self._undo:
            return Reply(False, "nothing to undo")
        what = self._undo.pop()
        if isinstance(what, AssignedRole):
            if what.before:
                self.roles[what.role] = what.before
            else:
                self.roles.pop(what.role, None)
            return Reply(True, f"{what.role} unassigned")
        name = what.name
        users = [f.name for f in self.features.values() if name in f.of]
        if users:
            self._undo.append(what)
            return Reply(False, f"{name} is used by {', '.join(users)}: undo those first")
        self._drop(name)
        return Reply(True, f"{name} undone")

    def _drop(self, name: str) -> None:
        """A feature gone from the operation, with the roles it filled."""
        self.features.pop(name)
        for r in [r for r, n in self.roles.items() if n == name]:
            del self.roles[r]

    def picked_on(self, dispatched_frame: int | None) -> int | None:
        """The frame an operation is being built on, unless it was dispatched from already: the remote
        is asked to keep it for as long as the operator takes to pick."""
        if self.operation is None or self.frames is None or self.frames.index == dispatched_frame:
            return None
        return self.frames.index

    def clear(self) -> Reply:
        self._reset_operation()
        return Reply(True, "the operation's picks are cleared")
