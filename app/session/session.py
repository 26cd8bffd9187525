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

from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from app.session import constructions
from app.session.model import ModelImages, SceneModel
from app.session.operations import HAND_AXIS_LABELS, OPERATIONS, RIGS, Operation, Slot
from app.session.picking import LINE_TYPES, PICK_TYPES, Snapped, snap, target_by_id
from app.session.proposals import (
    BELIEVED_BAND_PX,
    TARGETS_BAND_PX,
    Proposal,
    epipolar_check,
    fundamental,
    fundamental_targets,
    propose,
)
from servo.calibration import Calibration
from servo.geometry import triangulate
from servo.grasp import edge_problem
from servo.operation import (
    CornerPoint,
    EdgeLine,
    FixedPoint,
    OperationSpec,
    PatternPoint,
    StandOff,
    TargetPoint,
    Towards,
    Vanishing,
)
from servo.site import ARM_JOINTS
from sim.catalogue import Catalogue
from tracking.network import Value
from tracking.targets import TargetDetection, TargetDetector

CELL_DEPTH_M = (0.25, 2.5)  # the nearest and farthest a feature of the cell lies from a camera
AUTO_TYPES = {"point": ("target", "corner"), "line": ("edge",)}
# what a catalogue feature of each kind is picked as
LABEL_TYPES = {"target": "target", "corner": "corner", "edge": "edge", "point": "fixed"}


@dataclass(frozen=True)
class FrameSet:
    """The images of one instant (a delayed frame of the remote), with the encoders they were taken at."""

    index: int
    time: float
    images: Mapping[str, np.ndarray]
    joints: Mapping[str, float]

    @staticmethod
    def pair_arrived(images: Mapping[str, object], rig: tuple[str, str]) -> bool:
        """Whether both cameras' images of one frame have come down (nothing decoded to tell)."""
        ims = [images.get(c) for c in rig]
        return all(i is not None for i in ims) and ims[0].frame == ims[1].frame

    @classmethod
    def came_down(cls, images: Mapping[str, object], rig: tuple[str, str]) -> FrameSet | None:
        """The newest images of both cameras of ``rig`` taken at one instant, as the link delivered
        them (its ``RemoteImage``s by camera); None until both cameras' images of one frame are there."""
        if not cls.pair_arrived(images, rig):
            return None
        ims = [images[c] for c in rig]
        first = ims[0]
        return cls(
            first.frame, first.sim_time_s, {c: i.decode() for c, i in zip(rig, ims, strict=True)}, first.joints or {}
        )


@dataclass
class Feature:
    """A feature of the operation being built: picked in both images, from the model, or constructed."""

    name: str
    type: str  # a pick type (target, corner, edge, pattern, fixed) or a construction's name
    kind: str  # "point" or "line"
    values: dict[str, Value]  # its image value in each camera of the rig
    picks: dict[str, Snapped] = field(default_factory=dict)  # basic features: the snap in each camera
    of: tuple[str, ...] = ()  # constructions: what it is built on
    label: str | None = None  # the model feature it is, when known
    body: str | None = None
    note: str = ""  # what the pick or construction said besides yes
    point3d: np.ndarray | None = None  # triangulated with the believed calibration (points)
    height_mm: float | None = None  # a stand-off's height up its line


@dataclass(frozen=True)
class Prompt:
    """What the session asks for next, for a person (``text``) and for a machine (the rest)."""

    text: str
    role: str | None = None
    kind: str | None = None  # point / line
    camera: str | None = None
    types: tuple[str, ...] = ()
    awaiting: str = "pick"  # pick (a first camera), match (the other camera), checks (all filled), idle


@dataclass(frozen=True)
class Reply:
    """The answer to a pick or a construction: what it became, or why not."""

    ok: bool
    text: str
    feature: Feature | None = None
    snapped: Snapped | None = None
    proposal: Proposal | None = None


@dataclass(frozen=True)
class Check:
    level: str  # "refuse", "warn" or "ok"
    text: str


@dataclass(frozen=True)
class Offer:
    kind: str
    available: bool
    why: str
    summary: str


@dataclass
class _Pending:
    name: str
    first: Snapped
    proposal: Proposal
    named: bool  # the operator (or script) named it: it fills only the slot of that name


class Session:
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
        self.epipolar = "believed"
        self._reset_operation()

    # -- the operation ----------------------------------------------------------------------------------
    def _reset_operation(self) -> None:
        self.features: dict[str, Feature] = {}
        self.roles: dict[str, str] = {}
        self.extra: dict[str, float] = {}  # the operation's settings that are not features (a guarded insertion's)
        self.warnings: list[str] = []
        self._pending: _Pending | None = None
        self._undo: list[tuple[str, ...]] = []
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

    def begin(self, kind: str, frames: FrameSet, epipolar: str = "believed") -> Reply:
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
        if epipolar not in ("believed", "targets"):
            return Reply(False, f"epipolar geometry comes from 'believed' calibration or 'targets', not {epipolar!r}")
        self._reset_operation()
        self.operation, self.frames, self.epipolar = op, frames, epipolar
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

    # -- picks ------------------------------------------------------------------------------------------
    def detections(self, camera: str) -> list[TargetDetection]:
        if camera not in self._detections:
            self._detections[camera] = self.detector.detect(self.frames.images[camera])
        return self._detections[camera]

    def _cameras(self):
        """The believed cameras of the rig at the frames' joints (the first only, for a one-camera operation)."""
        one = self.operation is not None and self.operation.one_camera
        return {c: self.believed.camera(c, dict(self.frames.joints)) for c in self.rig[: 1 if one else 2]}

    def _fundamental(self, first: str, second: str) -> tuple[np.ndarray, float, str] | str:
        key = (first, second)
        if key not in self._F:
            if self.epipolar == "targets":
                F = fundamental_targets(self.detections(first), self.detections(second))
                if isinstance(F, str):
                    return F
                self._F[key] = (F, TARGETS_BAND_PX, "targets")
            else:
                cams = self._cameras()
                F = fundamental(cams[first].projection_matrix, cams[second].projection_matrix)
                self._F[key] = (F, BELIEVED_BAND_PX, "believed calibration")
        return self._F[key]

    def _targets_F(self) -> np.ndarray | None:
        """F from the targets both cameras see (first camera to second), when there are three or more."""
        a, b = self.rig
        common = {d.target_id for d in self.detections(a)} & {d.target_id for d in self.detections(b)}
        if len(common) < 3:
            return None
        F = fundamental_targets(self.detections(a), self.detections(b))
        return None if isinstance(F, str) else F

    def _frame_ok(self, camera: str, frame: int | None) -> str:
        if self.operation is None:
            return "choose an operation first"
        if camera not in self.rig:
            return f"{camera} is not a camera of this operation's rig ({' and '.join(self.rig)})"
        if frame is not None and frame != self.frames.index:
            return (
                f"the pick is on frame {frame}, but this operation's images are held at frame {self.frames.index}: "
                "pick on the held images (begin again to take newer ones)"
            )
        return ""

    def pick(
        self,
        camera: str,
        u: float,
        v: float,
        frame: int | None = None,
        type: str | None = None,
        name: str | None = None,
        helper: bool = False,
    ) -> Reply:
        """A click at (u, v) in ``camera`` on ``frame``: snapped to a feature of ``type`` (by default the
        types the prompt asks for, tried in order), then its match proposed in the other camera; a
        click in the other camera while a match is awaited is that match."""
        why = self._frame_ok(camera, frame)
        if why:
            return Reply(False, why)
        image = self.frames.images[camera]
        click = np.array([u, v], float)
        if self._pending is not None and camera == self._pending.proposal.camera:
            got = snap(self._pending.first.type, camera, image, click, detections=self.detections(camera))
            if isinstance(got, str):
                return Reply(False, f"{self._pending.name}: {got}")
            return self._match(got, chosen=True)
        if self._pending is not None:
            self._pending = None  # a new pick in the first camera replaces the one awaiting its match
        one = self.operation is not None and self.operation.one_camera
        if one and camera != self.rig[0]:
            return Reply(False, f"a {self.operation.kind} is picked in the {self.rig[0].replace('_', ' ')} image only")
        slot = self._slot()
        # unasked, a click is a target or a corner (or an edge for a line): a pattern or a fixed point
        # must be asked for, or a click off every feature would become one
        types = (type,) if type else AUTO_TYPES[slot.kind if slot is not None else "point"]
        if type and type not in PICK_TYPES:
            return Reply(False, f"unknown feature type {type!r}; known: {', '.join(PICK_TYPES)}")
        reasons = []
        for t in types:
            got = snap(t, camera, image, click, detections=self.detections(camera))
            if isinstance(got, Snapped):
                break
            reasons.append(got)
        else:
            return Reply(False, "; ".join(dict.fromkeys(reasons)))
        named = name is not None or helper
        name = name or (self._helper_name(got.kind) if helper else self._next_name(got.kind))
        if name in self.features:
            return Reply(False, f"{name} is already a feature of this operation: undo it, or give another name")
        if one:
            if self.operation.spec_kind == "grasp" and got.type == "edge":
                why = edge_problem(image, got.uv, got.angle_deg, name)  # what the remote's window will say
                if why:
                    return Reply(False, why)
            return self._add_basic(name, got.type, {camera: got}, named=named)
        other = self.rig[1] if camera == self.rig[0] else self.rig[0]
        F = self._fundamental(camera, other)
        if isinstance(F, str):
            return Reply(False, F)
        prop = propose(
            got,
            image,
            self.frames.images[other],
            other,
            *F,
            det_first=self.detections(camera),
            det_second=self.detections(other),
            segment=self._depth_segment(camera, other, got.uv),
        )
        prop = self._model_first(got, prop)
        self._pending = _Pending(name, got, prop, named)
        if prop.best is None:
            return Reply(True, f"{name}: {got.describe()}; {prop.note}", snapped=got, proposal=prop)
        return Reply(
            True,
            f"{name}: {got.describe()}; {len(prop.candidates)} candidates in {other}, best "
            f"{prop.distances_px[0]:.1f} px from the epipolar line",
            snapped=got,
            proposal=prop,
        )

    def _depth_segment(self, first: str, second: str, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Where the pick's ray runs in the other image between the nearest and farthest depth the cell
        has: its match lies on that stretch of the epipolar line, not anywhere along it."""
        cams = self._cameras()
        c1, c2 = cams[first], cams[second]
        ray = c1.backproject(np.asarray(uv, float)[None])[0]
        ends = np.array([c1.c + z / (ray @ c1.R[:, 2]) * ray for z in CELL_DEPTH_M])
        return c2.project(ends[:1])[0], c2.project(ends[1:])[0]

    def _model_first(self, s: Snapped, prop: Proposal) -> Proposal:
        """When the model knows what was picked (a corner or an edge of a registered object), its
        corrected projection in the other image tells which candidate is that feature: it goes first,
        found there by its tracker if the epipolar search missed it."""
        kinds = {"corner": ("corner",), "edge": ("edge",)}.get(s.type)
        if kinds is None:
            return prop
        found = self._model().associate(s.camera, s.uv, kinds, s.angle_deg)
        if found is None:
            return prop
        pr = self._model().project(found[0], prop.camera)
        at = pr.uv[0] if s.type == "corner" else pr.uv.mean(axis=0)

        def off(c: Snapped) -> float:
            if c.line is not None:
                return float(abs(c.line[:2] @ at + c.line[2])) + 0.1 * float(np.linalg.norm(c.uv - at))
            return float(np.linalg.norm(c.uv - at))

        cands = list(prop.candidates)
        near = [c for c in cands if off(c) <= pr.search_px]
        if not near:
            got = snap(s.type, prop.camera, self.frames.images[prop.camera], at, radius_px=pr.search_px)
            if isinstance(got, Snapped):
                cands.insert(0, got)
                near = [got]
        if not near:
            return prop
        best = min(near, key=off)
        cands = [best] + [c for c in cands if c is not best]
        dist = [float(abs(prop.line[:2] @ c.uv + prop.line[2])) for c in cands]
        note = f"ranked by the model: {found[0]} is expected {off(best):.1f} px from the first candidate"
        return replace(prop, candidates=cands, distances_px=dist, note=prop.note or note)

    def accept(self, index: int = 0) -> Reply:
        """Accept the proposed match number ``index`` (0: the best) of the pick awaiting one."""
        p = self._pending
        if p is None:
            return Reply(False, "no pick is awaiting its match")
        if not 0 <= index < len(p.proposal.candidates):
            return Reply(
                False,
                f"there are {len(p.proposal.candidates)} candidates: pick the match in {p.proposal.camera} yourself"
                if not p.proposal.candidates
                else f"candidate {index} does not exist (0 to {len(p.proposal.candidates) - 1})",
            )
        return self._match(p.proposal.candidates[index], chosen=False)

    def _match(self, second: Snapped, chosen: bool) -> Reply:
        p = self._pending
        F, band, _ = self._fundamental(p.first.camera, second.camera)
        if p.first.type == "target" and second.target_id != p.first.target_id:
            return Reply(False, f"{p.name}: that is target {second.target_id}, not target {p.first.target_id}")
        why = epipolar_check(F, p.first.uv, second.uv, band)
        if why and p.first.type != "target":
            return Reply(False, f"{p.name}: {why}")
        note = why  # a target's identity settles its match; its distance from the line only warns
        self._pending = None
        picks = {p.first.camera: p.first, second.camera: second}
        return self._add_basic(p.name, p.first.type, picks, named=p.named, note=note)

    def _add_basic(
        self,
        name: str,
        type: str,
        picks: dict[str, Snapped],
        label: str | None = None,
        note: str = "",
        record: bool = True,
        named: bool = True,
    ) -> Reply:
        kind = "line" if type in LINE_TYPES else "point"
        values = {
            c: Value("line", s.line) if kind == "line" else Value("point", np.array([*s.uv, 1.0]))
            for c, s in picks.items()
        }
        f = Feature(name, type, kind, values, picks, label=label, note=note)
        cams = self._cameras()
        a, b = self.rig
        if kind == "point" and a in picks and b in picks:
            f.point3d = triangulate(cams[a], cams[b], picks[a].uv, picks[b].uv)
        if len(picks) > 1 or type == "target":
            # one image cannot tell a finger's edge from a marking's a few pixels beside it (the model's
            # projection is ~7 px off at best): a one-camera pick has no label, its side is the operator's
            self._identify(f)
        self.features[name] = f
        if record:
            self._undo.append(("feature", name))
        filled = self._fill(f, named)
        where = f" ({f.label} on {f.body})" if f.label else ""
        return Reply(
            True,
            f"{name}: {type}{where} in "
            + ("both images" if len(picks) > 1 else f"the {a.replace('_', ' ')} image")
            + (f"; it is {filled}" if filled else "")
            + (f"; {note}" if note else ""),
            feature=f,
        )

    def _identify(self, f: Feature) -> None:
        """Which model feature a pick is (so which body it is on), from the targets' identity or the
        corrected projection nearest it in both images."""
        if f.label is not None:
            f.body = self.catalogue[f.label].body
            return
        if f.type == "target":
            tid = next(iter(f.picks.values())).target_id
            try:
                t = self.catalogue.target(tid)
                f.label, f.body = t.label, t.body
            except KeyError:
                pass
            return
        kinds = {"corner": ("corner",), "edge": ("edge",)}.get(f.type)
        if kinds is None:
            return
        found = [self._model().associate(c, s.uv, kinds, s.angle_deg) for c, s in f.picks.items()]
        if all(x is not None for x in found) and len({x[0] for x in found}) == 1:
            f.label = found[0][0]
            f.body = self.catalogue[f.label].body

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

    def _fill(self, f: Feature, named: bool) -> str:
        """Give the feature to the slot it names; an unnamed one (a click, as the prompt asked) to the
        next open slot of its kind. A named helper (an input of a construction) fills none."""
        if self.operation is None:
            return ""
        slots = {s.role: s for s in self.operation.slots}
        if f.name in slots and f.name not in self.roles and slots[f.name].kind == f.kind:
            self.roles[f.name] = f.name
            return f"the operation's {f.name}"
        slot = self._slot()
        if not named and slot is not None and slot.kind == f.kind:
            self.roles[slot.role] = f.name
            return f"the operation's {slot.role}"
        return ""

    def _helper_name(self, kind: str) -> str:
        """A name for an input of a construction: it fills no slot of the operation."""
        base = "p" if kind == "point" else "l"
        k = 1
        while f"{base}{k}" in self.features:
            k += 1
        return f"{base}{k}"

    def _next_name(self, kind: str) -> str:
        slot = self._slot()
        if slot is not None and slot.kind == kind and slot.role not in self.features:
            return slot.role
        base = "p" if kind == "point" else "l"
        k = 1
        while f"{base}{k}" in self.features:
            k += 1
        return f"{base}{k}"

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

    # -- constructions ----------------------------------------------------------------------------------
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
        self._undo.append(("feature", name))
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
        self._undo.append(("role", role, self.roles.get(role, "")))
        self.roles[role] = name
        return Reply(True, f"{role} is {name}")

    # -- registered features ------------------------------------------------------------------------------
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

    def configure(self, **settings: float) -> Reply:
        """The operation's settings that are not features (a guarded insertion's travel, centring, speed,
        forces); the checks say what is wrong with them."""
        if self.operation is None:
            return Reply(False, "choose an operation first")
        self.extra.update(settings)
        return Reply(True, ", ".join(f"{k} {v:g}" for k, v in self.extra.items()))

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

    # -- undo, clear --------------------------------------------------------------------------------------
    def undo(self) -> Reply:
        if self._pending is not None:
            name = self._pending.name
            self._pending = None
            return Reply(True, f"{name}'s pick undone")
        if not self._undo:
            return Reply(False, "nothing to undo")
        what = self._undo.pop()
        if what[0] == "role":
            _, role, before = what
            if before:
                self.roles[role] = before
            else:
                self.roles.pop(role, None)
            return Reply(True, f"{role} unassigned")
        name = what[1]
        users = [f.name for f in self.features.values() if name in f.of]
        if users:
            self._undo.append(what)
            return Reply(False, f"{name} is used by {', '.join(users)}: undo those first")
        self.features.pop(name)
        for r in [r for r, n in self.roles.items() if n == name]:
            del self.roles[r]
        return Reply(True, f"{name} undone")

    def clear(self) -> Reply:
        self._reset_operation()
        return Reply(True, "the operation's picks are cleared")

    # -- goal image for the approach ----------------------------------------------------------------------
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

    # -- the spec ------------------------------------------------------------------------------------------
    def spec(self, **options) -> OperationSpec | str:
        """The operation as it crosses the link; or what is missing."""
        op = self.operation
        if op is None:
            return "choose an operation first"
        if op.kind == "approach":
            return self._approach_spec(**options)
        missing = [s.role for s in op.slots if s.role not in self.roles]
        if missing:
            return f"still to pick: {', '.join(missing)}"
        feats = []
        for f in self.features.values():
            feats.extend(self._spec_features(f))
        kw = {"tolerance_px": 0.12, "settle_cycles": 8, "extra": dict(self.extra)}
        kw.update(options)
        return OperationSpec(
            op.spec_kind, tuple(feats), dict(self.roles), rig=self.rig, frame_id=self.frames.index, **kw
        )

    def _spec_features(self, f: Feature) -> list:
        a, b = self.rig
        if f.type == "target":
            return [TargetPoint(f.name, int(f.picks[a].target_id))]
        if f.type in ("corner", "pattern", "fixed"):
            at = tuple((c, float(f.picks[c].uv[0]), float(f.picks[c].uv[1])) for c in (a, b))
            return [{"corner": CornerPoint, "pattern": PatternPoint, "fixed": FixedPoint}[f.type](f.name, at)]
        if f.type == "edge":
            cams = [c for c in (a, b) if c in f.picks]  # a one-camera operation's edges have one pick
            at = tuple((c, float(f.picks[c].uv[0]), float(f.picks[c].uv[1]), float(f.picks[c].angle_deg)) for c in cams)
            narrow = [f.picks[c].search_px for c in cams if f.picks[c].search_px]
            return [EdgeLine(f.name, at, min(narrow) if narrow else None)]
        if f.type == "stand-off":
            return [StandOff(f.name, f.of[0], f.of[1], f.height_mm / 1000)]
        if f.type == "parallel-line":
            v = f"{f.name}.vanishing"
            return [Vanishing(v, f.of[0], f.of[1]), Towards(f.name, f.of[2], v)]
        return [constructions.SPEC_TYPES[f.type](f.name, *f.of)]

    def _approach_spec(self, **options) -> OperationSpec | str:
        cam = self.rig[0]
        seen = {str(d.target_id) for d in self.detections(cam)}
        both = sorted(set(self.goal_image) & seen, key=int)
        if len(both) < 3:
            return f"only {len(both)} of the taught targets are seen in {cam} now: the approach needs three"
        feats = tuple(TargetPoint(f"T{t}", int(t)) for t in both)
        goal = {f"T{t}": list(self.goal_image[t]) for t in both}
        kw = {"tolerance_px": 0.2, "settle_cycles": 8}
        kw.update(options)
        return OperationSpec("approach", feats, {}, rig=self.rig, extra={"goal": goal}, **kw)

    # -- checks -------------------------------------------------------------------------------------------
    def checks(self) -> list[Check]:
        """What the session can say of the operation before anything moves."""
        from app.session.checks import check_operation

        return check_operation(self)


def _built_from(features: dict[str, Feature], name: str) -> set[str]:
    """A feature and everything it is built on."""
    f = features.get(name)
    if f is None:
        return set()
    return {name}.union(*(_built_from(features, x) for x in f.of))
