"""Picks from the graphics model (paper section 3.2): catalogue features projected into the images.

The ground knows the registered objects (the catalogue, on the bodies of its nominal model) and the
believed calibration. A label projected with them lands within the calibration's error of the feature
(up to 40 px at the default errors), too far to snap reliably among neighbours. The targets fix most
of that: the cell's targets are known objects too, so the map from where the model projects them to
where the detector finds them (an affine fit over those in view) carries every projection near its
image feature, within the object's own displacement; the tracker then searches a small radius there.

The same projection tells which model feature a pixel pick is, and so whether it moves with the hand.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from servo.calibration import Calibration
from sim.catalogue import Catalogue, Feature
from tracking.network import RigidGroup
from tracking.targets import TargetDetection

MODEL_SEARCH_PX = 15.0  # after the targets' correction: the objects' own displacement in the images
UNCORRECTED_SEARCH_PX = 45.0  # with fewer than three targets in view: the calibration's whole error
ASSOCIATE_DEG = 15.0  # and an edge this close to its projected direction
ASSOCIATE_PX = 10.0  # a pick this close to a corrected projection is that model feature (the affine fit leaves ~7 px)


class SceneModel(Protocol):
    """What the session asks of the ground's graphics model (the local model implements it)."""

    def body_pose_at(self, body: str, joints: dict[str, float]) -> tuple[np.ndarray, np.ndarray]: ...

    def moves_with_hand(self, body: str) -> bool: ...


@dataclass(frozen=True)
class Projection:
    """A catalogue feature in one image: its points, and the radius the tracker should search."""

    label: str
    camera: str
    uv: np.ndarray  # (n, 2): one point, or an edge's two ends
    search_px: float
    corrected: bool


class ModelImages:
    """Projects catalogue features into the images of one frame set, corrected by its targets."""

    def __init__(
        self,
        catalogue: Catalogue,
        model: SceneModel,
        believed: Calibration,
        joints: Mapping[str, float],
        detections: Mapping[str, list[TargetDetection]],
    ) -> None:
        self.catalogue = catalogue
        self.model = model
        self.believed = believed
        self.joints = dict(joints)
        self._maps: dict[tuple[str, bool], tuple[dict[str, np.ndarray], dict[str, np.ndarray]] | None] = {}
        self._detections = detections

    def world(self, f: Feature) -> np.ndarray:
        p, R = self.model.body_pose_at(f.body, self.joints)
        return f.points @ R.T + p

    def raw(self, f: Feature, camera: str) -> np.ndarray:
        return self.believed.camera(camera, self.joints).project(self.world(f))

    def _correction(self, camera: str, hand: bool) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]] | None:
        """Targets in ``camera`` on the same side as the feature: where the model projects them, and
        where they are found. The scene's correct the cameras' error; the hand's (the tool plate's)
        correct the kinematics' error as well, for what the hand carries. The scene's stand in for
        the hand's when fewer than three of those are seen."""
        key = (camera, hand)
        if key not in self._maps:
            found = {d.target_id: d.centre for d in self._detections.get(camera, [])}
            ref, seen = {}, {}
            for tid, centre in found.items():
                try:
                    f = self.catalogue.target(tid)
                except KeyError:
                    continue
                if self.model.moves_with_hand(f.body) != hand:
                    continue
                ref[f"t{tid}"], seen[f"t{tid}"] = self.raw(f, camera)[0], centre
            self._maps[key] = (ref, seen) if len(ref) >= 3 else None
            if self._maps[key] is None and hand:
                self._maps[key] = self._correction(camera, False)
        return self._maps[key]

    def project(self, label: str, camera: str) -> Projection:
        f = self.catalogue[label]
        uv = self.raw(f, camera)
        targets = self._correction(camera, self.model.moves_with_hand(f.body))
        if targets is None:
            return Projection(label, camera, uv, UNCORRECTED_SEARCH_PX, False)
        ref, seen = targets
        moved, why = RigidGroup({**ref, **{f"_{i}": q for i, q in enumerate(uv)}}).predict(seen)
        if why:
            return Projection(label, camera, uv, UNCORRECTED_SEARCH_PX, False)
        return Projection(label, camera, np.array([moved[f"_{i}"] for i in range(len(uv))]), MODEL_SEARCH_PX, True)

    def associate(
        self, camera: str, uv: np.ndarray, kinds: tuple[str, ...], angle_deg: float | None = None
    ) -> tuple[str, float] | None:
        """The catalogue feature of one of ``kinds`` whose corrected projection lies nearest a pick (its
        label and distance in px), or None when none is within ASSOCIATE_PX (an edge: its segment,
        running within ASSOCIATE_DEG of the picked edge's direction when that is given)."""
        best: tuple[str, float] | None = None
        for f in self.catalogue.of_kind(*kinds):
            try:
                pr = self.project(f.label, camera)
            except (KeyError, ValueError):
                continue
            if not pr.corrected:
                # no targets in view to correct it: 30-200 px off at the default errors, so near a pick by
                # chance (a finger's edge, projected by the palm camera's believed pose, once sat on l1's)
                continue
            edge = f.kind == "edge"
            if edge and angle_deg is not None:
                run = np.degrees(np.arctan2(*(pr.uv[1] - pr.uv[0])[::-1]))
                if abs((run - angle_deg + 90.0) % 180.0 - 90.0) > ASSOCIATE_DEG:
                    continue
            d = segment_distance(uv, pr.uv[0], pr.uv[1]) if edge else float(np.linalg.norm(pr.uv[0] - uv))
            if d <= ASSOCIATE_PX and (best is None or d < best[1]):
                best = (f.label, d)
        return best


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance (px) from a point to the segment from a to b."""
    ab = b - a
    t = float(np.clip((p - a) @ ab / max(ab @ ab, 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))
