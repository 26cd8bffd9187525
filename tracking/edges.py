"""Edge segments: an oriented window along a contrast edge (XVision's basic contour feature).

Across the edge, every row of the window is convolved with a derivative mask (a derivative of a
Gaussian ``mask`` px wide), searching +-``search`` px; the response peak is located to sub-pixel
precision by the centroid of the image derivative around it. A robust straight-line fit through
the row peaks gives position and angle; rows with weak or inconsistent peaks (a broken edge, a
highlight) are dropped. Polarity (dark-to-bright across the window's x axis, or the reverse) is
fixed at initialisation, so a nearby edge of the opposite sign never captures the tracker.

The measurement itself is ``tracking.edge_measure``: one compiled loop over all the windows of one
geometry, both images of a stereo pair included.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from tracking.edge_measure import EdgeGeometry, EdgeMeasurement, measure_edges, measure_samples
from tracking.feature import Verdict
from tracking.window import Window, inside_image, sample_into, to_grey, window_geometry

# A narrower search across an edge: enough for a scene edge a fixed rig never sees move, and clear of a
# neighbouring edge 7 px or more away that the default search would call ambiguous.
NARROW_SEARCH_PX = 6
# A capture by a stronger edge: a rise in contrast over this in one frame (and past twice the contrast
# it was picked at)
JUMP_IN_ONE_FRAME = 1.5
# Rows that still see the edge where the rest no longer do (its background there matches it: the disk's
# side over the drive's face of the same grey): at least this share is still the edge, and the window
# slides along it to the part seen. Under it the edge is lost.
PART_ROWS = 0.3
SLIDE_UNDER = 0.5  # the share of rows under which the window slides (at or over it, it keeps its place)


class EdgeState(NamedTuple):
    """An edge's state in one frame: a value made for every edge in every frame, hence a tuple."""

    point: np.ndarray  # (2,) on the edge, at the window's centre row
    angle: float  # direction of the edge in the image, radians
    line: np.ndarray  # (3,) normalised homogeneous line: p . line = signed distance in px
    contrast: float  # grey levels, signed with the polarity
    quality: float  # fraction of rows that agree with the fitted line
    residual_px: float
    lost: bool = False
    reason: str = ""

    @property
    def direction(self) -> np.ndarray:
        return np.array([np.cos(self.angle), np.sin(self.angle)])


def line_through(point: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Normalised homogeneous line through a point along a direction."""
    dx, dy = float(direction[0]), float(direction[1])
    k = 1.0 / np.hypot(dx, dy)
    a, b = -dy * k, dx * k
    return np.array([a, b, -(a * point[0] + b * point[1])])


class ClickGradients(NamedTuple):
    """The image's gradients around a click: Sobel per pixel of a square patch, and each pixel's distance
    from the click; patch pixel (i, j) is image pixel (u0 + j, v0 + i)."""

    gx: np.ndarray
    gy: np.ndarray
    mag: np.ndarray
    dist: np.ndarray
    u0: int
    v0: int


def click_gradients(grey: np.ndarray, click: np.ndarray, radius_px: float) -> ClickGradients | None:
    """The gradients within ``radius_px`` of a click (and a margin), or None too near the border."""
    r = int(np.ceil(radius_px)) + 2
    u0, v0 = int(np.rint(click[0])) - r, int(np.rint(click[1])) - r
    h, w = grey.shape
    if u0 < 1 or v0 < 1 or u0 + 2 * r + 2 > w or v0 + 2 * r + 2 > h:
        return None
    patch = grey[v0 - 1 : v0 + 2 * r + 2, u0 - 1 : u0 + 2 * r + 2]
    gx = cv2.Sobel(patch, cv2.CV_32F, 1, 0, ksize=3)[1:-1, 1:-1] / 8
    gy = cv2.Sobel(patch, cv2.CV_32F, 0, 1, ksize=3)[1:-1, 1:-1] / 8
    vv, uu = np.mgrid[0 : 2 * r + 1, 0 : 2 * r + 1]
    return ClickGradients(gx, gy, np.hypot(gx, gy), np.hypot(uu + u0 - click[0], vv + v0 - click[1]), u0, v0)


class EdgeSegment:
    """A contrast edge tracked in an oriented window."""

    def __init__(
        self,
        geometry: EdgeGeometry | None = None,
        min_contrast: float = 12.0,
        max_turn_deg: float = 10.0,
        name: str = "edge",
    ) -> None:
        self.geometry = geometry or EdgeGeometry()
        self.min_contrast = min_contrast
        self.max_turn_deg = max_turn_deg
        self.name = name
        self.window: Window | None = None
        self.polarity = 0
        self.reference_contrast = 0.0
        self.state: EdgeState | None = None

    # -- initialisation -------------------------------------------------------------------------------
    def initialise(self, image: np.ndarray, point: np.ndarray, angle: float) -> Verdict:
        """Lock onto the edge near ``point`` running at about ``angle`` (radians, image direction)."""
        grey = to_grey(image)
        win = self.geometry.window(point, angle)
        if not win.inside(grey.shape):
            return Verdict.reject(f"{self.name}: the edge window leaves the image")
        # The operator means the edge nearest the click, not the strongest one in reach.
        m = measure_edges(grey, self.geometry, [win], np.zeros(1))
        offset, polarity = self._nearest_edge(m.response[0])
        ex, _ = win.axes()
        win = win.moved(win.centre + offset * ex)
        for _ in range(2):  # measure, re-align on the edge, measure again
            m = measure_edges(grey, self.geometry, [win], np.array([polarity]))
            win = self._advance(win, m, 0)
        c = abs(float(m.contrast[0]))
        if c < self.min_contrast or m.inliers[0] < 0.6:
            return Verdict.reject(
                f"{self.name}: no edge with contrast above {self.min_contrast:.0f} grey levels within "
                f"{self.geometry.search} px of the click (best {c:.0f}, {m.inliers[0]:.0%} of rows agree)"
            )
        turned = np.degrees(abs(np.angle(np.exp(2j * (win.angle + np.pi / 2 - angle))))) / 2
        if turned > self.max_turn_deg:
            return Verdict.reject(
                f"{self.name}: the edge found near the click runs {turned:.0f} degrees away from the "
                f"direction given (more than {self.max_turn_deg:.0f}): click on the edge itself"
            )
        second = self._second_edge(m)
        if second is not None:
            dist, c2 = second
            return Verdict.reject(
                f"{self.name}: ambiguous: a second parallel edge {abs(dist):.0f} px away "
                f"(response {c2:.0f} against {c:.0f} grey levels): pick an edge standing alone",
                ambiguous=True,
            )
        if not win.inside(grey.shape):
            return Verdict.reject(f"{self.name}: the edge window leaves the image")
        self.window = win
        self.polarity = int(np.sign(m.contrast[0]))
        self.reference_contrast = c
        self.state = self._state(win, m, 0)
        return Verdict.accept()

    def at_click(self, image: np.ndarray, click: np.ndarray, radius_px: float = 12.0) -> Verdict:
        """Snap to the contrast edge nearest a click, whatever its direction (paper 3.1)."""
        grey = to_grey(image)
        click = np.asarray(click, float)
        g = click_gradients(grey, click, radius_px)
        if g is None:
            return Verdict.reject(f"{self.name}: the click is too close to the image border")
        gx, gy, mag, dist, u0, v0 = g
        # an edge step of C grey levels shows a peak gradient of about C / 2 per px under Sobel
        strong = (mag >= self.min_contrast / 2) & (dist <= radius_px)
        if not strong.any():
            return Verdict.reject(
                f"{self.name}: no edge with contrast above {self.min_contrast:.0f} grey levels within "
                f"{radius_px:.0f} px of the click"
            )
        i = np.argmin(np.where(strong, dist, np.inf))
        vi, ui = np.unravel_index(i, mag.shape)
        # The edge's direction from the structure tensor around that pixel: gradients across it.
        sl = (slice(max(vi - 3, 0), vi + 4), slice(max(ui - 3, 0), ui + 4))
        jxx, jyy, jxy = (gx[sl] ** 2).sum(), (gy[sl] ** 2).sum(), (gx[sl] * gy[sl]).sum()
        normal = 0.5 * np.arctan2(2 * jxy, jxx - jyy)
        point = np.array([ui + u0, vi + v0], float)
        return self.initialise(grey, point, normal + np.pi / 2)

    def _nearest_edge(self, R: np.ndarray) -> tuple[float, int]:
        """Offset and polarity of the response peak nearest the window's centre line.

        Peaks weaker than half the strongest do not count: a faint texture line next to the edge
        the operator aimed at should not win because it happens to be closer.
        """
        q = R.mean(0)
        a = np.abs(q)
        peaks = [j for j in range(1, len(q) - 1) if a[j] >= a[j - 1] and a[j] >= a[j + 1]]
        if not peaks:
            return 0.0, 0
        strongest = max(a[j] for j in peaks)
        strong = [j for j in peaks if a[j] >= max(0.5 * strongest, self.min_contrast)] or peaks
        N = self.geometry.search
        j = min(strong, key=lambda j: (abs(j - N), -a[j]))
        return float(j - N), int(np.sign(q[j]))

    def _second_edge(self, m: EdgeMeasurement) -> tuple[float, float] | None:
        """Another parallel edge in the search range strong enough to bias or capture this one.

        The mask responses of all rows are aligned on the fitted line and averaged along the edge;
        a lone step gives a single Gaussian bump there. Anything standing out of that bump — a
        second peak, a lobe of opposite sign, a shoulder — is another edge.
        """
        R = m.response[0]
        N = self.geometry.search
        _, ys = self.window_coords()
        shift = np.rint(m.offset[0] + m.slope[0] * ys).astype(int)
        cols = np.arange(-N, N + 1)
        src = cols[None, :] + shift[:, None]
        valid = np.abs(src) <= N
        aligned = np.where(valid, np.take_along_axis(R, np.clip(src + N, 0, 2 * N), 1), 0.0)
        q = aligned.sum(0) / np.maximum(valid.sum(0), 1)
        main = q[N]
        if main == 0:
            return None
        q = q / main
        s2 = self.geometry.sigma**2 + 0.25  # the mask's blur plus the pixel's
        # An opposite edge counts too: it does not capture (polarity is kept) but it shifts the mask's
        # peak, and near a corner it is the sign of a thin face seen edge-on.
        excess = np.abs(q) - np.exp(-0.5 * cols**2 / s2)
        excess[(np.abs(cols) < 2) | (valid.sum(0) < 0.5 * len(ys))] = -np.inf
        j = int(np.argmax(excess))
        if excess[j] > 0.3:
            return float(cols[j]), float(abs(q[j] * main))
        return None

    def window_coords(self) -> tuple[np.ndarray, np.ndarray]:
        return self.geometry.window(np.zeros(2), 0.0).coordinates()

    # -- tracking -------------------------------------------------------------------------------------
    def footprint(self) -> np.ndarray | None:
        """(u0, v0, u1, v1): the part of the image its next track reads (None before it has a window)."""
        return None if self.window is None else self.window.bounds()

    def predict(self, point: np.ndarray, angle: float | None = None) -> None:
        """Down-link: move the window to where a composite expects the edge."""
        if self.window is None:
            raise RuntimeError(f"{self.name} is not initialised")
        a = self.window.angle if angle is None else angle - np.pi / 2
        self.window = self.window.moved(point, a)

    def track(self, image: np.ndarray) -> EdgeState:
        return track_edges(to_grey(image), [self])[0]

    def _advance(self, win: Window, m: EdgeMeasurement, i: int) -> Window:
        ex, _ = win.axes()
        phi = win.angle - np.arctan(m.slope[i])
        return win.moved(win.centre + m.offset[i] * ex, phi)

    def _state(self, win: Window, m: EdgeMeasurement, i: int, lost: bool = False, reason: str = "") -> EdgeState:
        theta = win.angle + np.pi / 2
        d = np.array([np.cos(theta), np.sin(theta)])
        return EdgeState(
            point=win.centre.copy(),
            angle=float(theta),
            line=line_through(win.centre, d),
            contrast=float(m.contrast[i]),
            quality=float(m.inliers[i]),
            residual_px=float(m.residual[i]),
            lost=lost,
            reason=reason,
        )

    def _lose(self, reason: str) -> EdgeState:
        self.state = self.state._replace(lost=True, reason=reason)
        return self.state

    def _why_lost(self, contrast: float, inliers: float, border: float) -> str:
        c = contrast * self.polarity
        if c < 0.5 * self.reference_contrast:
            return f"{self.name}: lost: contrast fell from {self.reference_contrast:.0f} to {c:.0f} grey levels"
        if inliers < PART_ROWS:
            return f"{self.name}: lost: only {inliers:.0%} of rows see the edge"
        # Another edge in the search captures the rows in one frame; the edge itself, moving over a
        # darker background (the disk's lead edge over the slot), brightens over several: 112 to 224
        # in 12 frames, never 1.2x in one. Only a rise both large and sudden is a capture.
        last = self.reference_contrast if self.state is None else abs(self.state.contrast)
        if c > 2.0 * self.reference_contrast and c > JUMP_IN_ONE_FRAME * last:
            return f"{self.name}: lost: contrast jumped from {last:.0f} to {c:.0f} in one frame (another edge)"
        if border > 0.3:
            return f"{self.name}: lost: the edge moved beyond the +-{self.geometry.search} px search"
        return ""


def _update_all(edges: list[EdgeSegment], geo: np.ndarray, size: np.ndarray, m: EdgeMeasurement) -> list[EdgeState]:
    """Move every window (all of one geometry) onto its measured edge: the geometry and the image
    bounds for all of them in a few array operations, then the checks and one state each (this
    runs for every edge in every frame). ``geo`` is the windows' (u, v, angle) as they were
    measured, ``size`` (n, 2) each window's image width and height."""
    ca, sa = np.cos(geo[:, 2]), np.sin(geo[:, 2])
    phi = geo[:, 2] - np.arctan(m.slope)
    # where under SLIDE_UNDER of the rows see the edge, the window slides along the fitted line to the
    # rows that do (down the window's y axis, (-sin, cos)); elsewhere it keeps its place along the edge
    slide = np.where(m.inliers < SLIDE_UNDER, m.along, 0.0)
    across = m.offset + m.slope * slide
    # rows: the new centre (u, v), then the edge's normalised line; the normal is the window's
    # x axis turned back: (-cos phi, -sin phi)
    g = np.empty((len(edges), 5))
    g[:, 0] = geo[:, 0] + across * ca - slide * sa
    g[:, 1] = geo[:, 1] + across * sa + slide * ca
    g[:, 2], g[:, 3] = -np.cos(phi), -np.sin(phi)
    g[:, 4] = -(g[:, 2] * g[:, 0] + g[:, 3] * g[:, 1])
    w0 = edges[0].window
    inside = inside_image(g[:, 0], g[:, 1], phi, w0.width, w0.height, size[:, 0], size[:, 1]).tolist()
    rows = zip(
        phi.tolist(),
        (phi + np.pi / 2).tolist(),
        m.contrast.tolist(),
        m.inliers.tolist(),
        m.residual.tolist(),
        m.at_border.tolist(),
        strict=True,
    )
    out = []
    for i, (e, (ph, theta, contrast, inliers, rms, border)) in enumerate(zip(edges, rows, strict=True)):
        why = e._why_lost(contrast, inliers, border)
        if why:
            out.append(e._lose(why))
        elif not inside[i]:
            out.append(e._lose(f"{e.name}: lost: the edge left the image"))
        else:
            centre = g[i, :2]
            e.window = Window(centre, ph, w0.width, w0.height)
            e.state = EdgeState(centre, theta, g[i, 2:], contrast, inliers, rms)
            out.append(e.state)
    return out


def track_edges(grey: np.ndarray, edges: list[EdgeSegment]) -> list[EdgeState]:
    """Track several initialised edge segments in one image, batching those of one geometry."""
    return track_edges_in([(grey, edges)])[0]


def track_edges_in(frames: list[tuple[np.ndarray, list[EdgeSegment]]]) -> list[list[EdgeState]]:
    """Track the edge segments of several images (a stereo pair's), measuring all the windows of one
    geometry in one batch: the measurement's cost is mostly per call, not per window."""
    out: list[list[EdgeState | None]] = [[None] * len(edges) for _, edges in frames]
    groups: dict[EdgeGeometry, list[tuple[int, int]]] = {}
    for f, (_, edges) in enumerate(frames):
        for i, e in enumerate(edges):
            if e.window is None:
                raise RuntimeError(f"{e.name} is not initialised")
            if e.state is not None and e.state.lost:
                out[f][i] = e.state  # a lost feature stays lost until re-initialised
                continue
            groups.setdefault(e.geometry, []).append((f, i))
    for geometry, idx in groups.items():
        # Each image samples its own rows of one array (the windows are in frame order, so an
        # image's rows are contiguous); then all of them are measured in one call.
        edges = [frames[f][1][i] for f, i in idx]
        geo = window_geometry([e.window for e in edges])
        samples = np.empty((len(edges), geometry.length, edges[0].window.width), np.float32)
        counts = [0] * len(frames)
        for f, _ in idx:
            counts[f] += 1
        a = 0
        for (grey, _), c in zip(frames, counts, strict=True):
            if c:
                sample_into(np.ascontiguousarray(grey, np.float32), geo[a : a + c], samples[a : a + c])
                a += c
        m = measure_samples(samples, geometry, np.array([e.polarity for e in edges]))
        size = np.repeat([grey.shape[1::-1] for grey, _ in frames], counts, axis=0)
        for (f, i), st in zip(idx, _update_all(edges, geo, size, m), strict=True):
            out[f][i] = st
    return out
