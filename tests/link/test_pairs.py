"""Stereo pairs through a jittery, lossy link: the ground pairs each camera's images by frame.

Jitter near the image period reorders the two cameras' images and loss leaves one without its twin; the
ground keeps a short history of each camera's images, so every frame whose two images both came down
becomes a pair, and a pair is never lost to the order they came in.
"""

from __future__ import annotations

from sim.link.channel import DirectionSettings, LinkSettings
from sim.linked import LinkedSites, PairWatch

RIG = ("ext_left", "ext_right")
LOSSY = DirectionSettings(3.0, jitter_s=0.5, loss=0.2)


def _watch(ex, believed, start, link: LinkSettings, seconds: float) -> PairWatch:
    ex.reset(start)
    ls = LinkedSites(ex.world, believed, link, renderer=ex.renderer, seed=3)
    try:
        ls.run_until(lambda: ls.ground.pair(RIG) is not None, 20.0)
        return ls.watch_pairs(RIG, seconds)
    finally:
        ls.close()


def test_pairs_keep_coming_through_a_jittery_lossy_link(ex, believed, start):
    w = _watch(ex, believed, start, LinkSettings(LOSSY, LOSSY), 60.0)
    # every frame whose two images came down was the ground's pair in its turn, newest first and none
    # lost to the order they arrived in (the last may still await its turn at the end)
    assert sorted(w.pairs) == w.pairs
    assert w.both_came - set(w.pairs) <= {max(w.both_came)}
    # and so they come at the rate both images survive the loss: (1 - loss)^2 of the sets sent, less a
    # margin of three standard deviations for the draw over this many sets
    kept = (1 - LOSSY.loss) ** 2
    sigma = (w.sent * kept * (1 - kept)) ** 0.5
    assert w.sent >= 100 and len(w.pairs) >= kept * w.sent - 3 * sigma, (len(w.pairs), w.sent)


def test_an_image_overtaken_on_the_way_does_not_replace_the_newer_one(ex, believed, start):
    jittery = DirectionSettings(1.0, jitter_s=1.5)  # three times the image period: images overtake
    ex.reset(start)
    ls = LinkedSites(ex.world, believed, LinkSettings(jittery, jittery), renderer=ex.renderer, seed=5)
    shown: dict[str, int] = {}
    overtaken = 0
    try:
        end = ls.clock.now() + 30.0
        while ls.clock.now() < end:
            ls.step()
            for m in ls.ground.last_poll:
                if m.kind == "image" and m.body["frame"] < shown.get(m.body["camera"], -1):
                    overtaken += 1
            for cam in RIG:
                im = ls.ground.images.get(cam)
                if im is not None:
                    assert im.frame >= shown.get(cam, -1)  # the screen never steps back
                    shown[cam] = im.frame
    finally:
        ls.close()
    assert overtaken > 0  # the link did reorder images
