"""A corner that stands still in the images (a scene corner of a fixed rig) with far arms: each arm that
runs on long enough gets a second window 40 px out, and the corner is the meet of lines through two
windows. Across its long arm it is then held by the arm's line, not by one short window's angle."""

import numpy as np
from synthetic import convex_image

from app.session.truth import feature_world
from sim.calibration import true_calibration
from sim.render import Renderer, camera_renderer
from sim.world import World
from tracking.corners import FAR_ARM_PX, Corner


def _slot_end(corner: np.ndarray, tilt: float, size=(200, 100)) -> np.ndarray:
    """A dark plate on a bright ground like the floppy slot's end: a long side (110 px) at ``tilt`` from
    the image's u axis and a short one (18 px) turned 70 degrees from it, meeting at ``corner``."""
    d = np.array([np.cos(tilt), np.sin(tilt)])
    s = np.array([np.cos(tilt + np.radians(70)), np.sin(tilt + np.radians(70))])
    far = corner + 110 * d + 18 * s

    def inward(n: np.ndarray) -> float:  # convex_image's angle for a half-plane of inward normal n
        return float(np.arctan2(n[0], -n[1]))

    n1, n2 = s - (s @ d) * d, d - (d @ s) * s
    sides = [(corner, inward(n1)), (corner, inward(n2)), (far, inward(-n1)), (far, inward(-n2))]
    # the region is the plate, drawn dark on the bright ground
    return convex_image([sides], size=size, values=[30.0], background=200.0)


def _slot_end_errors(renderer: Renderer, world: World, catalogue, far_arms: bool) -> tuple[np.ndarray, np.ndarray]:
    """The floppy slot's two ends in both external images, tracked as corners against their true images:
    the errors along the lip and across it (px)."""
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
        for uv in ends:
            c = Corner(far_arms=far_arms)
            v = c.initialise(img, uv + [1.0, -1.0])
            assert v, v.reason
            e = c.track(img).point - uv
            along.append(float(lip @ e))
            across.append(float(np.array([-lip[1], lip[0]]) @ e))
            if far_arms:  # the lip runs on 96 mm; the slot's end, 6 mm and the bezel's 25, does not
                assert sum(f is not None for f in c.far) == 1
    return np.array(along), np.array(across)


def test_far_arms_hold_the_drive_slots_ends_across_its_lip(catalogue):
    """The floppy slot's two ends in both external images, rendered: across the lip (what moves the
    line M of the insertion), one window an arm leaves up to 0.21 px; the lip's far arm, under 0.07."""
    w = World()
    w.reset("floppy")
    r = Renderer(w.model)
    _, one = _slot_end_errors(r, w, catalogue, far_arms=False)
    _, two = _slot_end_errors(r, w, catalogue, far_arms=True)
    r.close()
    one, two = np.abs(one), np.abs(two)
    assert max(two) < 0.1, two
    assert max(two) < 0.5 * max(one), (one, two)


def test_the_remote_cameras_put_the_slots_ends_where_they_are(catalogue):
    """The remote site's cameras (sim.render.camera_renderer) average a 2 x 2 block of multisampled
    pixels into each, where the multisampling alone steps a straight edge's rows by its few coverage
    levels. Along the lip (the slot
    ends' disparity, which turns the disk about L) and across it (the lip's line, which M stands on):
    with the multisampling alone the four ends spread over several hundredths across the lip and sit up
    to 0.1 px off along it; through the remote's cameras within 0.01 px of each other across, 0.04 px rms
    along."""
    w = World()
    w.reset("floppy")
    plain, camera = Renderer(w.model), camera_renderer(w.model)
    try:
        rough_along, rough_across = _slot_end_errors(plain, w, catalogue, far_arms=True)
        along, across = _slot_end_errors(camera, w, catalogue, far_arms=True)
    finally:
        plain.close()
        camera.close()
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    # across, 0.003 px at most with the back liner up to the top face (0.035-0.064, one offset common to
    # all four, when a light band showed under the lip: the drive's comment)
    assert np.ptp(across) < 0.01 and np.abs(across).max() < 0.02, across
    assert rms(along) < 0.06 and np.abs(along).max() < 0.1, along
    assert np.ptp(rough_across) > 5 * np.ptp(across), (rough_across, across)
    assert rms(rough_along) > 1.5 * rms(along), (rough_along, along)


def test_a_far_arm_covered_is_dropped_and_the_corner_goes_on():
    corner, tilt = np.array([40.4, 30.7]), np.radians(-12.0)
    img = _slot_end(corner, tilt)
    c = Corner(far_arms=True)
    assert c.initialise(img, corner + 1.0)
    k = next(i for i, f in enumerate(c.far) if f is not None)
    # something dark passes over the far window: the long side's edge is gone there
    at = corner + FAR_ARM_PX * np.array([np.cos(c.arms[k]), np.sin(c.arms[k])])
    covered = img.copy()
    u, v = int(at[0]), int(at[1])
    covered[max(v - 14, 0) : v + 14, u - 12 : u + 12] = 30
    s = c.track(covered)
    assert not s.lost, s.reason
    assert c.far[k] is None
    assert np.linalg.norm(s.point - corner) < 0.3
