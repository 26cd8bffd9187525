"""The floppy demo's guided mode: the steps of ``app.demo.floppy`` walked on the operator's session, for
the page. It says what to click next and why, makes each click the pick its step asks for (named, and
as an edge or a corner), builds the constructions once every feature is picked, and after phase 1 has
converged and the operator has looked at the mouth on the final images, sets up phase 2. The headless
demo makes the same calls (``play_phase1``), with a simulated operator's clicks.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from app.demo import floppy, oru
from app.session import FrameSet, Reply, Session
from app.session.operations import RIGS

if TYPE_CHECKING:  # the headless demo's simulated operator; in the page a person clicks
    from app.session.truth import OperatorEye

LEFT, RIGHT = RIGS["external"]


class FloppyGuide:
    """Where the operator is in the floppy insertion: picking, built, phase 1 sent, phase 2 set up."""

    def __init__(self) -> None:
        self.stage = "idle"  # idle, picking, built, phase 1, phase 2 (set up), inserting

    def start(self, session: Session, frames: FrameSet | None) -> Reply:
        """Begin the insertion on the held images (the targets give the epipolar geometry)."""
        if session.scene != "floppy":
            return Reply(
                False, f"the floppy demo needs the floppy scene, not {session.scene}: choose it in the scene menu"
            )
        if frames is None:
            return Reply(False, "no images of both external cameras of one instant have come down yet")
        got = session.begin("insertion", frames, "targets")
        self.stage = "picking" if got.ok else "idle"
        return Reply(got.ok, self.prompt(session) if got.ok else got.text)

    def step(self, session: Session) -> floppy.Step | None:
        """The first step whose feature is not yet picked in both images."""
        return next((st for st in floppy.STEPS if st.name not in session.features), None)

    def prompt(self, session: Session | None) -> str:
        if self.stage == "idle" or session is None:
            return "press **start** on the held images: 8 features to click, the constructions are built for you"
        if self.stage == "picking":
            st = self.step(session)
            if st is None:
                return "every feature is picked: **build the constructions** (P, R, S, L and M, no clicks)"
            n = floppy.STEPS.index(st) + 1
            if session.pending is not None:
                if st.both:
                    how = "click it"
                elif session.pending.best is None:
                    how = "no match is proposed, click it"
                else:
                    how = "accept the proposal if it lights up the same feature, or click it"
                return f"step {n} of {len(floppy.STEPS)}, {st.name}: now the same feature in the right image: {how}"
            return f"step {n} of {len(floppy.STEPS)}, {st.name}: {st.prompt} (left image first)"
        if self.stage == "built":
            return "read the checks, then **dispatch** phase 1: the disk goes to the slot's mouth on its own"
        if self.stage == "phase 1":
            return (
                "when phase 1 has converged, look at the final images: the disk above the slot, parallel to it; "
                "then **confirm and insert**"
            )
        if self.stage == "phase 2":
            return "phase 2 set up on the final images: **dispatch** it; it stops seated, or says why not"
        return "phase 2 is running: the disk goes into the slot and stops seated, or the remote says why not"

    def click(
        self, session: Session, camera: str, u: float, v: float, frame: int, to: tuple[float, float] | None = None
    ) -> Reply:
        """A click on an image (a stroke, with ``to``), as the current step's pick (or its match in the
        other image)."""
        st = self.step(session) if self.stage == "picking" else None
        if st is None:
            return Reply(False, "no pick is asked for now: " + self.prompt(session))
        if session.pending is not None:
            return session.pick(camera, u, v, frame=frame, to=to)
        if camera != LEFT:
            return Reply(False, f"{st.name}: click it in the left image first, then its match in the right")
        return session.pick(camera, u, v, frame=frame, type=floppy.pick_type(st), name=st.name, to=to)

    def build(self, session: Session) -> Reply:
        """The constructions, once every feature is picked."""
        if self.stage != "picking" or self.step(session) is not None:
            return Reply(False, "pick every feature first: " + self.prompt(session))
        for c in floppy.CONSTRUCTS:
            r = session.construct(c.kind, c.of, c.name, c.height_mm)
            if not r.ok:
                return Reply(False, f"{c.name}: {r.text}")
        self.stage = "built"
        return Reply(True, self.prompt(session))

    def dispatched(self) -> None:
        self.stage = {"built": "phase 1", "phase 2": "inserting"}.get(self.stage, self.stage)

    def confirm(self, session: Session, frames: FrameSet | None) -> Reply:
        """Phase 2 on the images the operator has looked at: the drive's features kept, the plan set."""
        if self.stage != "phase 1":
            return Reply(False, "dispatch phase 1 and let it converge first: " + self.prompt(session))
        if frames is None:
            return Reply(False, "no final images have come down yet")
        why = floppy.build_phase2(session, frames)
        if why:
            return Reply(False, why)
        self.stage = "phase 2"
        return Reply(True, self.prompt(session))

    @staticmethod
    def options(stage: str) -> dict:
        """The dispatch options of the phase being sent."""
        return dict(floppy.PHASE1.options if stage == "built" else floppy.PHASE2.options)


ATTEMPTS = 5  # a pick refused or highlighted on the wrong feature is put right, or undone and tried again
STROKE_SPAN = 0.08  # a stroke runs this share of the edge's length either side of the click's place


def highlighted(r: Reply, camera: str):
    """What the page highlights for a pick's answer in ``camera``: the snap, or the feature it made."""
    if r.snapped is not None and r.snapped.camera == camera:
        return r.snapped
    return r.feature.picks.get(camera) if r.feature is not None else None


def look(session: Session, eye: OperatorEye, label: str, camera: str, r: Reply) -> tuple[bool, int]:
    """A person looks at what a pick highlighted: whether it is the feature meant, once put right, and the
    gestures that took. When it is another feature, or the click fitted several, the alternative that is
    the feature meant is taken (one gesture: a click on it)."""
    h = highlighted(r, camera)
    if r.ok and h is not None and eye.sees(label, camera, h):
        return True, 0
    for k, a in enumerate(r.alternatives, 1):
        if eye.sees(label, camera, a.snapped):
            c = session.choose(k)
            h = highlighted(c, camera)
            return bool(c.ok and h is not None and eye.sees(label, camera, h)), 1
    return False, 0


def play_phase1(guide: FloppyGuide, session: Session, frame: int, eye: OperatorEye) -> tuple[int, str]:
    """The guide's steps done as an operator does them, and the constructions built: click, look at what
    the page highlights, take the alternative meant or stroke along the edge when it is another; look at
    the proposed matches and accept the one meant, or click it when none is; undo and click again when
    nothing else puts it right. Returns the gestures it took on the images (every click, stroke,
    alternative taken, candidate chosen by its number and undo; accepting the first proposed match is the
    proposal's button, not counted) and why it gave up (empty when phase 1 is built)."""
    gestures = 0
    for st in floppy.STEPS:
        why = ""
        for k in range(ATTEMPTS):
            along = st.along + 0.04 * ((k + 1) // 2) * (-1) ** k  # the next click a little along the edge
            why, n = _pick_left(guide, session, frame, eye, st, along)
            gestures += n
            if why:
                continue
            if not st.both:
                # the proposal's candidates, drawn numbered in the right image, looked at before accepting:
                # the first taken with the proposal's button, another chosen by its number (a gesture)
                k = _proposed(session, eye, st.label)
                if k is not None:
                    done = session.accept(k)
                    gestures += int(k > 0)
                    if done.ok and eye.sees(st.label, RIGHT, session.features[st.name].picks[RIGHT]):
                        break
                    if done.ok:  # taken, yet not the feature meant after all: undone, picked by hand
                        session.undo()
                        why, n = _pick_left(guide, session, frame, eye, st, along)
                        gestures += 1 + n
                        if why:
                            continue
                # none of them is the one meant: it is clicked in the right image
            r = guide.click(session, RIGHT, *eye.click(st.label, RIGHT, along), frame)
            ok, n = look(session, eye, st.label, RIGHT, r)
            gestures += 1 + n
            lit = r.alternatives and session.pending is not None  # offered, none the one meant: still awaited
            if not ok and lit and floppy.pick_type(st) == "edge":
                u, v, to = _stroke(eye, st.label, RIGHT, along)  # the match still awaited: stroked along it
                r = guide.click(session, RIGHT, u, v, frame, to=to)
                ok, n = look(session, eye, st.label, RIGHT, r)
                gestures += 1 + n
            if ok:
                break
            why = r.text if not r.ok else f"{st.name}: the highlighted match is not the {st.label} meant"
            session.undo()
            gestures += 1
        else:
            return gestures, why
    built = guide.build(session)
    return gestures, "" if built.ok else built.text


def _proposed(session: Session, eye: OperatorEye, label: str) -> int | None:
    """The number of the proposed candidate that is the feature meant, as a person sees the candidates
    drawn; None when none is."""
    prop = session.pending
    if prop is None:
        return None
    return next((k for k, c in enumerate(prop.candidates) if eye.sees(label, prop.camera, c)), None)


def _stroke(eye: OperatorEye, label: str, camera: str, along: float) -> tuple[float, float, tuple[float, float]]:
    """A stroke along an edge around ``along``: its start (u, v) and its end."""
    a = eye.click(label, camera, along - STROKE_SPAN)
    return (*a, eye.click(label, camera, along + STROKE_SPAN))


def _pick_left(
    guide: FloppyGuide, session: Session, frame: int, eye: OperatorEye, st: floppy.Step, along: float
) -> tuple[str, int]:
    """The step's feature picked in the left image: a click, put right by an alternative or a stroke when
    it lit another; why not (refused, or still another feature) or nothing when it is the feature meant,
    and the gestures it took. A wrong pick there needs no undo: the next pick in the left image
    replaces it."""
    r = guide.click(session, LEFT, *eye.click(st.label, LEFT, along), frame)
    ok, n = look(session, eye, st.label, LEFT, r)
    gestures = 1 + n
    lit = highlighted(r, LEFT) or (r.alternatives[0].snapped if r.alternatives else None)
    if not ok and floppy.pick_type(st) == "edge" and eye.beside(st.label, LEFT, lit):
        # the edge beside the one meant lit (or was offered): a stroke along the one meant; a refusal, or
        # an edge lit somewhere else, is clicked again elsewhere
        u, v, to = _stroke(eye, st.label, LEFT, along)
        r = guide.click(session, LEFT, u, v, frame, to=to)
        ok, n = look(session, eye, st.label, LEFT, r)
        gestures += 1 + n
    if ok:
        return "", gestures
    return (f"{st.name}: {r.text}" if not r.ok else f"{st.name}: the pick highlighted is not the {st.label}"), gestures


class OruGuide:
    """Where the operator is in the ORU grasp (``app.demo.oru``): picking the four edges in the left palm
    image, built (P2 and P1, the roles), grasping (the approach input to hold)."""

    def __init__(self) -> None:
        self.stage = "idle"  # idle, picking, built, grasping, done
        self.outcome = ""

    def start(self, session: Session, frames: FrameSet | None) -> Reply:
        if session.scene != "oru":
            return Reply(False, f"the ORU grasp needs the oru scene, not {session.scene}: choose it in the scene menu")
        if frames is None:
            return Reply(False, "no images of the palm cameras have come down yet")
        got = session.begin("grasp", frames)
        self.stage = "picking" if got.ok else "idle"
        return Reply(got.ok, self.prompt(session) if got.ok else got.text)

    def step(self, session: Session) -> tuple[str, str, str, tuple[float, ...]] | None:
        return next((st for st in oru.STEPS if st[0] not in session.features), None)

    def prompt(self, session: Session | None) -> str:
        if self.stage == "idle" or session is None:
            return (
                "put the hand 10-15 cm above the ORU, its markings in the left palm image, then press **start**: "
                "4 edges to click there"
            )
        if self.stage == "picking":
            st = self.step(session)
            if st is None:
                return "every edge is picked: **build P2 and P1** (the two meets, no clicks)"
            n = [s[0] for s in oru.STEPS].index(st[0]) + 1
            return f"step {n} of {len(oru.STEPS)}, {st[0]}: {st[2]} (left palm image)"
        if self.stage == "built":
            return "read the checks, then **dispatch**: vision holds l1 on H and P1 on P2 while you approach"
        if self.stage == "done":
            return f"{self.outcome}; **start the grasp** again on new images for another"
        return (
            "hold **approach** down: the hand approaches while you hold it and stops when you let go; the "
            "rangefinders take the attitude near the surface; touchdown, close and lift are the remote's"
        )

    def click(
        self, session: Session, camera: str, u: float, v: float, frame: int, to: tuple[float, float] | None = None
    ) -> Reply:
        st = self.step(session) if self.stage == "picking" else None
        if st is None:
            return Reply(False, "no pick is asked for now: " + self.prompt(session))
        return session.pick(camera, u, v, frame=frame, type="edge", name=st[0], to=to)

    def build(self, session: Session) -> Reply:
        if self.stage != "picking" or self.step(session) is not None:
            return Reply(False, "pick every edge first: " + self.prompt(session))
        for r in (
            session.construct("intersection", ["h", "f"], "P2"),
            session.construct("intersection", ["l1", "l2"], "P1"),
            session.assign("H", "h"),
            session.assign("P", "P2"),
            session.assign("L", "l1"),
            session.assign("Q", "P1"),
        ):
            if not r.ok:
                return Reply(False, r.text)
        self.stage = "built"
        return Reply(True, self.prompt(session))

    def dispatched(self) -> None:
        self.stage = "grasping" if self.stage == "built" else self.stage

    def ended(self, status: str, reason: str) -> None:
        """The grasp's result came down: what the operator reads last."""
        self.stage, self.outcome = (
            "done",
            (
                "the grasp converged: the ORU is in the hand, 5 cm up"
                if status == "converged"
                else f"{status}: {reason}"
            ),
        )

    @staticmethod
    def options() -> dict:
        """The grasp's dispatch options."""
        return {"timeout_s": oru.TIMEOUT_S}
