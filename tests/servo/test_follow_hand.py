"""A hand edge's window follows the hand (the executor's down-link from the encoders): after the disk
moves farther across its leading edge than the window searches, the window moved by the hand's motion
finds the edge where it truly is, and the one left where it was does not."""

from __future__ import annotations

import numpy as np

from servo.executor import Executor
from servo.site import TWIST_FRAME
from servo.tasks import Rig
from sim.calibration import believed_calibration
from sim.catalogue import load_catalogue
from sim.meters import feature_world
from sim.remote_process import build_world
from sim.render import mujoco_camera
from sim.site import SiteIO
from sim.world import World
from tracking.edges import NARROW_SEARCH_PX, EdgeGeometry, EdgeSegment

RIG = ("ext_left", "ext_right")


def _true_line(world: World, cam: str, lead) -> tuple[np.ndarray, np.ndarray]:
    """The leading edge's true image line in ``cam``: a point on it and its unit direction."""
    pts, _ = feature_world(world, lead)
    uv = mujoco_camera(world.model, world.data, cam).project(pts[:2])
    d = uv[1] - uv[0]
    return uv[0], d / np.linalg.norm(d)


def _off(point: np.ndarray, line: tuple[np.ndarray, np.ndarray]) -> float:
    p0, d = line
    r = point - p0
    return float(abs(r[0] * d[1] - r[1] * d[0]))


def test_a_hand_edge_window_moved_by_the_hand_finds_the_edge_where_one_left_in_place_is_lost():
    world, renderer = build_world("floppy", 0)  # as the remote builds it
    believed = believed_calibration(0)
    site = SiteIO(world, renderer, believed)
    e = Executor(site)
    cat = load_catalogue()
    lead, corner = cat["disk.edge.lead"], cat["disk.corner.lead_a"]
    enc0 = site.encoders()
    images0 = {c: renderer.render(world.data, c) for c in RIG}
    lines0 = {c: _true_line(world, c, lead) for c in RIG}
    # the disk's corner on the hand, as the executor keeps it (there from its triangulation)
    kin = believed.kinematics
    p0, R0 = kin.frame_pose(kin.q(enc0), TWIST_FRAME)
    X = feature_world(world, corner)[0][0]
    measure = e.measure
    measure.occlusion.on_hand["P"] = (R0.T @ (X - p0), dict(enc0), None)
    measure.edge_corners = {"lead": ["P"]}
    followed, left = {}, {}
    for c in RIG:
        p, d = lines0[c]
        on = p + 0.5 * d * 40  # 20 px along the edge from its end
        for out in (followed, left):
            seg = EdgeSegment(EdgeGeometry(search=NARROW_SEARCH_PX), name=f"lead in {c}")
            assert seg.initialise(images0[c], on, float(np.arctan2(d[1], d[0])))
            assert _off(seg.state.point, lines0[c]) < 0.3
            out[c] = seg
        measure.trackers[("lead", c)] = followed[c]
    # the arm moves: the shoulder and elbow lift the disk
    world.place_arm(world.arm_q + np.array([0.0, 0.07, -0.05, 0.0, 0.0, 0.0]))
    enc1 = site.encoders()
    lines1 = {c: _true_line(world, c, lead) for c in RIG}
    moved = [_off(followed[c].state.point, lines1[c]) for c in RIG]
    assert min(moved) > NARROW_SEARCH_PX + 1, moved  # farther across than the window searches
    rig = Rig(tuple(believed.camera(c, enc1) for c in RIG), RIG, False)
    measure.follow_hand(enc1, rig)
    for c in RIG:
        img = renderer.render(world.data, c)
        s = followed[c].track(img)
        assert not s.lost, s.reason
        assert _off(s.point, lines1[c]) < 0.3  # on the edge where it is now
        kept = left[c].track(img)
        assert kept.lost or _off(kept.point, lines1[c]) > 1.0  # left in place: lost, or on something else
