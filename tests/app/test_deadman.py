"""The hold-to-move handle: the hand moves only while it is held, and stops the moment it is not."""

from __future__ import annotations

import numpy as np
import pytest
import viser

from app.page.deadman import FULL_M, HOLD_S, RENEW_S, STALE_S, HoldHandle, hold_twist


class _Rec:
    def __init__(self) -> None:
        self.sent: list[tuple[np.ndarray, float]] = []
        self.said: list[str] = []
        self.refusals: list[bool] = []

    def say(self, text: str, refused: bool) -> None:
        self.said.append(text)
        self.refusals.append(refused)


@pytest.fixture
def hold(free_port):
    server = viser.ViserServer(host="127.0.0.1", port=free_port, verbose=False)
    rec = _Rec()
    lease = {"holder": 1}
    h = HoldHandle(
        server,
        lambda twist, s: rec.sent.append((twist, s)),
        lambda cid: cid == lease["holder"],
        rec.say,
        lambda: 10.0,  # mm/s and deg/s
        np.array([0.1, -0.2, 0.3]),
    )
    yield h, rec
    server.stop()


def _event(h: HoldHandle, phase: str, client_id: int = 1, position=None) -> None:
    if position is not None:
        h.handle.position = tuple(position)
    h._on_update(viser.TransformControlsEvent(None, client_id, h.handle, phase))


def test_the_twist_points_where_the_handle_was_pulled_and_saturates_at_full_speed():
    v = hold_twist(np.array([0.0, 0.0, FULL_M / 2]), np.zeros(3), 10.0, 10.0)
    np.testing.assert_allclose(v, [0, 0, 0.005, 0, 0, 0], atol=1e-12)  # half the offset, half of 10 mm/s
    v = hold_twist(np.array([0.3, 0.4, 0.0]), np.array([0.0, 0.0, np.radians(60)]), 10.0, 20.0)
    np.testing.assert_allclose(v[:3], [0.006, 0.008, 0.0], atol=1e-12)  # 10 mm/s at most, along the pull
    np.testing.assert_allclose(v[3:], [0, 0, np.radians(20)], atol=1e-12)


def test_held_it_moves_and_renews_released_it_stops_at_once(hold):
    h, rec = hold
    p0 = np.array(h.handle.position)
    _event(h, "start")
    assert h.held and rec.sent == []  # a grab alone moves nothing
    _event(h, "update", position=p0 + [0.0, 0.0, 0.02])
    twist, s = rec.sent[-1]
    assert twist[2] > 0 and np.allclose(twist[[0, 1, 3, 4, 5]], 0) and s == HOLD_S
    # held still: the page says nothing, the command is renewed before it runs out
    n = len(rec.sent)
    h.tick(h._drag.sent + RENEW_S + 0.01)
    assert len(rec.sent) == n + 1 and rec.sent[-1][0][2] == twist[2]
    _event(h, "end")
    assert not h.held
    assert np.all(rec.sent[-1][0] == 0)  # the release is a stop, sent at once
    np.testing.assert_allclose(h.handle.position, p0)  # and the handle is back at its home
    n = len(rec.sent)
    h.tick()
    assert len(rec.sent) == n  # nothing after the release


def test_a_drag_its_page_falls_silent_on_stops_and_says_why(hold):
    h, rec = hold
    _event(h, "start")
    _event(h, "update", position=np.array(h.handle.position) + [0.01, 0.0, 0.0])
    h.tick(h._drag.heard + STALE_S + 0.01)
    assert not h.held and np.all(rec.sent[-1][0] == 0)
    assert rec.said[-1] == "the hold handle stopped: no word from the page for 1.5 s"


def test_a_page_that_closes_mid_drag_stops_the_hand(hold):
    h, rec = hold
    _event(h, "start")
    _event(h, "update", position=np.array(h.handle.position) + [0.01, 0.0, 0.0])
    h.disconnected(1)
    assert not h.held and np.all(rec.sent[-1][0] == 0)
    assert rec.said[-1] == "the hold handle stopped: its page closed" and not rec.refusals[-1]


def test_a_browser_without_the_lease_moves_nothing(hold):
    h, rec = hold
    _event(h, "start", client_id=2)
    _event(h, "update", client_id=2, position=np.array(h.handle.position) + [0.02, 0.0, 0.0])
    assert not h.held and rec.sent == []
    assert rec.said == ["the hold handle needs the control lease"] and rec.refusals == [True]
