"""Spec building: the operation being built as the ``OperationSpec`` that crosses the link, and the
checks the session can make of it before anything moves."""

from __future__ import annotations

from app.session import constructions
from app.session.types import Check, Feature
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


class SpecBuilding:
    """The session's spec and checks (a part of ``Session``)."""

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
            if f.type == "corner":
                arms = tuple((c, *f.picks[c].arms) for c in (a, b) if f.picks[c].arms is not None)
                return [CornerPoint(f.name, at, arms)]
            return [{"pattern": PatternPoint, "fixed": FixedPoint}[f.type](f.name, at)]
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

    def checks(self) -> list[Check]:
        """What the session can say of the operation before anything moves."""
        from app.session.checks import check_operation

        return check_operation(self)
