"""The floppy insertion (paper section 3.3.1, fig. 3): its steps, constructions and settings. Phase 1
takes the disk to the slot's mouth on the objects' own edges and corners; phase 2, once the operator has
looked at the mouth on the final images, pushes it into the slot under force control.

The disk is not in the model: its points are the meets of its edges, each clicked away from the corner
(a corner's own windows would straddle the fingers, the label and whatever stands behind a vertex):
P, its leading corner towards the slot's right end; R, where the line of its label's top edge meets
that side (its trailing edge is half hidden by the fingers); S, its other leading corner. The drive is
registered: its two front vertical edges give the vanishing point V1 of the insertion direction, L is
the line through the right end of the slot's back lip towards V1 (the parallel-line construction), and
M is the slot's line raised by a stand-off: the line through the points a few millimetres up L and up
its twin through the left end (``StandOff``: exactly on the lines, only their height from the
calibration). Eq. 4 then puts P and R on L and S on M, coming in higher first (``VIA_MM``).

``app.demo.guide`` walks these steps on the session, for the page and for the headless demo alike.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.session.script import Construct, ScriptOperation
from app.session.session import Session

# the leading edge above the lip at the end of phase 1, as the believed rig measures it: its scale made
# 6 mm asked anything from 3.7 to 8 mm, and at 3.7 the disk's corner came over the slot's end and hid it
STAND_OFF_MM = 10.0
# The disk comes in this much above the stand-off first: its turn to parallel, the slot's weak
# direction, happens clear of the drive (bench seed 17 turned 16 degrees on the way in and hit the lip).
VIA_MM = 25.0
# Converged when every component of the image error's mean over SETTLE_CYCLES is under MEAN_TOLERANCE_PX
# and each cycle's under SAMPLE_TOLERANCE_PX: the edge meets jitter by about 0.1 px from frame to frame,
# by several tenths where an edge runs beside a parallel one, and 0.4 px on every sample left three seeds
# in twenty stalled at the mouth. The mean's bound is what the angle asks: S off M by a pixel in one
# image turns the disk 2.5-5 degrees about L, and with every feature at its true image a mean under 0.2 px
# still stopped it up to 0.23 degrees from parallel (seeds 1-11); under 0.05 px over 12 cycles, seeds 1-20
# gave 0.10 degrees at the median, from 0.12, none stalled.
SAMPLE_TOLERANCE_PX, MEAN_TOLERANCE_PX, SETTLE_CYCLES = 0.8, 0.05, 12


DISK_WIDTH_MM, DISK_THICKNESS_MM = 90.0, 0.5  # a 3.5 inch disk, thin (see the disk in assets/workcell.xml)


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
    # clicked a quarter of the way down from the trailing end: the side's far window goes beside P, and
    # the two windows 45 px apart in place of 20 give the side's angle, which tilts the disk about the
    # slot's line (P and R on L; seeds 1-20: 0.02 degrees of tilt at the median, from 0.05)
    Step(
        "sb",
        "disk.edge.side_b",
        "click the disk's side edge nearer the slot's right end, high up (above the label), accept its "
        "match: P and R lie on it, and its two ends far apart give its angle",
        along=0.25,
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


def pick_type(st: Step) -> str:
    """What a step's click is picked as: the slot's ends are corners, everything else an edge."""
    return "corner" if ".corner." in st.label or ".slot.end" in st.label else "edge"


PHASE1 = ScriptOperation(
    "insertion",
    0,
    preview=False,  # the local model cannot find the disk's clicked edges again on its own images
    options={
        "tolerance_px": SAMPLE_TOLERANCE_PX,
        "settle_mean_px": MEAN_TOLERANCE_PX,
        "settle_cycles": SETTLE_CYCLES,
        "timeout_s": 40.0,
        # the disk's sides and leading edge are its outline: one camera sees a side's back face edge;
        # its face is known by its sides and its leading edge and label (parallel), and P to S its width
        "extra": {
            "via_mm": VIA_MM,
            "plate_mm": DISK_THICKNESS_MM,
            "outline": ["sb", "ld", "sa"],
            "face": {"parallel": [["sb", "sa"], ["ld", "lb"]], "across": ["P", "S"], "across_mm": DISK_WIDTH_MM},
        },
    },
)


# Phase 2 from the drive's model and the disk's size (a 3.5 inch disk: 90 mm wide, 0.5 mm here): the
# slot is 96 x 6 mm and 60 mm deep. Phase 1 put the disk's face in the plane of the slot's back lip and
# its side over the lip's end; it is centred before it goes in: half the slot's width less half the
# disk's thickness towards the cameras, half the spare width along the slot.
SLOT_DEPTH_MM, SLOT_WIDTH_MM, SLOT_LENGTH_MM = 60.0, 6.0, 96.0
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
