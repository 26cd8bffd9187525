"""Tracker accuracy on rendered images against the true cameras' projections (for tests and the bench).

Reads the true world: a meter, like sim/meters.py, never a controller.
"""

from __future__ import annotations

import numpy as np

from sim.catalogue import Catalogue
from sim.meters import feature_world, visible_from
from sim.render import CAMERA_NAMES, Renderer, mujoco_camera
from sim.world import World
from tracking.corners import Corner
from tracking.edges import EdgeGeometry, EdgeSegment, line_through
from tracking.ssd import SSDPattern

SCENARIOS = ("home", "floppy", "oru")
# Box edges and corners of the drive and the ORU. Left out: the disk (3 mm thick, so each of its edges
# and corners comes twice, 3 px apart) and the slot's ends (the slot is 5 px wide).
EDGE_LABELS = ("drive.edge.", "oru.marking.")
CORNER_LABELS = ("drive.corner.", "oru.corner.")
# Left out, with their reason: the drive's top is a dark bezel in front of the slot and cream behind
# and beside it, and its sides are grey plates. The top's front edge changes contrast where the bezel
# ends, its back edge and back corners stand against whatever lies behind the drive, and the front left
# and back left vertical edges are the side plate's silhouettes (each 0.2-0.7 degrees off on 40 rows).
LEFT_OUT = {
    "drive.edge.top_front",
    "drive.edge.top_back",
    "drive.edge.side_front_left",
    "drive.edge.side_back_left",
    "drive.corner.top_back_left",
    "drive.corner.top_back_right",
    "drive.corner.top_front_left",
}


def _views(world: World, renderer: Renderer):
    """Every camera of every scenario: (scenario, camera name, true camera, image)."""
    for scenario in SCENARIOS:
        world.reset(scenario)
        for cam_name in CAMERA_NAMES:
            yield (
                scenario,
                cam_name,
                mujoco_camera(world.model, world.data, cam_name),
                renderer.render(world.data, cam_name),
            )


def line_error(state, p: np.ndarray, d: np.ndarray) -> tuple[float, float]:
    """Distance (px) of a tracked edge's point from the true image line, and the angle (degrees)."""
    l = line_through(p, d)
    return abs(state.point @ l[:2] + l[2]), float(np.degrees(np.arcsin(min(1.0, abs(state.direction @ l[:2])))))


def rendered_edge_errors(
    world: World, renderer: Renderer, catalogue: Catalogue, geometry: EdgeGeometry, seed: int = 7
) -> list[tuple[str, str, str, float, tuple[float, float] | str]]:
    """Edge windows placed wholly on the visible part of catalogue edges, clicked 3 px and 3 degrees off.

    Rows: scenario, camera, label, position along the edge, (position px, angle deg) or the reject reason.
    """
    rng = np.random.default_rng(seed)
    rows = []
    for scenario, cam_name, cam, img in _views(world, renderer):
        for f in catalogue.of_kind("edge"):
            if not f.label.startswith(EDGE_LABELS) or f.label in LEFT_OUT:
                continue
            P, _ = feature_world(world, f)
            if np.any(cam.depth(P) <= 0):
                continue
            uv = cam.project(P)
            length = np.linalg.norm(uv[1] - uv[0])
            d = (uv[1] - uv[0]) / length
            half = (geometry.length / 2 + 2) / length
            for t in (0.3, 0.5, 0.7):
                if t - half < 0.05 or t + half > 0.95:
                    continue
                span = [P[0] + s * (P[1] - P[0]) for s in np.linspace(t - half, t + half, 7)]
                if not all(visible_from(world, cam.c, X) for X in span):
                    continue
                if not np.all(cam.in_image(cam.project(np.array([span[0], span[-1]])), 15)):
                    continue
                p = cam.project(P[0] + t * (P[1] - P[0]))
                n = np.array([-d[1], d[0]])
                e = EdgeSegment(geometry)
                click = p + rng.choice([-3.0, 3.0]) * n
                v = e.initialise(img, click, np.arctan2(d[1], d[0]) + np.radians(rng.choice([-3.0, 3.0])))
                rows.append((scenario, cam_name, f.label, t, line_error(e.track(img), p, d) if v else v.reason))
    return rows


def rendered_corner_errors(
    world: World, renderer: Renderer, catalogue: Catalogue, seed: int = 0
) -> list[tuple[str, str, str, float | str]]:
    """Box corners clicked within 1.5 px: rows of scenario, camera, label, error px or the reject reason."""
    rng = np.random.default_rng(seed)
    rows = []
    for scenario, cam_name, cam, img in _views(world, renderer):
        for f in catalogue.of_kind("corner"):
            if not f.label.startswith(CORNER_LABELS) or f.label in LEFT_OUT:
                continue
            P, _ = feature_world(world, f)
            if cam.depth(P[0]) <= 0 or not visible_from(world, cam.c, P[0]):
                continue
            p = cam.project(P)[0]
            if not cam.in_image(p[None], 30)[0]:
                continue
            c = Corner()
            v = c.initialise(img, p + rng.uniform(-1.5, 1.5, 2))
            rows.append((scenario, cam_name, f.label, float(np.linalg.norm(c.track(img).point - p)) if v else v.reason))
    return rows


def rendered_ssd_errors(
    world: World, renderer: Renderer, catalogue: Catalogue, steps: int = 4
) -> tuple[list[float], float]:
    """A 20 x 20 pattern on target 2 while the left head pans 0.6 degrees a step: errors (px), motion (px)."""
    world.reset("home")
    f = catalogue.target(2)
    cam = mujoco_camera(world.model, world.data, "ext_left")
    p0 = cam.project(feature_world(world, f)[0])[0]
    s = SSDPattern(size=20)
    v = s.initialise(renderer.render(world.data, "ext_left"), p0)
    if not v:
        raise RuntimeError(v.reason)
    errs, p, pan = [], p0, 0.0
    for _ in range(steps):
        pan += np.radians(0.6)
        world.aim_head("left", pan, 0.0)
        world.step(150)
        st = s.track(renderer.render(world.data, "ext_left"))
        if st.lost:
            raise RuntimeError(st.reason)
        p = mujoco_camera(world.model, world.data, "ext_left").project(feature_world(world, f)[0])[0]
        errs.append(float(np.linalg.norm(st.centre - p)))
    world.reset("home")
    return errs, float(np.linalg.norm(p - p0))
