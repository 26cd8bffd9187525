"""The operator session's types: what a pick, a construction or a check gives back, and the session's
own records (features, the pick awaiting its match, the undo steps)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from app.session.picking import Alternative, Snapped
from app.session.proposals import Proposal
from tracking.network import Value
from tracking.window import held

if TYPE_CHECKING:
    from sim.link.ground import RemoteImage

PickType = Literal["target", "corner", "edge", "pattern", "fixed"]
ConstructionKind = Literal[
    "line-through", "intersection", "vanishing-point", "towards", "midpoint", "parallel-line", "stand-off"
]
FeatureKind = Literal["point", "line"]
CheckLevel = Literal["refuse", "warn", "ok"]
Awaiting = Literal["pick", "match", "checks", "idle"]


@dataclass(frozen=True)
class FrameSet:
    """The images of one instant (a delayed frame of the remote), with the encoders they were taken at."""

    index: int
    time: float
    images: Mapping[str, np.ndarray]
    joints: Mapping[str, float]

    def __post_init__(self) -> None:
        # held: nothing changes them while the picks are made, and their grey levels are converted once
        object.__setattr__(self, "images", {c: held(i) for c, i in self.images.items()})

    @classmethod
    def came_down(cls, pair: Sequence[RemoteImage] | None, rig: tuple[str, str]) -> FrameSet | None:
        """The images of one instant as the link delivered them (``GroundLink.pair``), decoded; None
        until both cameras' images of one frame are there."""
        if pair is None:
            return None
        first = pair[0]
        images = {c: i.decode() for c, i in zip(rig, pair, strict=True)}
        for image in images.values():
            image.flags.writeable = False  # decoded for this set alone: held as it is, not copied again
        return cls(first.frame, first.sim_time_s, images, first.joints or {})


@dataclass
class Feature:
    """A feature of the operation being built: picked in both images, from the model, or constructed."""

    name: str
    type: PickType | ConstructionKind
    kind: FeatureKind
    values: dict[str, Value]  # its image value in each camera of the rig
    picks: dict[str, Snapped] = field(default_factory=dict)  # basic features: the snap in each camera
    of: tuple[str, ...] = ()  # constructions: what it is built on
    label: str | None = None  # the model feature it is, when known
    body: str | None = None
    note: str = ""  # what the pick or construction said besides yes
    point3d: np.ndarray | None = None  # triangulated with the believed calibration (points)
    height_mm: float | None = None  # a stand-off's height up its line


@dataclass(frozen=True)
class Prompt:
    """What the session asks for next, for a person (``text``) and for a machine (the rest)."""

    text: str
    role: str | None = None
    kind: FeatureKind | None = None
    camera: str | None = None
    types: tuple[str, ...] = ()
    awaiting: Awaiting = "pick"  # pick (a first camera), match (the other camera), checks (all filled), idle


@dataclass(frozen=True)
class Reply:
    """The answer to a pick, a construction or a dispatch: ``ok`` says whether it was taken, ``text``
    says what it became or why not; a caller acts on ``ok`` and the fields, never on the text."""

    ok: bool
    text: str
    feature: Feature | None = None
    snapped: Snapped | None = None
    proposal: Proposal | None = None
    # the features that fit the click instead, ranked (``Session.choose`` takes one); with ``ok`` False
    # and these, the click fitted several and the operator chooses
    alternatives: tuple[Alternative, ...] = ()


@dataclass(frozen=True)
class Check:
    level: CheckLevel
    text: str


@dataclass(frozen=True)
class Offer:
    kind: str
    available: bool
    why: str
    summary: str


@dataclass
class Pending:
    """A pick in its first camera, awaiting its match in the other."""

    name: str
    first: Snapped
    proposal: Proposal
    named: bool  # the operator (or script) named it: it fills only the slot of that name


@dataclass(frozen=True)
class AddedFeature:
    """Undo: the feature ``name`` was picked or constructed."""

    name: str


@dataclass(frozen=True)
class AssignedRole:
    """Undo: the role was given to a feature; ``before`` is what held it ("" for none)."""

    role: str
    before: str


UndoStep = AddedFeature | AssignedRole
