"""A far window refused where the edge was hidden beside its far corner (something passed behind the
disk, a finger in the way) is tried again FAR_RETRY_CYCLES later, and then put on the edge; after
FAR_ATTEMPTS tries in a row that find nothing there the edge goes on without one."""

from __future__ import annotations

import numpy as np

from servo.far_windows import FAR_ATTEMPTS, FAR_RETRY_CYCLES, FarWindows
from sim.catalogue import load_catalogue
from sim.meters import feature_world
from sim.remote_process import build_world
from sim.render import mujoco_camera
from tracking.edges import EdgeSegment
from tracking.network import FarWindow, Value

CAM = "ext_left"


def _leading_edge():
    world, renderer = build_world("floppy", 0)
    cat = load_catalogue()
    cam = mujoco_camera(world.model, world.data, CAM)
    ends = cam.project(feature_world(world, cat["disk.edge.lead"])[0][:2])  # S's end first, then P's
    S = ends[0]
    d = (ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])
    image = renderer.render(world.data, CAM)
    lead = EdgeSegment(name=f"lead in {CAM}")
    assert lead.initialise(image, S + 0.85 * (ends[1] - S), float(np.arctan2(d[1], d[0])))  # clicked near P
    trackers = {("lead", CAM): lead}
    values = {("S", CAM): Value("point", np.array([*S, 1.0]))}
    # the edge beside S hidden on the first image: a patch of the disk's own grey over it
    hidden = image.copy()
    u, v = (S + 20 * d).astype(int)
    hidden[v - 16 : v + 16, u - 16 : u + 16] = image[int(S[1]) - 12, int(S[0]) + 4]
    return trackers, values, image, hidden, S, d


def _down_link(far: FarWindows, trackers, values, image, cycle: int) -> None:
    """The down-link of the leading edge, whose one corner is S, on ``image`` at ``cycle``."""
    far.down_link({"lead": ["S"]}, (CAM,), trackers, values, lambda _cam: image, cycle)


def test_a_refused_far_window_is_placed_when_tried_again():
    trackers, values, image, hidden, S, d = _leading_edge()
    far = FarWindows()
    _down_link(far, trackers, values, hidden, 0)
    assert far.tried(("lead", CAM)) and far.windows[("lead", CAM)] is None  # refused
    _down_link(far, trackers, values, image, FAR_RETRY_CYCLES - 1)
    assert far.windows[("lead", CAM)] is None  # not tried again yet
    _down_link(far, trackers, values, image, FAR_RETRY_CYCLES)
    far = far.windows[("lead", CAM)]
    assert far is not None and far.segment.geometry.search == FarWindow.SEARCH_PX
    n = np.array([-d[1], d[0]])
    assert abs(float(n @ (far.segment.state.point - S))) < 0.15  # on the true edge, beside S
    assert np.linalg.norm(far.segment.state.point - S) < 40


def test_an_edge_that_never_runs_on_there_stops_being_tried():
    trackers, values, _, hidden, _, _ = _leading_edge()
    far = FarWindows()
    cycle = 0
    for _ in range(FAR_ATTEMPTS):
        assert far.due(("lead", CAM), cycle)
        _down_link(far, trackers, values, hidden, cycle)
        assert far.windows[("lead", CAM)] is None
        assert not far.due(("lead", CAM), cycle + FAR_RETRY_CYCLES - 1)  # not before its retry
        cycle += FAR_RETRY_CYCLES
    assert not far.due(("lead", CAM), cycle + 1000)
