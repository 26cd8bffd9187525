"""What stands in for a marker that is hidden for a while: the rigid scene, the hand, or its last place.

A scene target hidden (the hand passing in front, or resting there at the goal) is carried by the
scene's other targets (their affine motion, the rigid scene's down-link); a hand target hidden is
predicted from the hand's motion since it was seen (encoders through the believed kinematics). Either
is searched for on the whole image again every cycle. A prediction never counts towards convergence.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, MutableMapping

import numpy as np

from servo.operation import TargetPoint
from servo.site import TWIST_FRAME, Site
from servo.tasks import Rig
from tracking.network import RigidGroup, Value
from tracking.targets import Target, TargetDetection, TargetDetector

# A hidden scene target carried by the others' affine motion counts as measured while they agree
# with one affine map to this (their tracking noise is a few hundredths of a pixel).
MAX_GROUP_RESIDUAL_PX = 0.3

Key = tuple[str, str]  # (feature, camera)


def point(uv: np.ndarray) -> Value:
    return Value("point", np.array([*uv, 1.0]))


class Occlusion:
    """The hidden markers of one operation, by (feature, camera), and the trackers it starts again.

    ``trackers`` is the measurement's own table: a marker found again on the whole image is tracked
    from there. ``whole`` gives a camera's whole image of this cycle (drawn again if only regions were).
    """

    def __init__(
        self, site: Site, trackers: MutableMapping[Key, object], whole: Callable[[str, np.ndarray], np.ndarray]
    ) -> None:
        self.site = site
        self.trackers = trackers
        self.whole = whole
        self.detector = TargetDetector()
        self.max_hidden_s = 3.0
        # A hand target predicted from the encoders is off by the believed model's error on the
        # motion since it was seen (a few percent of it); cycles on it never count. A plate marker
        # turned edge-on for 1.1 s on its way in (bench seed 31) outlasted the earlier 1 s.
        self.max_hidden_hand_s = 2.0
        self.last: dict[Key, np.ndarray] = {}  # where each target was seen last
        self.hidden: dict[Key, float] = {}  # when each hidden one was first missed
        self._group_ref: dict[Key, dict[str, np.ndarray]] = {}
        # each hand point's place on the hand (twist frame), the encoders then and its images then
        self.on_hand: dict[str, tuple[np.ndarray, dict[str, float], tuple[np.ndarray, np.ndarray] | None]] = {}
        # this cycle's whole-image target search per camera, with the image it was made on
        self._found: dict[str, tuple[np.ndarray, list[TargetDetection]]] = {}
        self.predicted = False  # this cycle used a prediction

    def clear(self) -> None:
        self.last.clear()
        self.hidden.clear()
        self._group_ref.clear()
        self.on_hand.clear()

    def new_cycle(self) -> None:
        self._found.clear()
        self.predicted = False

    def seen(self, key: Key, centre: np.ndarray) -> None:
        self.hidden.pop(key, None)
        self._group_ref.pop(key, None)
        self.last[key] = centre

    def redetect(self, key: Key, f: TargetPoint, image: np.ndarray) -> np.ndarray | None:
        """Search the whole image for a hidden target; on success it is tracked again from there.

        The search is made once per camera and cycle, whichever targets it is for: it is the dearest
        thing a cycle does (two detector passes over the whole frame, 15-20 ms), and the first cycle,
        or the hand passing in front of a group, asks it for several targets at once.
        """
        cam = key[1]
        image = self.whole(cam, image)
        if cam not in self._found or self._found[cam][0] is not image:
            self._found[cam] = (image, self.detector.detect(image))
        found = [d for d in self._found[cam][1] if d.target_id == f.target_id]
        if not found:
            return None
        t = Target(self.detector)
        t.start(found[0])
        self.trackers[key] = t
        self.hidden.pop(key, None)
        return t.state.centre

    def hidden_too_long(self, key: Key, limit_s: float) -> bool:
        """Whether a feature unseen since a first miss (remembered now if this is it) is past ``limit_s``."""
        return self.site.time - self.hidden.setdefault(key, self.site.time) > limit_s

    def scene(
        self,
        f: TargetPoint,
        cam: str,
        image: np.ndarray,
        rig: Rig,
        hand: set[str],
        seen: Mapping[str, Value],
        before: Mapping[Key, np.ndarray],
    ) -> Value | None:
        """A scene target hidden: found again, carried by the scene's other targets, or held.

        Three or more of the others seen now, and where they were when it was last seen, give the
        affine map that carries it along, a measurement as good as theirs when they agree to
        ``MAX_GROUP_RESIDUAL_PX``. Without them a fixed rig's last image position stands in for up to
        ``max_hidden_s``, as a prediction. A manipulator's feature has none of this, nor does a scene
        feature seen by cameras the hand carries without its group (there the scene moves).
        """
        key = (f.name, cam)
        if f.name in hand or key not in self.last:
            return None
        # where the others were when this one was last seen: remembered at its first miss
        ref = self._group_ref.setdefault(
            key, {n: before[(n, cam)] for n in seen if (n, cam) in before and n != f.name and n not in hand}
        )
        again = self.redetect(key, f, image)
        if again is not None:
            self.last[key] = again
            self._group_ref.pop(key, None)
            return point(again)
        self.hidden.setdefault(key, self.site.time)
        now = {n: seen[n].uv for n in ref if n in seen and seen[n].kind == "point" and seen[n].uv is not None}
        if len(now) >= 3:
            group = RigidGroup({**{n: ref[n] for n in now}, f.name: self.last[key]})
            out, why = group.predict(now)
            if not why and group.residual_px <= MAX_GROUP_RESIDUAL_PX:
                return point(out[f.name])
        if rig.on_hand or self.hidden_too_long(key, self.max_hidden_s):
            return None
        self.predicted = True
        return point(self.last[key])

    def hand(
        self, f: TargetPoint, cam: str, image: np.ndarray, enc: dict[str, float], rig: Rig, hand: set[str]
    ) -> Value | None:
        """A hand target hidden for a moment (it passes behind a scene target): the hand predicts it.

        Its place on the hand was estimated while it was seen; how far the hand has moved since
        comes from the encoders through the believed kinematics and cameras. Only the motion since
        then is predicted, so the model's errors enter in proportion to that motion, for at most
        ``max_hidden_hand_s``. Every cycle on it counts as predicted, found again or not.
        """
        key = (f.name, cam)
        if f.name not in hand or f.name not in self.on_hand or self.hidden_too_long(key, self.max_hidden_hand_s):
            return None
        self.predicted = True
        again = self.redetect(key, f, image)
        if again is not None:
            return point(again)
        local, enc_then, seen = self.on_hand[f.name]
        kin = self.site.believed.kinematics
        i = rig.names.index(cam)
        then = self.site.believed.camera(cam, enc_then)
        p_then, R_then = kin.frame_pose(kin.q(enc_then), TWIST_FRAME)
        p_now, R_now = kin.frame_pose(kin.q(enc), TWIST_FRAME)
        moved = rig.cams[i].project((p_now + R_now @ local)[None])[0] - then.project((p_then + R_then @ local)[None])[0]
        return point(seen[i] + moved)
