"""Rendering only the regions the trackers read: the whole frame's pixels there, black elsewhere."""

from __future__ import annotations

import numpy as np

from sim.render import Renderer, plan_regions, region_cost


def test_regions_are_the_whole_frames_own_pixels_and_nothing_else_is_drawn(world, renderer):
    regions = [(0, 0, 37, 29), (101, 77, 210, 150), (590, 430, 50, 50), (300, 200, 1, 1)]
    for cam in ("ext_left", "palm_right"):
        whole = renderer.render(world.data, cam)
        part = renderer.render_regions(world.data, cam, regions)
        drawn = np.zeros(whole.shape[:2], bool)
        for u0, v0, w, h in regions:
            drawn[v0 : v0 + h, u0 : u0 + w] = True
        # sample for sample, with the multisampling the trackers' images have, but for the frustum's
        # single-precision rounding: an edge pixel here and there where one of its samples flips
        d = np.abs(part[drawn].astype(int) - whole[drawn]).max(axis=1)
        assert (d > 0).mean() < 0.001 and d.mean() < 0.01, (cam, (d > 0).mean(), d.mean())
        assert not part[~drawn].any(), cam
        assert whole[drawn].std() > 5  # the regions see the cell, not an empty background
    assert not renderer.render_regions(world.data, "ext_left", []).any()


def test_a_supersampling_renderer_draws_regions_of_its_whole_frames_own_pixels(world):
    """Each region drawn k times larger through its own frustum and its blocks averaged: the pixels
    the whole supersampled frame has there, and the frame differs from the plain render's at edges."""
    r = Renderer(world.model, supersample=2)
    try:
        regions = [(0, 0, 37, 29), (101, 77, 210, 150), (590, 430, 50, 50)]
        whole = r.render(world.data, "ext_left")
        part = r.render_regions(world.data, "ext_left", regions)
        drawn = np.zeros(whole.shape[:2], bool)
        for u0, v0, w, h in regions:
            drawn[v0 : v0 + h, u0 : u0 + w] = True
        d = np.abs(part[drawn].astype(int) - whole[drawn]).max(axis=1)
        assert (d > 1).mean() < 0.001 and d.mean() < 0.02, ((d > 1).mean(), d.mean())
        assert not part[~drawn].any()
        plain = Renderer(world.model)
        try:
            edges = np.abs(plain.render(world.data, "ext_left").astype(int) - whole).max(axis=2)
        finally:
            plain.close()
        assert (edges > 8).mean() > 0.005  # edge pixels it antialiases more finely
        # not fine (images nothing is measured on to hundredths of a pixel): the plain render's pixels
        coarse = r.render(world.data, "ext_left", fine=False)
        plain = Renderer(world.model)
        try:
            d = np.abs(coarse.astype(int) - plain.render(world.data, "ext_left")).max(axis=2)
        finally:
            plain.close()
        assert (d > 0).mean() < 0.001 and d.mean() < 0.01, ((d > 0).mean(), d.mean())
        # its regions are planned with k^2 samples a pixel: two windows 80 px apart are merged into
        # one pass at one sample a pixel, but drawn apart at four
        apart = [(100, 100, 100, 100), (280, 100, 100, 100)]
        assert len(plan_regions(apart, (640, 480))) == 1 and len(r.plan_regions(apart)) == 2
    finally:
        r.close()


def test_a_shifted_principal_point_is_the_centred_image_translated_by_the_shift(world, renderer):
    """The local model draws a believed camera whose principal point is off the image centre through a
    shifted frustum: by a whole number of pixels, that is the centred image moved by as many."""
    r = Renderer(world.model, principal_shift={"ext_left": (3.0, -2.0)})
    try:
        centred = renderer.render(world.data, "ext_left")
        shifted = r.render(world.data, "ext_left")
        d = np.abs(shifted[5:-5, 5:-5].astype(int) - centred[7:-3, 2:-8]).max(axis=2)
        assert (d > 0).mean() < 0.003 and d.mean() < 0.01, ((d > 0).mean(), d.mean())
        # and a region of it is that image's own
        part = r.render_regions(world.data, "ext_left", [(200, 100, 120, 90)])
        d = np.abs(part[100:190, 200:320].astype(int) - shifted[100:190, 200:320]).max(axis=2)
        assert (d > 0).mean() < 0.001
    finally:
        r.close()


def test_regions_are_planned_to_cost_least_and_each_lies_whole_in_one_drawn():
    size = (640, 480)
    inside = lambda r, d: d[0] <= r[0] and d[1] <= r[1] and r[0] + r[2] <= d[0] + d[2] and r[1] + r[3] <= d[1] + d[3]  # noqa: E731
    # two windows side by side: one pass; two far apart: two passes
    assert len(plan_regions([(100, 100, 40, 40), (150, 100, 40, 40)], size)) == 1
    far = plan_regions([(10, 10, 40, 40), (560, 400, 40, 40)], size)
    assert len(far) == 2
    assert sorted(far) == [(10, 10, 40, 40), (560, 400, 40, 40)]
    # the four quarters of the frame: cheaper drawn whole, in one pass
    assert plan_regions([(0, 0, 320, 240), (320, 0, 320, 240), (0, 240, 320, 240), (320, 240, 320, 240)], size) == [
        (0, 0, 640, 480)
    ]
    # windows scattered over the frame: never dearer than drawing them one by one, or the whole frame
    rng = np.random.default_rng(1)
    many = [(int(u), int(v), 60, 60) for u, v in rng.uniform([0, 0], [580, 420], (30, 2))]
    cost = lambda rs: sum(region_cost(r) for r in rs)  # noqa: E731
    assert cost(plan_regions(many, size)) <= min(cost(many), cost([(0, 0, 640, 480)]))
    for asked in (far, many[:6], [(630, 470, 10, 10)]):
        drawn = plan_regions(asked, size)
        assert all(any(inside(r, d) for d in drawn) for r in asked), (asked, drawn)
