"""An edge with a second one beside it: refused as ambiguous, unless a narrower search clears it."""

import numpy as np
from synthetic import convex_image

from app.session.picking import NARROW_SEARCH_PX, snap
from tracking.edges import EdgeGeometry, EdgeSegment


def _tracks_forward(s, image: np.ndarray) -> bool:
    """Whether the remote's edge tracker accepts this pick as given (the same initialisation)."""
    geometry = EdgeGeometry(search=s.search_px) if s.search_px else None
    return bool(EdgeSegment(geometry).initialise(image, s.uv, np.radians(s.angle_deg)))


def _stripe(width: float) -> np.ndarray:
    """A bright vertical stripe from u = 80.3 to 80.3 + width on a dark ground: two edges ``width`` apart."""
    left, right = np.array([80.3, 0.0]), np.array([80.3 + width, 0.0])
    return convex_image([[(left, np.pi / 2), (right, -np.pi / 2)]], size=(160, 120))


def test_a_neighbour_beyond_the_narrow_search_is_cleared_by_it():
    img = _stripe(8.0)
    got = snap("edge", "ext_left", img, np.array([79.0, 60.0]))
    assert not isinstance(got, str), got
    assert got.search_px == NARROW_SEARCH_PX
    assert abs(got.line[:2] @ np.array([80.3, 60.0]) + got.line[2]) < 0.05  # the edge clicked, not its neighbour
    assert _tracks_forward(got, img)  # the remote's tracker accepts it with the same search


def test_an_edge_standing_alone_keeps_the_full_search():
    got = snap("edge", "ext_left", _stripe(40.0), np.array([79.0, 60.0]))
    assert not isinstance(got, str) and got.search_px is None


def test_a_neighbour_within_the_narrow_search_is_still_ambiguous():
    got = snap("edge", "ext_left", _stripe(4.0), np.array([79.0, 60.0]))
    assert isinstance(got, str) and "ambiguous" in got
