"""A pick on an image, snapped to the feature the operator asked for (paper section 3.1).

The operator clicks near a feature; the trackers look for one of the asked type within a radius of
the click and either lock onto it, reporting its quality, or say why not in a sentence (no edge there,
a second edge close by, too near the border, too weak). Nothing here is tracking math: it asks the
trackers' own initialisation, which is what the remote will do with the same click.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from tracking.corners import ARM_WINDOWS, Corner, arm_pairs
from tracking.edge_measure import measure_edges
from tracking.edges import NARROW_SEARCH_PX, EdgeGeometry, EdgeSegment, EdgeState, click_gradients
from tracking.ssd import SSDPattern
from tracking.targets import TargetDetection, TargetDetector
from tracking.window import to_grey

PICK_TYPES: tuple[str, ...] = ("target", "corner", "edge", "pattern", "fixed")
POINT_TYPES: tuple[str, ...] = ("target", "corner", "pattern", "fixed")
LINE_TYPES: tuple[str, ...] = ("edge",)
SNAP_RADIUS_PX = 12.0
STROKE_MIN_PX = 5.0  # a drag shorter than this is a click
# the narrowest search across a stroked edge: the stroke says where the edge runs to a hand's pixel or two,
# and a parallel edge 6 px away stays out of the 7 px mask's reach
STROKE_SEARCH_PX = 3
STROKE_TURN_DEG = 10.0  # a stroke picks only an edge within this of its own direction


@dataclass(frozen=True)
class Snapped:
    """A feature found at a pick in one image."""

    type: str  # one of PICK_TYPES
    camera: str
    uv: np.ndarray  # (2,): the point, or the edge's point nearest the click
    click: np.ndarray  # (2,): where the operator clicked
    angle_deg: float | None = None  # an edge's direction in the image
    line: np.ndarray | None = None  # an edge's image line (a, b, c), unit (a, b)
    target_id: int | None = None
    quality: dict[str, float] = field(default_factory=dict)  # contrast, residual, texture ...
    search_px: int | None = None  # an edge's search across itself, when narrower than the tracker's default
    # a corner's two arms (deg, away from the vertex) and their windows' length and search (px), when the
    # pick had to say which edges meet there (a vertex with more, an arm beside a parallel edge)
    arms: tuple[float, float, int, int, float] | None = None  # (deg, deg, length, search, gap)

    @property
    def moved_px(self) -> float:
        """How far the snap moved from the click (for an edge: the click's distance from the line)."""
        if self.line is not None:
            return float(abs(self.line[:2] @ self.click + self.line[2]))
        return float(np.linalg.norm(self.uv - self.click))

    @property
    def kind(self) -> str:
        return "line" if self.type in LINE_TYPES else "point"

    def describe(self) -> str:
        what = f"target {self.target_id}" if self.target_id is not None else self.type
        q = ", ".join(f"{k} {v:.2f}" for k, v in self.quality.items())
        return f"{what} at ({self.uv[0]:.1f}, {self.uv[1]:.1f}) in {self.camera}" + (f" ({q})" if q else "")


def snap(
    kind: str,
    camera: str,
    image: np.ndarray,
    click: np.ndarray,
    radius_px: float = SNAP_RADIUS_PX,
    detections: list[TargetDetection] | None = None,
) -> Snapped | str:
    """The feature of type ``kind`` nearest ``click`` in ``image``, or a sentence saying why there is none."""
    click = np.asarray(click, float)
    h, w = image.shape[:2]
    if not (0 <= click[0] <= w - 1 and 0 <= click[1] <= h - 1):
        return f"the click ({click[0]:.0f}, {click[1]:.0f}) is outside the {camera} image ({w} x {h})"
    if kind == "target":
        found = detections if detections is not None else TargetDetector().detect(image)
        near = [d for d in found if np.linalg.norm(d.centre - click) <= radius_px]
        if not near:
            return f"no target within {radius_px:.0f} px of the click in {camera}"
        d = min(near, key=lambda d: np.linalg.norm(d.centre - click))
        return Snapped(
            "target",
            camera,
            d.centre.copy(),
            click,
            target_id=d.target_id,
            quality={"residual_px": float(d.residual_px)},
        )
    if kind == "corner":
        return _snap_corner(camera, image, click, radius_px)
    if kind == "edge":
        return _snap_edge(camera, image, click, radius_px)
    if kind == "pattern":
        p = SSDPattern(levels=2, name=f"pattern in {camera}")
        v = p.initialise(image, click)
        if not v:
            return v.reason
        return Snapped("pattern", camera, click.copy(), click)
    if kind == "fixed":
        return Snapped("fixed", camera, click.copy(), click)
    return f"unknown feature type {kind!r}; known: {', '.join(PICK_TYPES)}"


def _snap_corner(camera: str, image: np.ndarray, click: np.ndarray, radius_px: float) -> Snapped | str:
    """The corner nearest the click. Where the tracker's own start refuses it, the pairs of the vertex's
    arms are tried (``tracking.corners.arm_pairs``): taken when they all give one point (a vertex with a
    third edge, an arm with a parallel edge beside it), the best-conditioned pair going to the remote;
    when they give several points, a refusal that says so (the session offers them, ``corner_alternatives``)."""
    c = Corner(click_radius_px=radius_px, name=f"corner in {camera}")
    v = c.initialise(image, click)
    if v:
        return _corner_snapped(camera, c, click, chosen=False)
    alts = corner_alternatives(camera, image, click, radius_px)
    if alts and all(np.linalg.norm(a.snapped.uv - alts[0].snapped.uv) <= 1.5 for a in alts):
        return max((a.snapped for a in alts), key=_conditioning)
    if alts:
        return f"{v.reason}; {len(alts)} corners fit the click"
    return v.reason


def _conditioning(s: Snapped) -> tuple[float, float]:
    """A corner's pair of arms ranked: rows that agree, then an opening near a right angle."""
    return round(s.quality["row_agreement"], 1), float(np.sin(np.radians(s.quality["opening_deg"])))


def _corner_snapped(camera: str, c: Corner, click: np.ndarray, chosen: bool) -> Snapped:
    s = c.state
    g = c.geometry
    arms = (float(np.degrees(s.arms[0])), float(np.degrees(s.arms[1])), g.length, g.search, c.gap)
    return Snapped(
        "corner",
        camera,
        s.point.copy(),
        click,
        quality={"opening_deg": s.opening_deg, "row_agreement": float(s.quality)},
        arms=arms if chosen else None,
    )


def corner_alternatives(
    camera: str, image: np.ndarray, click: np.ndarray, radius_px: float = SNAP_RADIUS_PX
) -> list[Alternative]:
    """Every corner that fits a click as a pair of its vertex's arms, nearest first, each with its reason."""
    click = np.asarray(click, float)
    out = []
    for c in arm_pairs(image, click, radius_px, name=f"corner in {camera}"):
        s = _corner_snapped(camera, c, click, chosen=True)
        a0, a1, length, search, gap = s.arms
        own = (length, search, gap) == ARM_WINDOWS[0]
        note = "" if own else f", arms tracked in {length} px windows {gap:.0f} px out with a {search} px search"
        out.append(
            Alternative(
                s,
                f"a corner {np.linalg.norm(s.uv - click):.1f} px from the click, its edges running at "
                f"{a0 % 360:.0f} and {a1 % 360:.0f} deg (opening {s.quality['opening_deg']:.0f}){note}",
            )
        )
    return out


def _snap_edge(camera: str, image: np.ndarray, click: np.ndarray, radius_px: float) -> Snapped | str:
    """The edge nearest the click, snapped with the remote's own window at its foot; one with a second
    edge beside it tried with the narrow search before it is refused as ambiguous."""
    e = EdgeSegment(name=f"edge in {camera}")
    v = e.at_click(image, click, radius_px)
    search = None
    if v:
        # the remote starts its window at the edge's foot, not at the click: it must accept it there
        foot = click - (e.state.line[:2] @ click + e.state.line[2]) * e.state.line[:2]
        again = EdgeSegment(name=f"edge in {camera}").initialise(image, foot, e.state.angle)
        v = v if again or not again.ambiguous else again
    if not v and v.ambiguous:
        e = EdgeSegment(EdgeGeometry(search=NARROW_SEARCH_PX), name=f"edge in {camera}")
        narrow = e.at_click(image, click, radius_px)
        v, search = (narrow, NARROW_SEARCH_PX) if narrow else (v, None)
    if not v:
        return v.reason
    return _edge_snapped(camera, e.state, click, search)


def _edge_snapped(camera: str, s: EdgeState, at: np.ndarray, search: int | None) -> Snapped:
    """An edge found at ``at``: its point nearest there (where the operator meant it), its line and
    its quality, and its search across when narrower than the tracker's default."""
    foot = at - (s.line[:2] @ at + s.line[2]) * s.line[:2]
    return Snapped(
        "edge",
        camera,
        foot,
        at,
        angle_deg=float(np.degrees(s.angle)),
        line=s.line.copy(),
        quality={
            "contrast": abs(float(s.contrast)),
            "residual_px": float(s.residual_px),
            "row_agreement": float(s.quality),
        },
        search_px=search,
    )


def snap_stroke(camera: str, image: np.ndarray, start: np.ndarray, end: np.ndarray) -> Snapped | str:
    """The edge the operator drew a stroke along, start to end: only an edge within 10 degrees of the
    stroke, looked for across its middle (then a third and two thirds along), nearest the stroke's
    line. Beside another parallel edge the search across narrows (the tracker's default, then 6 px, then
    3 px) before it says "ambiguous"; the narrowest that stood alone goes to the remote with the edge."""
    a, b = np.asarray(start, float), np.asarray(end, float)
    if np.linalg.norm(b - a) < STROKE_MIN_PX:
        return snap("edge", camera, image, a)
    h, w = image.shape[:2]
    for p in (a, b):
        if not (0 <= p[0] <= w - 1 and 0 <= p[1] <= h - 1):
            return f"the stroke's end ({p[0]:.0f}, {p[1]:.0f}) is outside the {camera} image ({w} x {h})"
    d = b - a
    angle = float(np.arctan2(d[1], d[0]))
    reason = ""
    for t in (0.5, 1 / 3, 2 / 3):
        at = a + t * d
        for search in (EdgeGeometry.search, NARROW_SEARCH_PX, STROKE_SEARCH_PX):
            e = EdgeSegment(EdgeGeometry(search=search), max_turn_deg=STROKE_TURN_DEG, name=f"edge in {camera}")
            v = e.initialise(image, at, angle)
            if v:
                return _edge_snapped(camera, e.state, at, None if search == EdgeGeometry.search else search)
            reason = reason or v.reason
            if not v.ambiguous:
                break
    return reason


def target_by_id(
    image: np.ndarray, camera: str, target_id: int, detections: list[TargetDetection] | None = None
) -> Snapped | str:
    """A target found by its identity anywhere in the image."""
    found = detections if detections is not None else TargetDetector().detect(image)
    for d in found:
        if d.target_id == target_id:
            return Snapped(
                "target",
                camera,
                d.centre.copy(),
                d.centre.copy(),
                target_id=target_id,
                quality={"residual_px": float(d.residual_px)},
            )
    return f"target {target_id} is not seen in {camera}"


@dataclass(frozen=True)
class Alternative:
    """One of the features that fit a click, with why it is offered (the page numbers them from 1)."""

    snapped: Snapped
    reason: str


# an edge's direction bins at a click (degrees): the strong gradients within reach vote, by magnitude
_DIRECTION_BIN_DEG = 10.0


def edge_alternatives(
    camera: str, image: np.ndarray, click: np.ndarray, radius_px: float = SNAP_RADIUS_PX
) -> list[Alternative]:
    """Every edge that fits a click, nearest first: parallel edges a few pixels apart, or edges of other
    directions through the click's reach (a vertex). Each is snapped as a stroke along it would be (its
    own narrow search where a neighbour stands beside it), so taking one picks that one."""
    grey = to_grey(image)
    click = np.asarray(click, float)
    g = click_gradients(grey, click, radius_px)
    if g is None:
        return []
    r = int(np.ceil(radius_px)) + 2
    gx, gy, mag = g.gx, g.gy, g.mag
    near = (g.dist <= radius_px) & (mag >= 6.0)
    if not near.any():
        return []
    # the directions the strong gradients there run across (an edge runs at right angles to its gradient)
    theta = (np.degrees(np.arctan2(gy[near], gx[near])) + 90.0) % 180.0
    bins = int(180 / _DIRECTION_BIN_DEG)
    hist = np.bincount((theta / _DIRECTION_BIN_DEG).astype(int) % bins, mag[near], bins)
    smooth = hist + 0.5 * (np.roll(hist, 1) + np.roll(hist, -1))
    peaks = [i for i in range(bins) if smooth[i] >= smooth[i - 1] and smooth[i] > smooth[(i + 1) % bins]]
    peaks = [i for i in peaks if smooth[i] >= 0.2 * smooth.max()]
    found: list[Snapped] = []
    for i in sorted(peaks, key=lambda i: -smooth[i])[:3]:
        # the mean angle of the bin's votes, as a direction in the image
        sel = ((theta / _DIRECTION_BIN_DEG).astype(int) % bins) == i
        a = np.radians(
            float(np.average(theta[sel], weights=mag[near][sel])) if sel.any() else (i + 0.5) * _DIRECTION_BIN_DEG
        )
        d, n = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
        win = EdgeGeometry(search=r).window(click, a)
        if not win.inside(grey.shape):
            continue
        q = measure_edges(grey, EdgeGeometry(search=r), [win], np.zeros(1)).response[0].mean(0)
        ex, _ = win.axes()
        sign = float(np.sign(ex @ n)) or 1.0
        for j in range(1, len(q) - 1):
            if abs(q[j]) < 12.0 or abs(q[j]) < abs(q[j - 1]) or abs(q[j]) < abs(q[j + 1]):
                continue
            at = click + sign * (j - r) * n
            # where its rows agree best, at the click or a little along either way: beside a vertex the
            # window at the click runs past the edge's end, and a tracker there stands on the margin
            tries = [snap_stroke(camera, grey, p - 10.0 * d, p + 10.0 * d) for p in (at, at - 8.0 * d, at + 8.0 * d)]
            good = [g for g in tries if isinstance(g, Snapped) and abs(g.line[:2] @ click + g.line[2]) <= radius_px]
            if good:
                found.append(max(good, key=lambda g: g.quality["row_agreement"] - 0.01 * float(g is not good[0])))
    out: list[Snapped] = []
    for s in sorted(found, key=lambda s: abs(s.line[:2] @ click + s.line[2])):
        same = any(abs(o.line[:2] @ s.uv + o.line[2]) < 1.5 and _turn_deg(o.angle_deg, s.angle_deg) < 5.0 for o in out)
        if not same:
            out.append(replace(s, click=click))
    return [Alternative(s, _why(s, click)) for s in out]


def _turn_deg(a: float, b: float) -> float:
    return float(abs((a - b + 90.0) % 180.0 - 90.0))


def _why(s: Snapped, click: np.ndarray) -> str:
    off = float(s.line[:2] @ click + s.line[2])
    run = s.angle_deg % 180.0
    to = s.uv - click
    side = ("right" if to[0] > 0 else "left") if abs(to[0]) >= abs(to[1]) else ("below" if to[1] > 0 else "above")
    where = "through the click" if abs(off) < 0.75 else f"{abs(off):.1f} px {side} of the click"
    return f"an edge {where}, running at {run:.0f} deg, contrast {s.quality.get('contrast', 0.0):.0f}" + (
        f", tracked with a {s.search_px} px search (a neighbour beside it)" if s.search_px else ""
    )
