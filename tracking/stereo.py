"""Stereo correspondence (paper section 3.1): epipolar geometry and ranked candidates.

The operator picks a feature in one image; the system offers its match in the other, found along
the epipolar line and ranked, with the alternatives kept for the operator to accept or override.
The fundamental matrix comes from the believed calibration (two 3 x 4 projection matrices) or,
weakly calibrated, from eight or more target correspondences (Hartley's normalised 8-point).

Convention: x2' F x1 = 0 for a point x1 in the first image and its match x2 in the second.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from tracking.targets import TargetDetection
from tracking.window import to_grey


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def fundamental_from_projections(P1: np.ndarray, P2: np.ndarray) -> np.ndarray:
    """F of two cameras from their projection matrices: F = [e2]x P2 P1+ (Hartley & Zisserman 9.1)."""
    _, _, vt = np.linalg.svd(P1)
    c1 = vt[-1]  # the first camera's centre, homogeneous
    e2 = P2 @ c1
    F = skew(e2) @ P2 @ np.linalg.pinv(P1)
    return F / np.linalg.norm(F)


def eight_point(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Normalised 8-point F from n >= 8 correspondences (n, 2), with rank 2 enforced."""
    x1, x2 = np.asarray(x1, float), np.asarray(x2, float)
    if len(x1) < 8 or len(x1) != len(x2):
        raise ValueError(f"the 8-point algorithm needs at least 8 correspondences, got {len(x1)}")
    T1, T2 = _normaliser(x1), _normaliser(x2)
    a = (np.c_[x1, np.ones(len(x1))]) @ T1.T
    b = (np.c_[x2, np.ones(len(x2))]) @ T2.T
    A = np.einsum("ni,nj->nij", b, a).reshape(len(a), 9)
    _, s, vt = np.linalg.svd(A)
    if s[7] < 1e-8 * s[0]:  # a second null vector: F is not determined
        raise ValueError("the correspondences are degenerate (collinear or coplanar with a camera centre)")
    F = vt[-1].reshape(3, 3)
    u, d, vt = np.linalg.svd(F)
    F = u @ np.diag([d[0], d[1], 0.0]) @ vt
    F = T2.T @ F @ T1
    return F / np.linalg.norm(F)


def _normaliser(x: np.ndarray) -> np.ndarray:
    c = x.mean(axis=0)
    s = np.sqrt(2) / np.mean(np.linalg.norm(x - c, axis=1))
    return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1]])


def target_correspondences(
    left: list[TargetDetection], right: list[TargetDetection]
) -> tuple[np.ndarray, np.ndarray, int]:
    """The centres and corners of the targets seen in both images, as point pairs, and how many targets."""
    a = {d.target_id: d for d in left}
    b = {d.target_id: d for d in right}
    common = sorted(set(a) & set(b))
    if not common:
        return np.empty((0, 2)), np.empty((0, 2)), 0
    x1 = np.concatenate([np.vstack([a[i].centre, a[i].corners]) for i in common])
    x2 = np.concatenate([np.vstack([b[i].centre, b[i].corners]) for i in common])
    return x1, x2, len(common)


def fundamental_from_targets(left: list[TargetDetection], right: list[TargetDetection]) -> np.ndarray:
    """Weak calibration from the scene: F from the centres and corners of targets seen in both images."""
    x1, x2, n = target_correspondences(left, right)
    if n < 3:
        raise ValueError(f"only {n} targets are seen by both cameras: at least 3 are needed for the fundamental matrix")
    return eight_point(x1, x2)


def epipolar_line(F: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The line in the second image on which the match of p (first image) lies, (a, b) unit."""
    l = F @ np.array([p[0], p[1], 1.0])
    return l / np.hypot(l[0], l[1])


@dataclass(frozen=True)
class Candidate:
    point: np.ndarray  # (2,) px in the second image
    score: float  # higher is better
    epipolar_px: float  # distance from the epipolar line
    similarity: float  # normalised cross-correlation of the neighbourhoods, -1..1


@dataclass(frozen=True)
class Correspondence:
    line: np.ndarray  # the epipolar line in the second image
    candidates: list[Candidate]  # best first; empty when nothing lies along the line

    @property
    def best(self) -> Candidate | None:
        return self.candidates[0] if self.candidates else None

    def reason(self) -> str:
        if not self.candidates:
            return "nothing along the epipolar line in the other image looks like the feature picked"
        return ""


PAIRED_CANDIDATES = 4  # refused corner points of the band tried as pairs of arms, most alike the pick first


class EpipolarMatcher:
    """Finds the match of a picked point in the other image, ranked by epipolar distance and looks.

    ``band_px`` must cover the epipolar line's error: with the believed calibration's 3 degrees of
    camera rotation the line can be 30 px off; with F from targets it is within a pixel or two.
    """

    def __init__(self, F: np.ndarray, band_px: float = 40.0, patch: int = 25, line_px: float | None = None) -> None:
        self.F = F
        self.band = band_px
        self.half = patch // 2
        # how far a true match lies from the line, when F is known that well (from targets: a pixel or
        # two): a candidate beyond it loses against looks too, not only at a tie
        self.line_px = line_px

    def corners(self, image1: np.ndarray, image2: np.ndarray, p: np.ndarray, pairs: bool = False) -> Correspondence:
        """Candidates for a corner picked at p: where two contours meet on its epipolar line.

        Corner points of the second image near the line are re-measured as two-edge corners (so a
        candidate is where it really is, not where a corner detector's window put it) and kept when
        they still lie within the band. With ``pairs``, a point its own arms refuse is tried as pairs of
        its arms (``tracking.corners.arm_pairs``), the PAIRED_CANDIDATES that look most like the pick.
        """
        from tracking.corners import Corner, arm_pairs  # a corner is the network of two edges

        g1, g2 = to_grey(image1), to_grey(image2)
        p = np.asarray(p, float)
        l = epipolar_line(self.F, p)
        # looked for in the band only: over the whole image, a textured scene's (the targets') strongest
        # corners fill any count before a plain box vertex beside the line gets in
        h, w = g2.shape
        mask = np.zeros((h, w), np.uint8)
        foot, along = -l[2] * l[:2], np.array([-l[1], l[0]]) * 2 * (w + h)
        ends = [tuple(round(x) for x in foot + k * along) for k in (-1, 1)]
        cv2.line(mask, ends[0], ends[1], 1, thickness=int(2 * (self.band + 4.0)) + 1)
        pts = cv2.goodFeaturesToTrack(g2, maxCorners=400, qualityLevel=0.01, minDistance=3, blockSize=5, mask=mask)
        pts = np.empty((0, 2)) if pts is None else pts.reshape(-1, 2).astype(float)
        near = pts[np.abs(pts @ l[:2] + l[2]) <= self.band + 4.0]
        refined: list[np.ndarray] = []
        refused: list[np.ndarray] = []
        for q in near:
            c = Corner(click_radius_px=4.0)
            if c.initialise(g2, q):
                refined.append(c.state.point)
            else:
                refused.append(q)
        if pairs and refused:
            # a vertex its own arms refuse (a third edge, a neighbour beside an arm): its pairs of arms, at
            # the points that look most like the pick (a pair costs a few ms, and the band holds dozens)
            ref = _patch(g1, p, self.half)
            sim = [_ncc(ref, _patch(g2, q, self.half)) for q in refused]
            order = sorted(range(len(refused)), key=lambda i: -(sim[i] if sim[i] is not None else -2.0))
            for i in order[:PAIRED_CANDIDATES]:
                refined += [a.state.point for a in arm_pairs(g2, refused[i], 4.0, responses=1)]
        kept: list[np.ndarray] = []
        for x in refined:
            if not any(np.linalg.norm(x - r) < 1.0 for r in kept):
                kept.append(x)
        return self._rank(g1, g2, p, np.array(kept).reshape(-1, 2))

    def points(self, image1: np.ndarray, image2: np.ndarray, p: np.ndarray, candidates: np.ndarray) -> Correspondence:
        """Rank given candidate points of the second image (contour crossings, say) by looks and line."""
        return self._rank(to_grey(image1), to_grey(image2), np.asarray(p, float), np.asarray(candidates, float))

    def targets(
        self, p: np.ndarray, left: list[TargetDetection], right: list[TargetDetection], radius_px: float = 12.0
    ) -> Correspondence:
        """A target picked at p: the target under the click, matched along the line, identity first.

        A target's identity is part of its appearance, so the same id ranks first when it lies in the
        band; the other targets along the line follow as alternatives.
        """
        p = np.asarray(p, float)
        picked = min(left, key=lambda d: np.linalg.norm(d.centre - p), default=None)
        if picked is None or np.linalg.norm(picked.centre - p) > radius_px:
            return Correspondence(epipolar_line(self.F, p), [])
        l = epipolar_line(self.F, picked.centre)
        out = []
        for d in right:
            dist = abs(d.centre @ l[:2] + l[2])
            if dist <= self.band:
                same = 1.0 if d.target_id == picked.target_id else 0.0
                out.append(Candidate(d.centre.copy(), same - 0.5 * dist / self.band, float(dist), same))
        out.sort(key=lambda c: -c.score)
        return Correspondence(l, out)

    def contour_crossings(self, image2: np.ndarray, p: np.ndarray, min_contrast: float = 20.0) -> np.ndarray:
        """Where the epipolar line of p crosses contrast edges in the second image (a point on a contour)."""
        g2 = to_grey(image2)
        l = epipolar_line(self.F, p)
        h, w = g2.shape
        d = np.array([-l[1], l[0]])
        p0 = -l[2] * l[:2]  # the point of the line nearest the origin
        t = np.arange(-2 * (w + h), 2 * (w + h), 0.5)
        pts = p0 + t[:, None] * d
        inside = (pts[:, 0] >= 1) & (pts[:, 0] <= w - 2) & (pts[:, 1] >= 1) & (pts[:, 1] <= h - 2)
        pts = pts[inside]
        if len(pts) < 3:
            return np.empty((0, 2))
        prof = cv2.remap(g2, pts[:, 0].astype(np.float32)[None], pts[:, 1].astype(np.float32)[None], cv2.INTER_LINEAR)[
            0
        ]
        prof = np.convolve(prof, np.ones(3) / 3, mode="same")
        grad = np.abs(np.gradient(prof)) * 2  # per px (samples are 0.5 px apart)
        peaks = (grad[1:-1] >= grad[:-2]) & (grad[1:-1] > grad[2:]) & (grad[1:-1] > min_contrast / 3)
        return pts[1:-1][peaks]

    def crossings_by_profile(
        self,
        image1: np.ndarray,
        image2: np.ndarray,
        p: np.ndarray,
        candidates: np.ndarray,
        along: tuple[np.ndarray, np.ndarray],
    ) -> Correspondence:
        """Rank an edge's crossings of the epipolar line by the grey profile along the line around them.

        Parallel edges a few pixels apart look alike in a square patch: each holds both. The profile
        along the epipolar plane holds the order of everything the plane cuts on either side of the
        edge (the next edges, the faces between them), and that order is the same in both images. The
        profile in the first image runs ``along[0]`` from p; in the second ``along[1]`` from each
        candidate, the two directions the same way along the plane. The second's is stretched by a
        few factors (the plane cut at another slant), the best kept."""
        g1, g2 = to_grey(image1), to_grey(image2)
        p = np.asarray(p, float)
        l = epipolar_line(self.F, p)
        on_l = -l[2] * l[:2]  # a point of the line in the second image: its epipolar line in the first
        l1 = self.F.T @ np.array([on_l[0], on_l[1], 1.0])  # runs through p, along the same plane
        d1, d2 = np.array([-l1[1], l1[0]]) / np.hypot(l1[0], l1[1]), np.array([-l[1], l[0]])
        d1 = d1 if d1 @ along[0] >= 0 else -d1
        d2 = d2 if d2 @ along[1] >= 0 else -d2
        t = np.arange(-PROFILE_REACH_PX, PROFILE_REACH_PX + 1.0)
        ref = _profile(g1, p[None] + t[:, None] * d1)
        out = []
        for q in np.asarray(candidates, float).reshape(-1, 2):
            dq = float(abs(q @ l[:2] + l[2]))
            if dq > self.band:
                continue
            sims = [_profile_ncc(ref, _profile(g2, q[None] + k * t[:, None] * d2)) for k in PROFILE_STRETCH]
            sims = [s for s in sims if s is not None]
            if not sims:
                continue
            sim = max(sims)
            out.append(Candidate(q, float(sim - 0.5 * dq / self.band), dq, float(sim)))
        out.sort(key=lambda c: -c.score)
        return Correspondence(l, out)

    def _rank(self, g1: np.ndarray, g2: np.ndarray, p: np.ndarray, pts: np.ndarray) -> Correspondence:
        l = epipolar_line(self.F, p)
        if len(pts) == 0:
            return Correspondence(l, [])
        dist = np.abs(pts @ l[:2] + l[2])
        near = pts[dist <= self.band]
        dist = dist[dist <= self.band]
        ref = _patch(g1, p, self.half)
        out = []
        for q, dq in zip(near, dist, strict=True):
            sim = _ncc(ref, _patch(g2, q, self.half))
            if sim is None:
                continue
            # looks count most; the epipolar distance breaks ties and keeps far ones down
            score = sim - 0.5 * dq / self.band - (0.0 if self.line_px is None else 0.5 * (dq / self.line_px) ** 2)
            out.append(Candidate(q, float(score), float(dq), float(sim)))
        out.sort(key=lambda c: -c.score)
        return Correspondence(l, out)


PROFILE_REACH_PX = 40.0  # each side of the edge: a few neighbouring edges and the faces between
PROFILE_STRETCH = (0.8, 0.9, 1.0, 1.12, 1.25)


def _profile(g: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Grey levels at ``pts`` (bilinear); NaN where the run leaves the image."""
    h, w = g.shape
    xy = pts.astype(np.float32)
    out = cv2.remap(g, xy[:, 0][None], xy[:, 1][None], cv2.INTER_LINEAR)[0].astype(float)
    outside = (pts[:, 0] < 0) | (pts[:, 1] < 0) | (pts[:, 0] > w - 1) | (pts[:, 1] > h - 1)
    out[outside] = np.nan
    return out


def _profile_ncc(a: np.ndarray, b: np.ndarray, min_samples: int = 30) -> float | None:
    """Normalised cross-correlation of two profiles over the samples both have."""
    both = np.isfinite(a) & np.isfinite(b)
    if both.sum() < min_samples:
        return None
    return _ncc(a[both], b[both])


def _patch(g: np.ndarray, p: np.ndarray, half: int) -> np.ndarray | None:
    n = 2 * half + 1
    h, w = g.shape
    if not (half <= p[0] <= w - 1 - half and half <= p[1] <= h - 1 - half):
        return None
    return cv2.getRectSubPix(g, (n, n), (float(p[0]), float(p[1])))


def _ncc(a: np.ndarray | None, b: np.ndarray | None) -> float | None:
    if a is None or b is None:
        return None
    a = a - a.mean()
    b = b - b.mean()
    den = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / den) if den > 1e-6 else None


def pattern_peaks(
    image1: np.ndarray,
    image2: np.ndarray,
    p: np.ndarray,
    line: np.ndarray,
    band: float,
    patch_px: int = 25,
    count: int = 5,
) -> list[np.ndarray]:
    """Where the pattern around p looks most alike in the second image, within the band of the line:
    normalised cross-correlation over the band's bounding box, its local maxima best first."""
    g1, g2 = to_grey(image1), to_grey(image2)
    half = patch_px // 2
    if not (half <= p[0] < g1.shape[1] - half and half <= p[1] < g1.shape[0] - half):
        return []
    tpl = cv2.getRectSubPix(g1, (patch_px, patch_px), (float(p[0]), float(p[1])))
    score = cv2.matchTemplate(g2, tpl, cv2.TM_CCOEFF_NORMED)  # score[y, x] for the patch centred (x+half, y+half)
    vv, uu = np.mgrid[0 : score.shape[0], 0 : score.shape[1]]
    dist = np.abs((uu + half) * line[0] + (vv + half) * line[1] + line[2])
    score = np.where(dist <= band, score, -1.0)
    peaks = (score == cv2.dilate(score, np.ones((7, 7), np.uint8))) & (score > 0.5)
    ys, xs = np.nonzero(peaks)
    order = np.argsort(-score[ys, xs])[:count]
    return [np.array([xs[i] + half, ys[i] + half], float) for i in order]
