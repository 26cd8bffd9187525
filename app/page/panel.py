"""The operator's panel: widgets wired to the session, nothing decided here.

Every widget's callback hands one session call to the station's loop (where the session and the local
model live) and shows its answer; a click on a camera screen is a pick. The prompt, the candidates, the
constructions' inputs and the checks are refreshed from the session after each answer.
"""

from __future__ import annotations

from collections.abc import Callable

import viser

from app.page.screens import Click
from app.session import Reply
from app.session.constructions import INPUT_KINDS
from app.session.operations import OPERATIONS, RIGS
from app.station import Station

PICK_AS = ("auto", "target", "corner", "edge", "pattern", "fixed")
NONE = "-"


class SessionPanel:
    def __init__(
        self, server: viser.ViserServer, station: Station, changed: Callable[[], None], guard: Callable = lambda f: f
    ) -> None:
        self.server, self.station, self.changed = server, station, changed
        gui = server.gui
        with gui.add_folder("Operation"):
            self.kind = gui.add_dropdown("operation", tuple(OPERATIONS), initial_value="positioning")
            begin = gui.add_button("begin on the images now")
            begin.on_click(guard(lambda _: self._begin()))
            self.prompt = gui.add_markdown("choose an operation and begin: the images are held while you pick")
            self.pick_as = gui.add_dropdown("pick as", PICK_AS, initial_value="auto")
            self.helper = gui.add_checkbox("picks build a construction", False)
            self.candidate = gui.add_dropdown("candidate", ("1",), initial_value="1")
            accept = gui.add_button("accept the candidate")
            accept.on_click(guard(lambda _: self._do(lambda s: s.accept(int(self.candidate.value) - 1))))
            # when a click fitted several features: the one of that number instead (a click on it does too)
            self.alternative = gui.add_number("alternative", 1, min=1, step=1)
            take = gui.add_button("take the alternative")
            take.on_click(guard(lambda _: self._do(lambda s: s.choose(int(self.alternative.value)))))
            self.label = gui.add_dropdown("model feature", (NONE,), initial_value=NONE)
            from_model = gui.add_button("pick from the model")
            from_model.on_click(guard(lambda _: self._from_model()))
            with gui.add_folder("Construction", expand_by_default=False):
                self.construction = gui.add_dropdown("kind", tuple(INPUT_KINDS), initial_value="line-through")
                self.inputs = [gui.add_dropdown(f"on {k}", (NONE,), initial_value=NONE) for k in "abc"]
                self.name = gui.add_text("name (a role fills it)", "")
                build = gui.add_button("build")
                build.on_click(guard(lambda _: self._construct()))
            with gui.add_folder("Registered features", expand_by_default=False):
                self.registered = gui.add_markdown("none yet")
                self.reg_feature = gui.add_dropdown("feature", (NONE,), initial_value=NONE)
                self.reg_label = gui.add_text("as label", "tool.tip")
                register = gui.add_button("register")
                register.on_click(guard(lambda _: self._register()))
                self.reg_use = gui.add_dropdown("use", (NONE,), initial_value=NONE)
                use = gui.add_button("use in this operation")
                use.on_click(guard(lambda _: self._use()))
            undo = gui.add_button("undo")
            undo.on_click(guard(lambda _: self._do(lambda s: s.undo())))
            clear = gui.add_button("clear")
            clear.on_click(guard(lambda _: self._do(lambda s: s.clear())))
            self.answer = gui.add_markdown("")
            self.checks = gui.add_markdown("")
            preview = gui.add_button("preview on the local model")
            preview.on_click(guard(lambda _: self._run(lambda: self.station.preview_session())))
            dispatch = gui.add_button("dispatch to the remote")
            dispatch.on_click(guard(lambda _: self._run(lambda: self.station.dispatch_session().text)))
            abort = gui.add_button("abort")
            abort.on_click(guard(lambda _: self.station.abort()))
        self._labels_filled = False

    # -- actions (viser's threads; the work is done in the station's loop) --------------------------------
    def _begin(self) -> None:
        kind = self.kind.value
        rig = RIGS[OPERATIONS[kind].rig]

        def begin():
            frames = self.station.held_frames(rig)
            if frames is None:
                return Reply(False, f"no images of {' and '.join(rig)} of one instant have come down yet")
            return self.station.session.begin(kind, frames)

        self._show(self.station.call(begin))

    def click(self, c: Click) -> None:
        pick_as = None if self.pick_as.value == "auto" else self.pick_as.value
        helper = self.helper.value
        self._do(lambda s: s.pick(c.camera, c.u, c.v, frame=c.frame, type=pick_as, helper=helper, to=c.to))

    def _from_model(self) -> None:
        if self.label.value != NONE:
            label = self.label.value
            self._do(lambda s: s.pick_label(label))

    def _register(self) -> None:
        name, label = self.reg_feature.value, self.reg_label.value.strip()
        if name != NONE and label:
            self._do(lambda s: s.register(label, name))

    def _use(self) -> None:
        if self.reg_use.value != NONE:
            label = self.reg_use.value
            self._do(lambda s: s.use(label))

    def _construct(self) -> None:
        kind = self.construction.value
        of = [d.value for d in self.inputs[: len(INPUT_KINDS[kind])]]
        name = self.name.value.strip() or None
        self._do(lambda s: s.construct(kind, of, name))

    def _do(self, fn: Callable) -> None:
        self._show(self.station.call(lambda: fn(self.station.session)))

    def _run(self, fn: Callable[[], str]) -> None:
        fut = self.station.call(fn)
        fut.add_done_callback(lambda f: self._said(f.result() if f.exception() is None else f"error: {f.exception()}"))

    def _show(self, fut) -> None:
        def done(f) -> None:
            e = f.exception()
            if e is not None:
                self._said(f"error: {e}")
                return
            r: Reply = f.result()
            self._said(("" if r.ok else "**choose**: " if r.alternatives else "**refused**: ") + r.text)

        fut.add_done_callback(done)

    def _said(self, text: str) -> None:
        self.answer.content = text
        self.refresh()
        self.changed()

    # -- what the panel shows -------------------------------------------------------------------------
    def refresh(self) -> None:
        s = self.station.session
        if s is None:
            return
        if not self._labels_filled:
            labels = tuple(f.label for f in s.catalogue if f.kind in ("target", "corner", "edge", "point"))
            self.label.options = (NONE, *labels)
            self._labels_filled = True
        p = s.prompt()
        held = f" · images held at frame {s.frames.index}" if s.operation is not None else ""
        self.prompt.content = f"**{p.text}**{held}"
        pending = s.pending
        n = len(pending.candidates) if pending is not None else 0
        self.candidate.options = tuple(str(k) for k in range(1, max(n, 1) + 1))
        names = (NONE, *s.features)
        for d in (*self.inputs, self.reg_feature):
            d.options = names
        self.reg_use.options = (NONE, *s.registered)
        self.registered.content = (
            "  \n".join(
                f"**{k}**: {f.type} {f.name}" + (f" ({f.label})" if f.label else "") for k, f in s.registered.items()
            )
            or "none yet"
        )
        if s.operation is not None and not isinstance(s.spec(), str):
            checks = s.checks()
            mark = {"refuse": "✗", "warn": "!", "ok": "✓"}
            self.checks.content = "  \n".join(f"{mark[c.level]} {c.text}" for c in checks)
        else:
            self.checks.content = ""
