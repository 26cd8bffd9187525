"""The remote site's cameras (sim.render.camera_renderer): pixels that integrate 16 samples of the scene,
so that a straight edge's rows do not step by the multisampling's quarter-pixel coverage. Measured on
the corners the floppy servo stands on: the slot's two ends, along the lip, in both external images."""

import numpy as np

from app.session.truth import feature_world
from sim.calibration import true_calibration
from sim.render import Renderer, camera_renderer
from sim.world import World
from tracking.corners import Corner


def _along_lip_errors(renderer: Renderer, world: World, catalogue) -> list[float]:
    truth = true_calibration(world.model)
    names = truth.kinematics.joint_names
    enc = dict(zip(names, world.joint_positions(names).tolist(), strict=True))
    out = []
    for name in ("ext_left", "ext_right"):
        cam, img = truth.camera(name, enc), renderer.render(world.data, name)
        ends = [
            cam.project(feature_world(world, catalogue[k])[0])[0]
            for k in ("drive.slot.end_left", "drive.slot.end_right")
        ]
        lip = (ends[1] - ends[0]) / np.linalg.norm(ends[1] - ends[0])
        for uv in ends:
            c = Corner(far_arms=True)
            v = c.initialise(img, uv + [1.0, -1.0])
            assert v, v.reason
            out.append(float(lip @ (c.track(img).point - uv)))
    return out


def test_the_remote_cameras_put_the_slots_ends_where_they_are_along_the_lip(catalogue):
    """Along the lip (the slot ends' disparity, which turns the disk about L): with the multisampling
    alone the ends sit up to 0.18 px off (0.13 rms); through the remote's cameras 0.08 at most (0.04 rms)."""
    w = World()
    w.reset("floppy")
    plain, camera = Renderer(w.model), camera_renderer(w.model)
    try:
        rough = _along_lip_errors(plain, w, catalogue)
        fine = _along_lip_errors(camera, w, catalogue)
    finally:
        plain.close()
        camera.close()
    rms = lambda e: float(np.sqrt(np.mean(np.square(e))))  # noqa: E731
    assert rms(fine) < 0.06 and max(abs(e) for e in fine) < 0.1, fine
    assert rms(rough) > 2 * rms(fine), (rough, fine)
