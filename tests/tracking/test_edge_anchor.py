"""The corner's down-link to edges picked apart: the windows stay on the object as it slides."""

import numpy as np
from synthetic import convex_image

from tracking.edges import EdgeSegment
from tracking.network import EdgeAnchor, Value, intersection


def _frame(corner: np.ndarray) -> np.ndarray:
    """A bright 70 x 50 px rectangle on a dark ground, its top-left corner at ``corner``."""
    x, y = corner
    sides = [((x, y), np.pi), ((x, y), np.pi / 2), ((x + 70, y + 50), 0.0), ((x + 70, y + 50), -np.pi / 2)]
    return convex_image([[(np.array(p, float), a) for p, a in sides]], size=(240, 160))


def _run(anchored: bool) -> list[float | None]:
    corner = np.array([120.5, 80.25])
    img = _frame(corner)
    top, left = EdgeSegment(name="top"), EdgeSegment(name="left")
    assert top.initialise(img, corner + [24.0, 0.0], 0.0) and left.initialise(img, corner + [0.0, 22.0], np.pi / 2)
    meet = intersection(Value("line", top.state.line), Value("line", left.state.line)).h
    anchors = [EdgeAnchor(e.window.centre, meet[:2] / meet[2]) for e in (top, left)]
    errors: list[float | None] = []
    for _ in range(30):  # 2 px a frame to the left and 1 px up: each edge slides along itself
        corner = corner + [-2.0, -1.0]
        img = _frame(corner)
        states = [e.track(img) for e in (top, left)]
        if any(s.lost for s in states):
            errors.append(None)
            break
        m = intersection(Value("line", states[0].line), Value("line", states[1].line)).h
        at = m[:2] / m[2]
        errors.append(float(np.linalg.norm(at - corner)))
        if anchored:
            for e, a, s in zip((top, left), anchors, states, strict=True):
                e.predict(a.place(s.direction, at))
    return errors


def test_anchored_edges_follow_their_corner_along_themselves():
    errors = _run(anchored=True)
    assert len(errors) == 30 and all(e is not None and e < 0.1 for e in errors)


def test_without_the_anchor_a_window_leaving_its_edge_slides_back_onto_the_part_it_sees():
    # the rectangle slides 60 px along the top edge, farther than its window's 24 px from the corner:
    # where under half of a window's rows still see its edge, it slides along it to them
    errors = _run(anchored=False)
    assert len(errors) == 30 and all(e is not None and e < 0.1 for e in errors)


def test_an_edge_between_two_corners_keeps_its_fraction_as_the_object_grows():
    """The object's image grows by half: an edge anchored between its two corners stays at the same
    fraction of the way between them, where a fixed distance from one corner would not."""
    tl, width = np.array([60.5, 50.25]), 40.0

    def image(tl, width):
        x, y = tl
        sides = [((x, y), np.pi), ((x, y), np.pi / 2), ((x + width, y + 50), 0.0), ((x + width, y + 50), -np.pi / 2)]
        return convex_image([[(np.array(p, float), a) for p, a in sides]], size=(240, 160))

    top = EdgeSegment(name="top")
    assert top.initialise(image(tl, width), tl + [30.0, 0.0], 0.0)  # 3/4 of the way to the right corner
    anchor = EdgeAnchor(top.window.centre, tl, tl + [width, 0.0])
    for _ in range(20):
        tl, width = tl + [-1.0, 0.5], width + 1.0
        s = top.track(image(tl, width))
        assert not s.lost
        top.predict(anchor.place(s.direction, tl, tl + [width, 0.0]))
        assert abs(top.window.centre[0] - (tl[0] + 0.75 * width)) < 0.5
