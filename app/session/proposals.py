"""The match of a pick in the other camera of the rig, proposed along the epipolar line (paper 3.1).

The epipolar geometry comes from the believed calibration, or, when the operator asks for it, from the
fundamental matrix of the targets both cameras see (independent of the calibration). Candidates of the
picked type near the line are re-measured by the same trackers and ranked, best first; the operator
accepts one or picks another. The band around the line is what the calibration error allows: with the
default errors the believed line can be 50 px off, with F from targets a pixel or two.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from app.session.model import segment_distance
from app.session.picking import Snapped, corner_alternatives, snap
from tracking.stereo import (
    EpipolarMatcher,
    epipolar_line,
    fundamental_from_targets,
    pattern_peaks,
    target_correspondences,
)
from tracking.targets import TargetDetection

BELIEVED_BAND_PX = (
    60.0  # the believed line is up to ~50 px off at the default calibration errors (3 deg, 30 mm a camera)
)
TARGETS_BAND_PX = 6.0  # F from eight or more targets: a few pixels
TARGETS_LINE_PX = 1.5  # ... and a true match within about this of its line (ranked by it within the band)
PATCH_PX = 25
EDGE_TURN_DEG = 60.0  # an edge's image can turn this much between the two cameras (the ORU scene's: 42)
CORNER_SNAP_PX = 5.0


@dataclass(frozen=True)
class Proposal:
    """The candidates for a pick's match in the other image, best first."""

    camera: str  # the other camera
    line: np.ndarray  # the epipolar line there (a, b, c)
    candidates: list[Snapped]
    distances_px: list[float]  # each candidate's distance from the line
    band_px: float
    source: str  # "believed calibration" or "targets"
    note: str = ""  # a sentence when there is nothing to propose, or the best fails the check

    @property
    def best(self) -> Snapped | None:
        return self.candidates[0] if self.candidates else None


def fundamental(P_first: np.ndarray, P_second: np.ndarray) -> np.ndarray:
    """F with x2' F x1 = 0 from two projection matrices (the believed calibration)."""
    from tracking.stereo import fundamental_from_projections

    return fundamental_from_projections(P_first, P_second)


def fundamental_targets(first: list[TargetDetection], second: list[TargetDetection]) -> np.ndarray | str:
    """F from the targets both images see; a sentence when there are too few, or when they cannot fix it
    (all in one plane: a homography explains them, and a family of F with it)."""
    common = {d.target_id for d in first} & {d.target_id for d in second}
    if len(common) < 2:
        return (
            f"only {len(common)} targets are seen in both images: the fundamental matrix from targets needs "
            "8 or more corresponding points (2 targets give 10) - use the believed calibration"
        )
    try:
        F = fundamental_from_targets(first, second)
    except ValueError as e:
        return str(e)
    x1, x2, _ = target_correspondences(first, second)
    H, _ = cv2.findHomography(x1, x2, 0)
    if H is not None:
        h = np.c_[x1, np.ones(len(x1))] @ H.T
        if float(np.sqrt(np.mean(np.sum((h[:, :2] / h[:, 2:] - x2) ** 2, axis=1)))) < PLANAR_PX:
            return (
                f"the {len(common)} targets both images see lie in one plane, which leaves the fundamental "
                "matrix undetermined - use the believed calibration"
            )
    left = epipolar_rms_px(F, x1, x2)
    if left > TARGETS_RMS_PX:
        return (
            f"the fundamental matrix from the {len(common)} targets both images see leaves {left:.1f} px on "
            "them - use the believed calibration"
        )
    return F


PLANAR_PX = 1.0  # a homography this close to all the targets' points: they lie in one plane
TARGETS_RMS_PX = 1.0  # F from targets leaving more than this on them is not the geometry of the rig
EPIPOLAR_SOURCES = ("auto", "believed", "targets")  # "auto": the targets when they fix F, else the believed


def epipolar_rms_px(F: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> float:
    """Root mean square distance of the second points from their epipolar lines."""
    lines = np.c_[x1, np.ones(len(x1))] @ F.T
    d = np.abs(np.sum(lines[:, :2] * x2, axis=1) + lines[:, 2]) / np.hypot(lines[:, 0], lines[:, 1])
    return float(np.sqrt(np.mean(d**2)))


def propose(
    s: Snapped,
    image_first: np.ndarray,
    image_second: np.ndarray,
    second: str,
    F: np.ndarray,
    band_px: float,
    source: str,
    det_first: list[TargetDetection] | None = None,
    det_second: list[TargetDetection] | None = None,
    limit: int = 5,
    segment: tuple[np.ndarray, np.ndarray] | None = None,
    along: tuple[np.ndarray, np.ndarray] | None = None,
) -> Proposal:
    """Candidates in the second image for the feature ``s`` snapped in the first; with ``segment``
    (where the pick's ray runs between the cell's nearest and farthest depths) only those beside it.
    With ``along`` (one way along the epipolar plane in each image), an edge's crossings are ranked by
    the profile along the plane, not by a square patch."""
    matcher = EpipolarMatcher(
        F, band_px=band_px, patch=PATCH_PX, line_px=TARGETS_LINE_PX if source == "targets" else None
    )
    line = epipolar_line(F, s.uv)
    found: list[Snapped] = []
    if s.type == "target":
        # a target's identity is its match, wherever it lies; the others along the line follow
        same = [d for d in det_second or [] if d.target_id == s.target_id]
        corr = matcher.targets(s.uv, det_first or [], det_second or [], radius_px=2.0)
        by_pos = {tuple(np.round(d.centre, 3)): d for d in det_second or []}
        others = [by_pos.get(tuple(np.round(c.point, 3))) for c in corr.candidates]
        for d in same + [d for d in others if d is not None and d.target_id != s.target_id]:
            quality = {"residual_px": float(d.residual_px)}
            found.append(
                Snapped("target", second, d.centre.copy(), d.centre.copy(), target_id=d.target_id, quality=quality)
            )
    elif s.type == "corner":
        # a pick by a pair of arms is matched among pairs too; one that stood alone only where nothing that
        # stands alone is offered (most of the pick's cost)
        corr = matcher.corners(image_first, image_second, s.uv, pairs=s.arms is not None)
        if s.arms is None and not corr.candidates:
            corr = matcher.corners(image_first, image_second, s.uv, pairs=True)
        for c in corr.candidates:
            # the candidate is already the meet of its two edges, which can lie a few pixels from the
            # corner response the snap starts from (a blunt vertex)
            got = snap("corner", second, image_second, c.point, radius_px=CORNER_SNAP_PX)
            if isinstance(got, str):  # two vertices within reach: the one the candidate is
                alts = corner_alternatives(second, image_second, c.point, radius_px=CORNER_SNAP_PX)
                got = min((a.snapped for a in alts), key=lambda s: np.linalg.norm(s.uv - c.point), default=got)
            if isinstance(got, Snapped) and np.linalg.norm(got.uv - c.point) <= 1.0:
                found.append(got)
        # a vertex its own arms take in one image is taken so in the other (the same edges meet there):
        # for such a pick, a candidate only a chosen pair of arms takes goes after those that stand alone.
        # Not the other way: a pair chosen where a neighbour beside an arm is seen in one view only
        found.sort(key=lambda c: s.arms is None and c.arms is not None)
    elif s.type == "edge":
        # the epipolar line of the edge's point crosses the matching edge at the matching point
        crossings = matcher.contour_crossings(image_second, s.uv)
        corr = (
            matcher.crossings_by_profile(image_first, image_second, s.uv, crossings, along)
            if along is not None
            else matcher.points(image_first, image_second, s.uv, crossings)
        )
        for c in corr.candidates:
            got = snap("edge", second, image_second, c.point, radius_px=3.0)
            if isinstance(got, Snapped) and _turned_deg(got.angle_deg, s.angle_deg) < EDGE_TURN_DEG:
                found.append(got)
    elif s.type == "pattern":
        for q in pattern_peaks(image_first, image_second, s.uv, line, band_px, PATCH_PX):
            got = snap("pattern", second, image_second, q)
            if isinstance(got, Snapped):
                found.append(got)
    # fixed points have no appearance to match: the operator picks on the line
    if segment is not None and s.type != "target":
        # the segment comes from the believed cameras, whichever F drew the line: their error bounds it.
        # Across a line from the targets (a pixel off, where the segment may be 60 px off) only how far
        # along the line it reaches counts
        across = source == "believed calibration"
        found = [c for c in found if _beside(c.uv, segment, line, across) <= BELIEVED_BAND_PX]
    found = _unique(found)[:limit]
    dist = [float(abs(line[:2] @ c.uv + line[2])) for c in found]
    note = ""
    if found and dist[0] > band_px:
        note = (
            f"the best candidate lies {dist[0]:.0f} px from the epipolar line, more than the {band_px:.0f} px the "
            "calibration error allows: check the calibration (or use the epipolar geometry from targets)"
        )
    if s.type == "fixed":
        note = f"a fixed point has nothing to match: pick it in {second} on the epipolar line shown"
    elif not found:
        note = (
            f"nothing of the kind picked lies within {band_px:.0f} px of the epipolar line in {second}: "
            "pick the match yourself"
        )
    return Proposal(second, line, found, dist, band_px, source, note)


def epipolar_check(F: np.ndarray, first_uv: np.ndarray, second_uv: np.ndarray, band_px: float) -> str:
    """A sentence when a match lies farther from the epipolar line than the calibration error allows."""
    line = epipolar_line(F, first_uv)
    d = float(abs(line[:2] @ second_uv + line[2]))
    if d > band_px:
        return (
            f"the match is {d:.0f} px from the epipolar line, more than the {band_px:.0f} px the calibration "
            "error allows: it is probably not the same physical feature"
        )
    return ""


def _beside(uv: np.ndarray, segment: tuple[np.ndarray, np.ndarray], line: np.ndarray, across: bool) -> float:
    """How far ``uv`` lies from the depth segment; without ``across``, only along ``line``: beyond the
    segment's ends as projected onto it."""
    if across:
        return segment_distance(uv, *segment)
    d = np.array([-line[1], line[0]])
    t = sorted(float(d @ e) for e in segment)
    at = float(d @ uv)
    return max(t[0] - at, at - t[1], 0.0)


def _turned_deg(a: float | None, b: float | None) -> float:
    if a is None or b is None:
        return 0.0
    d = abs((a - b + 90.0) % 180.0 - 90.0)
    return float(d)


def _unique(found: list[Snapped], tol_px: float = 1.5) -> list[Snapped]:
    out: list[Snapped] = []
    for f in found:
        if all(np.linalg.norm(f.uv - g.uv) > tol_px for g in out):
            out.append(f)
    return out


# an edge that runs within this of the epipolar line has no crossing worth the name: judged at its point
PARALLEL_DEG = 10.0
REACH_PX = 250.0  # a crossing farther along the edge than this is not looked for (the edge ends first)


def at_crossing(s: Snapped, epipolar: np.ndarray, image: np.ndarray) -> Snapped:
    """An edge's match taken where its line crosses the epipolar line: the point that corresponds to the
    first pick's, found there by the edge's own tracker. The edge itself (at its point) when the two
    run nearly parallel, or when the edge does not reach the crossing: then its distance from the line is
    what the check judges, as for a point."""
    if s.line is None or s.angle_deg is None:
        return s
    direction = np.array([-s.line[1], s.line[0]])
    across = np.array(epipolar[:2]) / np.linalg.norm(epipolar[:2])
    if abs(direction @ across) < np.sin(np.radians(PARALLEL_DEG)):
        return s
    x = np.cross(s.line, epipolar)
    if abs(x[2]) < 1e-12:
        return s
    crossing = x[:2] / x[2]
    if np.linalg.norm(crossing - s.uv) > REACH_PX:
        return s
    got = snap("edge", s.camera, image, crossing, radius_px=3.0)
    if not isinstance(got, Snapped) or _turned_deg(got.angle_deg, s.angle_deg) > 5.0:
        return s
    if abs(s.line[:2] @ got.uv + s.line[2]) > 2.0:  # another edge at the crossing, not this one's run
        return s
    return got


def placed(prop: Proposal, image: np.ndarray, first_type: str) -> Proposal:
    """The proposal as the operator is offered it: edges at their crossings with the epipolar line, and
    only candidates that accepting would not refuse (a target's identity settles it wherever it lies)."""
    cands = [at_crossing(c, prop.line, image) for c in prop.candidates] if first_type == "edge" else prop.candidates
    dist = [float(abs(prop.line[:2] @ c.uv + prop.line[2])) for c in cands]
    if first_type == "target":
        return replace(prop, candidates=list(cands), distances_px=dist)
    keep = [i for i, d in enumerate(dist) if d <= prop.band_px]
    note = prop.note
    if not keep and cands:
        note = (
            f"the nearest candidate lies {min(dist):.0f} px from the epipolar line, more than the "
            f"{prop.band_px:.0f} px the calibration error allows, and is not offered: check the calibration "
            "(or use the epipolar geometry from targets), or pick the match yourself"
        )
    elif keep and prop.note.startswith("the best candidate lies"):
        note = ""
    return replace(prop, candidates=[cands[i] for i in keep], distances_px=[dist[i] for i in keep], note=note)
