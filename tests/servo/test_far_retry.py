"""A far window refused where the edge was hidden beside its far corner (something passed behind the
disk, a finger in the way) is tried again FAR_RETRY_CYCLES later, and then put on the edge; after
FAR_ATTEMPTS tries in a row that find nothing there the edge goes on without one."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from servo.executor import FAR_ATTEMPTS, FAR_RETRY_CYCLES, Executor, OperationResult
from sim.calibration import believed_calibration
from sim.catalogue import load_catalogue
from sim.meters import feature_world
from sim.remote_process import build_world
from sim.render import mujoco_camera
from sim.site import SiteIO
from tracking.edges import EdgeSegment
from tracking.network import FarWindow, Value

CAM = "ext_left"


def _leading_edge():
    world, renderer = build_world("floppy", 0)
    site = SiteIO(world, renderer, believed_calibration(0))
    e = Executor(site)
    cat = load_catalogue()
    cam = mujoco_camera(world.model, world.data, CAM)
    ends = cam.project(feature_world(world, cat["disk.edge.lead"])[0][:2])  # S's end first, then P's
    S = ends[0]
    d = (ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])
    image = renderer.render(world.data, CAM)
    lead = EdgeSegment(name=f"lead in {CAM}")
    assert lead.initialise(image, S + 0.85 * (ends[1] - S), float(np.arctan2(d[1], d[0])))  # clicked near P
    e._trackers[("lead", CAM)] = lead
    e._edge_corners = {"lead": ["S"]}
    e._result = OperationResult("insertion", "failed")
    spec = SimpleNamespace(rig=(CAM,))
    values = {("S", CAM): Value("point", np.array([*S, 1.0]))}
    # the edge beside S hidden on the first image: a patch of the disk's own grey over it
    hidden = image.copy()
    u, v = (S + 20 * d).astype(int)
    hidden[v - 16 : v + 16, u - 16 : u + 16] = image[int(S[1]) - 12, int(S[0]) + 4]
    return e, spec, values, image, hidden, S, d


def test_a_refused_far_window_is_placed_when_tried_again():
    e, spec, values, image, hidden, S, d = _leading_edge()
    e._down_link(spec, values, {CAM: hidden})
    assert ("lead", CAM) in e._far and e._far[("lead", CAM)] is None  # refused
    e._result.cycles += FAR_RETRY_CYCLES - 1
    e._down_link(spec, values, {CAM: image})
    assert e._far[("lead", CAM)] is None  # not tried again yet
    e._result.cycles += 1
    e._down_link(spec, values, {CAM: image})
    far = e._far[("lead", CAM)]
    assert far is not None and far.segment.geometry.search == FarWindow.SEARCH_PX
    n = np.array([-d[1], d[0]])
    assert abs(float(n @ (far.segment.state.point - S))) < 0.15  # on the true edge, beside S
    assert np.linalg.norm(far.segment.state.point - S) < 40


def test_an_edge_that_never_runs_on_there_stops_being_tried():
    e, spec, values, _, hidden, _, _ = _leading_edge()
    for _ in range(FAR_ATTEMPTS):
        assert e._far_due(("lead", CAM))
        e._down_link(spec, values, {CAM: hidden})
        assert e._far[("lead", CAM)] is None
        e._result.cycles += FAR_RETRY_CYCLES
    e._result.cycles += 1000
    assert not e._far_due(("lead", CAM))
