"""The floppy insertion (paper section 3.3.1, fig. 3), phase 1: the disk to the slot's mouth on the
objects' own edges and corners.

The disk is not in the model: its points are the meets of its edges, each clicked away from the corner
(a corner's own windows would straddle the fingers, the label and whatever stands behind a vertex):
P, its leading corner towards the slot's right end; R, where the line of its label's top edge meets
that side (its trailing edge is half hidden by the fingers); S, its other leading corner. The drive is
registered: its two front vertical edges give the vanishing point V1 of the insertion direction, L is
the line through the right end of the slot's back lip towards V1 (the parallel-line construction), and
M is the slot's line raised by a stand-off: the line through the points a few millimetres up L and up
its twin through the left end (``StandOff``: exactly on the lines, only their height from the
calibration). Eq. 4 then puts P and R on L and S on M.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.session.operations import RIGS
from app.session.script import Construct, ScriptOperation
from app.session.session import Session
from app.session.truth import OperatorEye

STAND_OFF_MM = 6.0  # the leading edge above the lip at the end of phase 1
TOLERANCE_PX = 0.4  # the edge meets jitter by about 0.1 px from frame to frame: 0.12 px never settles


@dataclass(frozen=True)
class Step:
    name: str
    label: str  # the model feature it is (the demo's operator looks for it; the session is not told)
    prompt: str  # what the guided mode asks, and why
    along: float = 0.5  # where along an edge to click: clear of the label, the shutter and the fingers
    # clicked in both images: a line along the baseline crosses the epipolar lines too obliquely for a
    # proposal, and a small corner's proposal can be another corner; otherwise its match is accepted
    both: bool = True


STEPS: tuple[Step, ...] = (
    Step(
        "sb",
        "disk.edge.side_b",
        "click the disk's side edge nearer the slot's right end, accept its match: P and R lie on it",
        both=False,
    ),
    Step("ld", "disk.edge.lead", "click the disk's leading edge near that side, in both images", along=0.85),
    Step(
        "lb",
        "disk.label.top_edge",
        "click the top edge of the disk's label, in both images: R is where its line meets that side",
    ),
    Step("sa", "disk.edge.side_a", "click the disk's other side edge half way along, in both images: S lies on it"),
    Step(
        "e1", "drive.edge.side_front_left", "click the drive's left front vertical edge, accept its match", both=False
    ),
    Step(
        "e2",
        "drive.edge.side_front_right",
        "click the drive's right front vertical edge, accept its match: the two give V1",
        both=False,
    ),
    Step("x", "drive.slot.end_right", "click the right end of the slot's back lip, in both images"),
    Step("x2", "drive.slot.end_left", "click the left end of the slot's back lip, in both images"),
)
CONSTRUCTS: tuple[Construct, ...] = (
    Construct("P", "intersection", ["sb", "ld"], 0),
    Construct("R", "intersection", ["sb", "lb"], 0),
    Construct("S", "intersection", ["sa", "ld"], 0),
    Construct("L", "parallel-line", ["e1", "e2", "x"], 0),
    Construct("L2", "parallel-line", ["e1", "e2", "x2"], 0),
    Construct("xs", "stand-off", ["L", "x"], 0, STAND_OFF_MM),
    Construct("x2s", "stand-off", ["L2", "x2"], 0, STAND_OFF_MM),
    Construct("M", "line-through", ["xs", "x2s"], 0),
)


ATTEMPTS = 5  # a pick refused or highlighted on the wrong feature is undone and clicked again


def pick_steps(session: Session, frame: int, eye: OperatorEye) -> tuple[int, str]:
    """The steps done as an operator does them: click, look at what the page highlights, accept the
    proposed match or click it, undo and click again when either is not the feature meant. Returns the
    clicks it took, and why it gave up (empty when every step is picked)."""
    clicks = 0
    b = RIGS["external"][1]
    for st in STEPS:
        why = ""
        for k in range(ATTEMPTS):
            along = st.along + 0.04 * ((k + 1) // 2) * (-1) ** k  # the next click a little along the edge
            why = _pick_first(session, frame, eye, st, along)
            clicks += 1
            if why:
                continue
            done = session.accept(0) if not st.both else None
            if done is not None and done.ok and eye.sees(st.label, b, session.features[st.name].picks[b]):
                break
            if done is not None and done.ok:  # the proposal taken was another feature: pick both by hand
                session.undo()
                why = _pick_first(session, frame, eye, st, along)
                clicks += 1
                if why:
                    continue
            r = session.pick(b, *eye.click(st.label, b, along), frame=frame)
            clicks += 1
            if r.ok and eye.sees(st.label, b, session.features[st.name].picks[b]):
                break
            why = r.text if not r.ok else f"{st.name}: the highlighted match is not the {st.label} meant"
            session.undo()
        else:
            return clicks, why
    return clicks, ""


def _pick_first(session: Session, frame: int, eye: OperatorEye, st: Step, along: float) -> str:
    """One click on the step's feature in the first camera; why it is undone (refused, or another
    feature lit up), or nothing when it is the feature meant."""
    a = RIGS["external"][0]
    r = session.pick(a, *eye.click(st.label, a, along), frame=frame, type=_type(st), name=st.name)
    if r.ok and eye.sees(st.label, a, r.snapped):
        return ""
    if r.ok:
        session.undo()
    return f"{st.name}: {r.text}" if not r.ok else f"{st.name}: the pick highlighted is not the {st.label}"


def _type(st: Step) -> str:
    return "corner" if ".corner." in st.label or ".slot.end" in st.label else "edge"


def build_phase1(session: Session, frame: int, eye: OperatorEye) -> tuple[int, str]:
    """Phase 1 built in the session as the guided steps ask: the picks, then the constructions."""
    clicks, why = pick_steps(session, frame, eye)
    if why:
        return clicks, why
    for c in CONSTRUCTS:
        r = session.construct(c.kind, c.of, c.name, c.height_mm)
        if not r.ok:
            return clicks, r.text
    return clicks, ""


PHASE1 = ScriptOperation(
    "insertion",
    0,
    preview=False,  # the local model cannot find the disk's clicked edges again on its own images
    options={"tolerance_px": TOLERANCE_PX, "settle_cycles": 8, "timeout_s": 40.0},
)


# Phase 2 from the drive's model and the disk's size (a 3.5 inch disk: 90 mm wide, 0.5 mm here): the
# slot is 96 x 6 mm and 60 mm deep. Phase 1 put the disk's face in the plane of the slot's back lip and
# its side over the lip's end; it is centred before it goes in: half the slot's width less half the
# disk's thickness towards the cameras, half the spare width along the slot.
SLOT_DEPTH_MM, SLOT_WIDTH_MM, SLOT_LENGTH_MM = 60.0, 6.0, 96.0
DISK_WIDTH_MM, DISK_THICKNESS_MM = 90.0, 0.5
PHASE2 = ScriptOperation(
    "guarded insertion",
    0,
    preview=False,
    options={"timeout_s": 30.0},
)
PHASE2_SETTINGS = {
    "travel_mm": STAND_OFF_MM + SLOT_DEPTH_MM,
    "centre_across_mm": (SLOT_WIDTH_MM - DISK_THICKNESS_MM) / 2,
    "centre_along_mm": (SLOT_LENGTH_MM - DISK_WIDTH_MM) / 2,
    "speed_mm_s": 10.0,
    "seat_force_n": 3.0,
    "force_limit_n": 15.0,
}


def build_phase2(session: Session, frames) -> str:
    """Phase 2 on the images that show the disk at the mouth: the drive's features of phase 1 kept, L the
    axis, the slot's right end Q on it and its left end Q2; why not, or nothing."""
    for r in (
        session.follow_on("guarded insertion", frames),
        session.assign("Q", "x"),
        session.assign("Q2", "x2"),
        session.configure(**PHASE2_SETTINGS),
    ):
        if not r.ok:
            return r.text
    return ""


def clicks(steps: tuple[Step, ...] = STEPS) -> int:
    """How many clicks on the images the steps take when none is refused (accepting is not one)."""
    return sum(2 if s.both else 1 for s in steps)
