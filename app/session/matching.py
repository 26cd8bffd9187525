"""Picks and their matches: a click snapped to a feature of the asked type in its own image, its match
proposed along the epipolar line in the other (paper section 3), accepted or picked, and the feature it
makes triangulated, identified with the model's and given to the operation's next slot."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from app.session.choices import Choices
from app.session.picking import (
    LINE_TYPES,
    PICK_TYPES,
    STROKE_MIN_PX,
    Snapped,
    corner_alternatives,
    edge_alternatives,
    snap,
    snap_stroke,
)
from app.session.proposals import (
    BELIEVED_BAND_PX,
    TARGETS_BAND_PX,
    Proposal,
    at_crossing,
    epipolar_check,
    fundamental,
    fundamental_targets,
    placed,
    propose,
)
from app.session.types import AddedFeature, Feature, Pending, Reply
from servo.geometry import triangulate
from servo.grasp import edge_problem
from tracking.network import Value
from tracking.stereo import epipolar_line
from tracking.targets import TargetDetection

CELL_DEPTH_M = (0.25, 2.5)  # the nearest and farthest a feature of the cell lies from a camera
AUTO_TYPES = {"point": ("target", "corner"), "line": ("edge",)}


# a corner snapped this far from the click may be another vertex than the one meant: the pairs of arms
# near the click are offered beside it
CORNER_AWAY_PX = 3.0


class Picks(Choices):
    """The session's picks (a part of ``Session``: it holds the operation, the held frames and the
    features these methods read and add to)."""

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
            F = None
            if self.epipolar in ("targets", "auto"):
                F = fundamental_targets(self.detections(first), self.detections(second))
                if isinstance(F, str) and self.epipolar == "targets":
                    return F
            if F is not None and not isinstance(F, str):
                self._F[key] = (F, TARGETS_BAND_PX, "targets")
            else:  # asked for, or "auto" where the targets cannot fix F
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
        to: tuple[float, float] | None = None,
    ) -> Reply:
        """A click at (u, v) in ``camera`` on ``frame``: snapped to a feature of ``type`` (by default the
        types the prompt asks for, tried in order), then its match proposed in the other camera; a
        click in the other camera while a match is awaited is that match. With ``to``, a stroke from
        (u, v) to there along an edge: only an edge in the stroke's direction is looked for, along it
        (one shorter than 5 px is a click)."""
        why = self._frame_ok(camera, frame)
        if why:
            return Reply(False, why)
        image = self.frames.images[camera]
        click = np.array([u, v], float)
        stroke = (
            None
            if to is None or np.linalg.norm(np.asarray(to, float) - click) < STROKE_MIN_PX
            else np.asarray(to, float)
        )
        if stroke is not None and type not in (None, "edge"):
            return Reply(False, f"a stroke picks an edge, not a {type}: click the {type} instead")
        taken = self._taken_by_click(camera, click) if stroke is None else None
        if taken is not None:  # a click on one of the edges the last pick offered takes it
            return self.choose(taken)
        self._choice = None
        if self._pending is not None and camera == self._pending.proposal.camera:
            p = self._pending
            first = p.first.type
            if stroke is not None and first != "edge":
                return Reply(False, f"{p.name} is a {first}: click its match, a stroke picks an edge")
            got = (
                snap_stroke(camera, image, click, stroke)
                if stroke is not None
                else snap(first, camera, image, click, detections=self.detections(camera))
            )
            alts = edge_alternatives(camera, image, click) if first == "edge" and stroke is None else []
            if isinstance(got, str) and first == "corner":
                alts = corner_alternatives(camera, image, click)
            if isinstance(got, str):
                if alts:  # none stood alone at the click, but these do, each tracked on its own
                    return self._offer(Reply(False, got), camera, alts, p.name, p.named, p, None)
                return Reply(False, f"{p.name}: {got}")
            return self._offer(self._match(got, chosen=True), camera, alts, p.name, p.named, p, got)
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
        if stroke is not None:  # an edge (a point's slot may be filled by constructions on edges)
            types = ("edge",)
        reasons = []
        for t in types:
            got = (
                snap_stroke(camera, image, click, stroke)
                if stroke is not None
                else snap(t, camera, image, click, detections=self.detections(camera))
            )
            if isinstance(got, Snapped):
                break
            reasons.append(got)
        named = name is not None or helper
        alts = edge_alternatives(camera, image, click) if "edge" in types and stroke is None else []
        if not isinstance(got, Snapped) and not alts and "corner" in types and stroke is None:
            alts = corner_alternatives(camera, image, click)  # two vertices close together: which one
        if not isinstance(got, Snapped):
            if alts:  # none stood alone at the click, but these do, each tracked on its own: the operator chooses
                kind = alts[0].snapped.kind
                name = name or (self._helper_name(kind) if helper else self._next_name(kind))
                return self._offer(Reply(False, reasons[-1]), camera, alts, name, named, None, None)
            return Reply(False, "; ".join(dict.fromkeys(reasons)))
        name = name or (self._helper_name(got.kind) if helper else self._next_name(got.kind))
        if got.type == "corner" and got.moved_px > CORNER_AWAY_PX:
            alts = corner_alternatives(camera, image, click)  # the snap went to another vertex than the nearest?
        elif got.type != "edge":
            alts = []
        return self._offer(self._after_snap(camera, got, name, named), camera, alts, name, named, None, got)

    def _after_snap(self, camera: str, got: Snapped, name: str, named: bool) -> Reply:
        """A pick snapped in its first camera: the feature (one-camera operations), or its match proposed."""
        image = self.frames.images[camera]
        one = self.operation is not None and self.operation.one_camera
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
            along=self._along_epipolar_plane(camera, other, got.uv),
        )
        prop = placed(self._model_first(got, prop), self.frames.images[other], got.type)
        self._pending = Pending(name, got, prop, named)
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

    def _along_epipolar_plane(self, first: str, second: str, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One way along the pick's epipolar plane in each image, the same way in both: a point at mid
        depth on the pick's ray, moved along the baseline (which lies in the plane), as the believed
        cameras see the move. Only its sense is used, which a few degrees of error do not change."""
        cams = self._cameras()
        c1, c2 = cams[first], cams[second]
        ray = c1.backproject(np.asarray(uv, float)[None])[0]
        X = c1.c + 0.8 / (ray @ c1.R[:, 2]) * ray
        moved = X + 0.01 * (c2.c - c1.c) / np.linalg.norm(c2.c - c1.c)
        d1, d2 = (c.project(np.array([moved]))[0] - c.project(np.array([X]))[0] for c in (c1, c2))
        return d1, d2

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
        # judged by both: the model's projection, to within its own reach, and the epipolar line, to within
        # about a pixel when F came from the targets (a sixth of the band from the believed calibration):
        # beside a vertex, another corner nearer the model's guess lies a few pixels off a line from targets
        line_px = 1.0 if prop.source == "targets" else prop.band_px / 6

        def score(c: Snapped) -> float:
            return (off(c) / pr.search_px) ** 2 + (float(abs(prop.line[:2] @ c.uv + prop.line[2])) / line_px) ** 2

        # a candidate up to twice the model's reach away stays in the running: a displaced object (the
        # ORU scene's 20 mm) can put the model's guess that far from the feature, beside another corner
        best = min([c for c in cands if off(c) <= 2 * pr.search_px], key=score)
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
        if p.first.type == "edge":  # judged, and taken, where the edge crosses the epipolar line
            second = at_crossing(second, epipolar_line(F, p.first.uv), self.frames.images[second.camera])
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
            self._undo.append(AddedFeature(name))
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
        return self._helper_name(kind)
