"""The remote site's cameras (sim.render.camera_renderer): pixels that integrate 16 samples of the scene,
so that a straight edge's rows do not step by the multisampling's quarter-pixel coverage. Measured on
the corners the floppy servo stands on: the slot's two ends in both external images."""

import numpy as np

from app.session.truth import feature_world
from sim.calibration import true_calibration
from sim.render import Renderer, camera_renderer
from sim.world import World
from tracking.corners import Corner


def _errors(renderer: Renderer, world: World, catalogue) -> tuple[np.ndarray, np.ndarray]:
    """The slot ends' tracked corners against their true images: along the lip and across it (px)."""
    truth = true_calibration(world.model)
    names = truth.kinematics.joint_names
    enc = dict(zip(names, world.joint_positions(names).tolist(), strict=True))
    along, across = [], []
    for name in ("ext_left", "ext_right"):
        cam, img = truth.camera(name, enc), renderer.render(world.data, name)
        ends = [
            cam.project(feature_world(world, catalogue[k])[0])[0]
            for k in ("drive.slot.end_left", "drive.slot.end_right")
        ]
        lip = (ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])
        normal = np.array([-lip[1], lip[0]])
        for uv in ends:
            c = Corner(far_arms=True)
            v = c.initialise(img, uv + [1.0, -1.0])
            assert v, v.reason
            e = c.track(img).point - uv
            along.append(float(lip @ e))
            across.append(float(normal @ e))
    return np.array(along), np.array(across)


def test_the_remote_cameras_put_the_slots_ends_where_they_are(catalogue):
    """Along the lip (the slot ends' disparity, which turns the disk about L) and across it (the lip's
    line, which M stands on): with the multisampling alone the four ends spread over 0.1 px across the
    lip and sit up to 0.1 px off along it; through the remote's cameras within 0.01 px of each other
    across, and 0.04 px rms along."""
    w = World()
    w.reset("floppy")
    plain, camera = Renderer(w.model), camera_renderer(w.model)
    try:
        rough_along, rough_across = _errors(plain, w, catalogue)
        along, across = _errors(camera, w, catalogue)
    finally:
        plain.close()
        camera.close()
    assert np.ptp(across) < 0.01 and np.abs(across).max() < 0.02, across
    assert np.sqrt(np.mean(along**2)) < 0.06 and np.abs(along).max() < 0.1, along
    assert np.ptp(rough_across) > 5 * np.ptp(across), (rough_across, across)
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    assert rms(rough_along) > 1.5 * rms(along), (rough_along, along)
