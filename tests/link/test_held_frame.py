"""An operator who takes minutes to pick: the frame the operation is picked on is kept at the remote
(asked for by the ground while it is built), with the frames after it in which something moved, so
catch-up still finds the picks and follows them to the present however long the picking took."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from servo.operation import LineThrough, Meet, PatternPoint, TargetPoint
from servo.site import Frame
from sim.experiment import spec, true_errors
from sim.frame_ring import FrameRing, entry
from sim.link.channel import LinkSettings
from sim.linked import LinkedSites
from sim.remote import RemoteConfig
from tracking.targets import TargetDetector

FIXTURE = ("target_13", "target_14", "target_15", "target_16")


def linked(ex, believed, start, link: LinkSettings, **kw) -> LinkedSites:
    ex.reset(start)
    return LinkedSites(ex.world, believed, link, renderer=ex.renderer, **kw)


# a ring of 6 s (a 2 s link's round trip and some), frames at 1 Hz while idle and few images down: ten
# minutes of the site's time in about a minute
SHORT = RemoteConfig(buffer_s=6.0, idle_camera_hz=1.0, image_hz=0.2)
SLIDING = replace(SHORT, idle_camera_hz=10.0)  # while the fixture slides: small steps between frames


def _picked_spec(ls, det: TargetDetector):
    """The fixture's positioning with its four targets clicked on the newest images that came down."""
    assert ls.run_until(lambda: ls.ground.pair(("ext_left", "ext_right")) is not None, 10.0)
    left, right = ls.ground.pair(("ext_left", "ext_right"))
    clicks = {}
    for im in (left, right):
        found = {d.target_id: d.centre for d in det.detect(im.decode())}
        clicks[im.camera] = {tid: found[tid] for tid in (13, 14, 15, 16)}
    pattern = [
        PatternPoint(n, tuple((c, *map(float, clicks[c][tid])) for c in clicks))
        for n, tid in zip("ABCD", (13, 14, 15, 16), strict=True)
    ]
    feats = (TargetPoint("P", 10), *pattern, LineThrough("L", "A", "B"), LineThrough("M", "C", "D"))
    return replace(spec("positioning"), features=(*feats, Meet("Q", "L", "M")), frame_id=left.frame), clicks


def test_picks_made_over_ten_minutes_while_the_fixture_slid_are_caught_up_and_converge(ex, believed, start):
    """Ten minutes between the pick and the dispatch, 300 times the remote's ring, and the fixture slid
    35 mm after the pick: the held frame and the frames of the slide are kept (the arm never moved: the
    images said the scene did), nothing else is, and P goes where the fixture is now."""
    ls = linked(ex, believed, start, LinkSettings.symmetric(2.0), config=SHORT)
    det = TargetDetector()
    moved = np.array([-0.035, 0.0, 0.0])
    body = [ex.world.model.body(n).id for n in FIXTURE]
    original = ex.world.model.body_pos[body].copy()
    try:
        s, clicks = _picked_spec(ls, det)
        ls.ground.keep(s.frame_id)
        assert ls.run_until(lambda: (ls.ground.telemetry or {}).get("held_frame") == s.frame_id, 10.0)
        n = round(1.5 / ls.dt)
        ls.remote.config = SLIDING
        for _ in range(n):  # the fixture slides while the operator picks
            ex.world.model.body_pos[body] += moved / n
            ls.step()
        ls.remote.config = SHORT
        ls.run_for(600.0)
        # bounded: the ring's span, the held frame and the slide's frames
        slide = 1.5 * SLIDING.idle_camera_hz
        assert len(ls.remote.ring) <= SHORT.buffer_s * SHORT.idle_camera_hz + 2 + slide + 2
        assert ls.remote.ring.oldest == s.frame_id
        op = ls.ground.dispatch(s)
        assert ls.run_until(lambda: ls.ground.result(op) is not None, 40.0)
        r = ls.ground.result(op)
        assert r["status"] == "converged", r["reason"]
        assert ls.remote.ring.held is None  # let go on the dispatch it was kept for
        now_at = {d.target_id: d.centre for d in det.detect(ls.remote.ring.newest["ext_left"].image)}
        assert min(np.linalg.norm(now_at[t] - clicks["ext_left"][t]) for t in (13, 14, 15, 16)) > 20.0
        mm, _ = true_errors(ex.world, ex.catalogue, "positioning")
        assert mm < 0.35
    finally:
        ex.world.model.body_pos[body] = original
        ls.close()


def test_a_frame_no_longer_in_the_ring_cannot_be_kept_and_the_ground_is_told_why(ex, believed, start):
    ls = linked(ex, believed, start, LinkSettings.symmetric(1.0), config=SHORT)
    try:
        s, _ = _picked_spec(ls, TargetDetector())
        ls.run_for(SHORT.buffer_s)  # the operator asks only after the ring has let the frame go
        ls.ground.keep(s.frame_id)
        ls.run_for(2.5)
        notes = [t for _, t in ls.ground.notes if t.startswith(f"frame {s.frame_id} cannot be kept")]
        assert notes and "no longer held" in notes[0], ls.ground.notes
        assert (ls.ground.telemetry or {}).get("held_frame") is None
    finally:
        ls.close()


def _set(index: int, t: float, grey: int, q: float) -> tuple[dict[str, Frame], dict[str, float]]:
    image = np.full((48, 64), grey, np.uint8)
    return {"a": Frame("a", index, t, image), "b": Frame("b", index, t, image.copy())}, {"j1": q, "j2": 0.0}


def test_the_ring_keeps_after_the_held_frame_only_what_moved_and_lets_it_go_past_its_bound():
    ring = FrameRing(span_s=1.0, keep_max=5)
    for i in range(10):
        ring.add(entry(*_set(i, 0.1 * i, 100, 0.0)), 0.1 * i)
    assert ring.pin(3) == ""
    assert "no longer held" in ring.pin(-5) and ring.held is None
    assert ring.pin(4) == ""
    t = 1.0
    for i in range(10, 40):  # three seconds at rest: only the held frame stays past the span
        t = 0.1 * i
        ring.add(entry(*_set(i, t, 100, 0.0)), t)
    assert ring.oldest == 4
    assert len(ring.sets()) == 1 + 11  # the held one, and the span's
    # a joint that moved less than the bound is rest; more, and the frame is kept
    for i, q in zip(range(40, 44), (5e-5, 5e-5, 3e-4, 3e-4), strict=True):
        ring.add(entry(*_set(i, 0.1 * i, 100, q)), 0.1 * i)
    # a scene that changed: kept (a grey level of 3 is noise, 10 is not)
    for i, g in zip(range(44, 47), (103, 110, 110), strict=True):
        ring.add(entry(*_set(i, 0.1 * i, g, 3e-4)), 0.1 * i)
    for i in range(47, 70):
        ring.add(entry(*_set(i, 0.1 * i, 110, 3e-4)), 0.1 * i)
    kept = [fs["a"].index for fs in ring.sets() if fs["a"].index < 58]
    assert kept == [4, 42, 45], kept
    assert [fs["a"].index for fs in ring.since(42)][:2] == [42, 45]
    # the arm in motion for longer than the bound: let go, with the reason
    said = [ring.add(entry(*_set(i, 0.1 * i, 110, 1e-3 * i)), 0.1 * i) for i in range(70, 90)]
    why = [w for w in said if w]
    assert len(why) == 1 and "was let go" in why[0] and "more than 5 frames" in why[0]
    assert ring.held is None and all(fs["a"].index >= 79 for fs in ring.sets())
