"""The guided demos on the page (the floppy insertion, the ORU grasp): each guide's prompt and buttons,
wired to the station.

Nothing is decided here: each button hands one call of the guide (``app.demo.guide``) to the station's
loop (where the session lives) and shows its answer; while the guide asks for picks, clicks on the
camera screens go to it instead of the free-form panel.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import viser

from app.demo.guide import FloppyGuide, OruGuide
from app.demo.oru import APPROACH_M_S, start_joints
from app.page.deadman import HELD_COMMAND_S, HOLD_TICK_HZ
from app.page.screens import Click
from app.session import Reply
from app.session.operations import RIGS
from app.station import Station


class GuidePanel:
    """The guided floppy insertion: its prompt and buttons."""

    TITLE = "Guided demo: floppy insertion"

    def __init__(
        self,
        server: viser.ViserServer,
        station: Station,
        said: Callable[[str], None],
        guard: Callable = lambda f: f,
        open_: bool = False,
    ) -> None:
        self.station, self.said = station, said
        self.guide = self._guide()
        with server.gui.add_folder(self.TITLE, expand_by_default=open_):
            self.prompt = server.gui.add_markdown(self.guide.prompt(None))
            for label, fn in self._buttons():
                b = server.gui.add_button(label)
                b.on_click(guard(lambda _e, fn=fn: fn()))
            for label, fn in self._held_buttons():
                b = server.gui.add_button(label)
                b.on_hold(guard(lambda _e, fn=fn: fn()), callback_hz=HOLD_TICK_HZ)

    @staticmethod
    def _guide() -> FloppyGuide:
        return FloppyGuide()

    def _buttons(self) -> tuple[tuple[str, Callable[[], None]], ...]:
        return (
            ("start", self._start),
            ("accept the match", lambda: self._session(lambda s: s.accept(0))),
            ("undo the last pick", lambda: self._session(lambda s: s.undo())),
            ("build the constructions", lambda: self._session(self.guide.build)),
            ("dispatch", self._dispatch),
            ("confirm and insert", self._confirm),
        )

    def _held_buttons(self) -> tuple[tuple[str, Callable[[], None]], ...]:
        """Buttons that act while they are held down, once a tick."""
        return ()

    @property
    def wants_clicks(self) -> bool:
        return self.guide.stage == "picking"

    def click(self, c: Click) -> None:
        self._session(lambda s: self.guide.click(s, c.camera, c.u, c.v, c.frame, to=c.to))

    # -- actions, each one call in the station's loop ---------------------------------------------------
    def _start(self) -> None:
        self._session(lambda s: self.guide.start(s, self.station.held_frames(RIGS["external"])))

    def _confirm(self) -> None:
        self._session(lambda s: self.guide.confirm(s, self.station.held_frames(RIGS["external"])))

    def _dispatch(self) -> None:
        stage = self.guide.stage
        if stage not in ("built", "phase 2"):
            self._show(Reply(False, self.guide.prompt(self.station.session)))
            return

        def send() -> Reply:
            sent = self.station.dispatch_session(**FloppyGuide.options(stage))
            if sent.ok:
                self.guide.dispatched()
            return sent

        self._call(send)

    def _session(self, fn: Callable) -> None:
        self._call(lambda: fn(self.station.session))

    def _call(self, fn: Callable[[], Reply]) -> None:
        fut = self.station.call(fn)
        fut.add_done_callback(
            lambda f: self._show(f.result() if f.exception() is None else Reply(False, f"error: {f.exception()}"))
        )

    def _show(self, r: Reply) -> None:
        self.said(("" if r.ok else "**choose**: " if r.alternatives else "**refused**: ") + r.text)
        self.refresh()

    def refresh(self) -> None:
        s = self.station.session
        if s is not None:
            self.prompt.content = f"**{self.guide.prompt(s)}**"


class OruGuidePanel(GuidePanel):
    """The guided ORU grasp: its prompt and buttons; the approach is a button held down: the approach input
    goes on while it is held and stops when it is let go."""

    TITLE = "Guided demo: ORU grasp"
    _approaching: int | None = None  # the grasp the approach was last said for

    @staticmethod
    def _guide() -> OruGuide:
        return OruGuide()

    def _buttons(self) -> tuple[tuple[str, Callable[[], None]], ...]:
        return (
            ("hand above the ORU (the model's)", self._above),
            ("start the grasp", self._start),
            ("undo the last edge", lambda: self._session(lambda s: s.undo())),
            ("build P2 and P1", lambda: self._session(self.guide.build)),
            ("dispatch the grasp", self._dispatch),
        )

    def _held_buttons(self) -> tuple[tuple[str, Callable[[], None]], ...]:
        return (("approach (hold)", self._approach),)

    def _start(self) -> None:
        self._session(lambda s: self.guide.start(s, self.station.held_frames(RIGS["palm"])))

    def poll(self) -> None:
        """While the grasp runs, its result when it comes down (the page's loop asks twice a second)."""
        op = self.station.watching
        if self.guide.stage != "grasping" or op is None:
            return
        d = self.station.link.operations.get(op)
        if d is not None and d.result:
            self.guide.ended(d.result["status"], d.result.get("reason", ""))
            self.refresh()

    def _above(self) -> None:
        """Joint targets to 13 cm above where the model has the ORU (believed kinematics): the start."""

        def go() -> Reply:
            st = self.station
            t = st.link.telemetry
            if t is None:
                return Reply(False, "no telemetry yet: where the arm is is not known")
            q = start_joints(st.local, st.believed.kinematics, t["joints"])
            if q is None:
                return Reply(False, "13 cm above the ORU is out of the arm's reach from here")
            st.link.joints(q)
            return Reply(True, "the hand goes above the ORU; press **start the grasp** once its images are in")

        self._call(go)

    def _dispatch(self) -> None:
        if self.guide.stage != "built":
            self._show(Reply(False, self.guide.prompt(self.station.session)))
            return

        def send() -> Reply:
            sent = self.station.dispatch_session(**OruGuide.options())
            if sent.ok:
                self.guide.dispatched()
            return sent

        self._call(send)

    def _approach(self) -> None:
        op = self.station.watching
        if self.guide.stage != "grasping" or op is None:
            self._show(Reply(False, "dispatch the grasp first: the approach input steers it"))
            return
        self.station.velocity(np.r_[0.0, 0.0, -APPROACH_M_S, 0.0, 0.0, 0.0], HELD_COMMAND_S, op=op)
        if self._approaching != op:  # said once, not at every tick
            self._approaching = op
            self._show(Reply(True, f"approaching at {1000 * APPROACH_M_S:.0f} mm/s while you hold it"))
