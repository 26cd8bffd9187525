"""The operator's hold-to-move handle: a gizmo under the camera screens in the 3-D view, a dead-man input.

Its arrows and rings are the world's axes at the hand (pull its z arrow up and the hand goes up; turn its
ring about z and the hand turns about the vertical). The hand moves while the handle is held away from
where it was grabbed, towards it, faster the farther (full speed at ``FULL_M`` or ``FULL_RAD``). Letting
go stops it at once (the drag's end), and so does a page that falls silent while a drag stands
(``STALE_S``: a tab that lost focus mid-drag may never report the release) or closes; a browser without
the control lease moves nothing. Each command moves for ``HOLD_S`` at most, renewed while the handle is
held, so a lost stop cannot leave the arm moving longer than that after the command that carried it.
The panel's nudge buttons stay for a tap; this is for holding.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import viser
import viser.transforms as vtf

SCALE_M = 0.08  # the gizmo's size in the 3-D view
# A held button's ticks a second (viser's on_hold): each tick's command lasts two ticks, so the hand stops
# within two tick periods of the button's release (plus the uplink, which no input takes back)
HOLD_TICK_HZ = 10.0
HELD_COMMAND_S = 2.0 / HOLD_TICK_HZ
FULL_M = 0.05  # handle offset for full speed
FULL_RAD = np.radians(30.0)
HOLD_S = 0.4  # how long each command moves the arm at most
RENEW_S = 0.15  # commands renewed this often while the handle is held still
STALE_S = 1.5  # a drag with no word from its page for this long stops


@dataclass
class _Drag:
    client_id: int
    position: np.ndarray  # where the handle was grabbed
    R: np.ndarray
    twist: np.ndarray
    heard: float  # monotonic time of the page's last word on this drag
    sent: float = 0.0


def hold_twist(offset_m: np.ndarray, turn_rad: np.ndarray, speed_mm_s: float, speed_deg_s: float) -> np.ndarray:
    """The twist (m/s, rad/s; world axes at the palm) for a handle moved ``offset_m`` and turned
    ``turn_rad`` (axis times angle) from where it was grabbed."""
    out = np.zeros(6)
    for part, vec, full, speed in (
        (slice(0, 3), np.asarray(offset_m, float), FULL_M, 1e-3 * speed_mm_s),
        (slice(3, 6), np.asarray(turn_rad, float), FULL_RAD, np.radians(speed_deg_s)),
    ):
        n = float(np.linalg.norm(vec))
        if n > 1e-9:
            out[part] = vec / n * speed * min(n / full, 1.0)
    return out


class HoldHandle:
    """The gizmo and its commands; ``tick`` is called from the page's loop (renewals, silence)."""

    def __init__(
        self,
        server: viser.ViserServer,
        send: Callable[[np.ndarray, float], None],
        allowed: Callable[[int], bool],
        said: Callable[[str, bool], None],
        speed: Callable[[], float],
        home: np.ndarray,
    ) -> None:
        # said(text, refused): a refusal (no lease) or why a hold stopped, for the operator's answer line
        self._send, self._allowed, self._said, self._speed = send, allowed, said, speed
        self._lock = threading.Lock()
        self._drag: _Drag | None = None
        self.home = tuple(map(float, home))
        self.handle = server.scene.add_transform_controls(
            "/operator/hold", scale=SCALE_M, line_width=3.0, disable_sliders=True, position=self.home
        )
        self.handle.on_update(self._on_update)

    @property
    def held(self) -> bool:
        return self._drag is not None

    def _on_update(self, event: viser.TransformControlsEvent) -> None:
        now = time.monotonic()
        cid = event.client_id
        with self._lock:
            d = self._drag
            if event.phase == "start":
                if not self._allowed(cid):
                    self._said("the hold handle needs the control lease", True)
                    return
                pos, R = np.array(event.target.position), vtf.SO3(np.array(event.target.wxyz)).as_matrix()
                self._drag = _Drag(cid, pos, R, np.zeros(6), now)
                return
            if d is None or d.client_id != cid:
                return
            if event.phase == "end":
                self._stop()
                return
            R = vtf.SO3(np.array(event.target.wxyz)).as_matrix()
            turn = vtf.SO3.from_matrix(R @ d.R.T).log()
            speed = self._speed()
            d.twist = hold_twist(np.array(event.target.position) - d.position, turn, speed, speed)
            d.heard = now
            self._command(d, now)

    def tick(self, now: float | None = None) -> None:
        """Renew a held command; stop a drag its page has been silent on for ``STALE_S``."""
        now = time.monotonic() if now is None else now
        with self._lock:
            d = self._drag
            if d is None:
                return
            if now - d.heard > STALE_S:
                self._stop("the hold handle stopped: no word from the page for 1.5 s")
            elif now - d.sent >= RENEW_S:
                self._command(d, now)

    def disconnected(self, client_id: int) -> None:
        with self._lock:
            if self._drag is not None and self._drag.client_id == client_id:
                self._stop("the hold handle stopped: its page closed")

    def _command(self, d: _Drag, now: float) -> None:
        self._send(d.twist.copy(), HOLD_S)
        d.sent = now

    def _stop(self, why: str = "") -> None:
        """Zero velocity at once, and the handle back at its home, square with the world."""
        d, self._drag = self._drag, None
        if d is not None:
            self._send(np.zeros(6), HOLD_S)
            self.handle.position, self.handle.wxyz = self.home, (1.0, 0.0, 0.0, 0.0)
        if why:
            self._said(why, False)
