"""When more than one feature fits a click: the session offers them ranked, each with its reason, and the
operator takes one (``choose``), by its number or by clicking on it. A pick that snapped keeps its
alternatives too, so a highlight on the wrong edge is put right in one gesture, not an undo and a
second try; a click that fitted several and snapped to none is a choice, not a refusal."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.session.picking import Alternative, Snapped
from app.session.types import AddedFeature, Pending, Reply

# a click this close to an offered edge's line, and this close along it to where it was offered, takes it
# (an offered corner: a click this close to its point)
TAKE_ACROSS_PX, TAKE_ALONG_PX = 2.5, 30.0


@dataclass(frozen=True)
class Choice:
    """The alternatives of the last pick in ``camera`` and what that pick did, to be put back."""

    camera: str
    alternatives: tuple[Alternative, ...]
    name: str
    named: bool
    pending: Pending | None  # a match's choice: the first camera's pick it matches
    added: str | None = None  # the feature the pick made, if it made one


class Choices:
    """A part of ``Session``: the alternatives the last pick offered (``_choice``)."""

    _choice: Choice | None = None

    @property
    def alternatives(self) -> tuple[Alternative, ...]:
        """What the last pick offers instead (the one taken first, when it took one)."""
        return () if self._choice is None else self._choice.alternatives

    @property
    def alternatives_camera(self) -> str | None:
        return None if self._choice is None else self._choice.camera

    def choose(self, number: int) -> Reply:
        """Take alternative ``number`` (as the page numbers them, from 1) of the last pick instead."""
        c = self._choice
        if c is None:
            return Reply(False, "the last pick offers no alternatives: click a feature first")
        offered = ", ".join(str(k) for k in range(1, len(c.alternatives) + 1))
        if not 1 <= number <= len(c.alternatives):
            return Reply(False, f"alternative {number} does not exist: this pick offers {offered}")
        self._choice = None
        if c.added is not None and c.added in self.features:  # what the pick made goes, with its roles
            self._undo = [u for u in self._undo if not (isinstance(u, AddedFeature) and u.name == c.added)]
            self._drop(c.added)
        alt = c.alternatives[number - 1].snapped
        if c.pending is not None:  # a match
            self._pending = c.pending
            got = self._match(alt, chosen=True)
        else:
            self._pending = None
            got = self._after_snap(c.camera, alt, c.name, c.named)
        return got

    def _taken_by_click(self, camera: str, click: np.ndarray) -> int | None:
        """The number of the offered edge a click lands on (one click takes another), if it does."""
        c = self._choice
        if c is None or camera != c.camera:
            return None
        for k, a in enumerate(c.alternatives, 1):
            s = a.snapped
            if s.line is None:  # a corner offered: a click on its point
                if np.linalg.norm(click - s.uv) <= TAKE_ACROSS_PX:
                    return k
                continue
            along = np.array([-s.line[1], s.line[0]]) @ (click - s.uv)
            if abs(s.line[:2] @ click + s.line[2]) <= TAKE_ACROSS_PX and abs(along) <= TAKE_ALONG_PX:
                return k
        return None

    def _offer(
        self,
        reply: Reply,
        camera: str,
        alternatives: list[Alternative],
        name: str,
        named: bool,
        pending: Pending | None,
        snapped: Snapped | None,
    ) -> Reply:
        """``reply`` with the alternatives the click had, kept for ``choose``: the snap taken first."""
        if snapped is not None:
            rest = [a for a in alternatives if not _same(snapped, a.snapped)]
            if not rest:
                self._choice = None
                return reply
            alternatives = [Alternative(snapped, "the one highlighted: " + _first_reason(alternatives, snapped)), *rest]
        added = reply.feature.name if reply.feature is not None else None
        self._choice = Choice(camera, tuple(alternatives), name, named, pending, added)
        listed = "; ".join(f"{k}: {a.reason}" for k, a in enumerate(alternatives, 1))
        if snapped is None:
            what = alternatives[0].snapped.type
            return Reply(
                False,
                f"{name}: {reply.text}; but {len(alternatives)} {what}{'s' if len(alternatives) > 1 else ''} there "
                f"stand alone when tracked on their own, choose one ({listed})",
                alternatives=tuple(alternatives),
            )
        return Reply(
            reply.ok,
            f"{reply.text}; or instead {listed}",
            reply.feature,
            reply.snapped,
            reply.proposal,
            alternatives=tuple(alternatives),
        )


def _same(a: Snapped, b: Snapped) -> bool:
    """Whether two snaps are one feature: an edge's line through the other's point, or one point."""
    if a.line is not None:
        return bool(abs(a.line[:2] @ b.uv + a.line[2]) < 1.5)
    return bool(np.linalg.norm(a.uv - b.uv) < 1.5)


def _first_reason(alternatives: list[Alternative], s: Snapped) -> str:
    same = [a for a in alternatives if _same(s, a.snapped)]
    return same[0].reason if same else s.describe()
