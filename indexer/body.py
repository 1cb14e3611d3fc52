"""Partial-body search: which joints a query is matched on (``body=``, ``--body``).

A body part is a weight in [0, 1] per joint of the common skeleton (:mod:`motion.skeleton`) and
one for the root's velocity. The features of a clip are its joints' positions *relative to the
root* (HipCenter, at the origin of every frame) and the root's velocity
(:class:`indexer.features.FrameFeatures`); a part keeps the coordinates of its joints (and their
velocities when the features hold them) and leaves the others out of the step cost, so the
stored PCA sequences serve every part with no re-indexing (:mod:`indexer.weighted_steps`).

Named parts:

============  ===================================================================  ===========
name          joints                                                               root vel.
============  ===================================================================  ===========
whole         all 20                                                               yes
upper         Spine, ShoulderCenter, Head, and Shoulder, Elbow, Wrist, Hand of     no
              both sides
lower         Hip, Knee, Ankle, Foot of both sides                                 yes
arms          Elbow, Wrist, Hand of both sides                                     no
legs          Hip, Knee, Ankle, Foot of both sides                                 yes
left-arm      ElbowLeft, WristLeft, HandLeft                                       no
right-arm     ElbowRight, WristRight, HandRight                                    no
left-leg      HipLeft, KneeLeft, AnkleLeft, FootLeft                               no
right-leg     HipRight, KneeRight, AnkleRight, FootRight                           no
============  ===================================================================  ===========

An arm is its elbow, wrist and hand: the Kinect's shoulder joints sit on the torso and move with
its lean and twist (on MSR Action3D's arm actions, cross-subject, the mean AP of a01–a12 was
0.499 without them and 0.490 with them, 0.456 for the whole body); ``upper`` keeps them.
The named arm parts also compare each arm joint relative to its own shoulder, position and
velocity (:attr:`Body.shoulder_relative`, :data:`ARM_SHOULDER_RELATIVE`): what the arm does
about the shoulder it hangs from is the gesture, while the root-relative coordinates alone also
carry the torso's lean and the subject's build. Issue 13's centred stance and joint velocities
lifted the whole body on those actions (0.456 → 0.483) and not the arms (0.499 → 0.498): the
stance is the legs', and the arms' velocities were already root-relative; the shoulder terms
took the arms to 0.526. They are linear in the features, so the stored codes still serve.
The root's velocity is how the whole body travels: it belongs to the legs (walking, running,
jumping), not to an arm gesture, which should match whatever the legs do. One leg alone does
not own it either. The root itself (HipCenter) is at the origin in every frame and carries no
position.

Explicit weights: ``"HandRight=1,ElbowRight=0.5"`` (or a mapping), joint names as in
:data:`motion.skeleton.JOINTS` plus ``root_velocity``; joints not named weigh 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from indexer.features import FrameFeatures
from motion import skeleton
from motion.errors import MotionError

FloatArray = NDArray[np.float64]
ROOT_VELOCITY = "root_velocity"
"""The key of the root velocity's weight among explicit joint weights."""


class BodyError(MotionError):
    """A ``body`` that names no body part or gives weights that have no meaning (HTTP 422)."""


class UnknownBodyPartError(BodyError):
    """A body name that is neither a named part nor ``Joint=weight`` pairs."""


class UnknownJointError(BodyError):
    """Explicit weights naming a joint the common skeleton does not have."""


class BodyWeightError(BodyError):
    """A joint weight that is not a number in [0, 1]."""


class EmptyBodyError(BodyError):
    """Weights that are all zero: nothing left to match."""


class BodyMethodError(BodyError):
    """A body part with a method that compares whole-body codes only (STPM, bag of codes)."""


def _joints(*names: str) -> frozenset[int]:
    return frozenset(skeleton.INDEX[n] for n in names)


_ARM = ("Elbow", "Wrist", "Hand")
_LEG = ("Hip", "Knee", "Ankle", "Foot")
_LEFT_ARM = _joints(*(j + "Left" for j in _ARM))
_RIGHT_ARM = _joints(*(j + "Right" for j in _ARM))
_LEFT_LEG = _joints(*(j + "Left" for j in _LEG))
_RIGHT_LEG = _joints(*(j + "Right" for j in _LEG))
_TORSO = _joints("Spine", "ShoulderCenter", "Head", "ShoulderLeft", "ShoulderRight")

_ARM_SHOULDER: dict[int, int] = {
    skeleton.INDEX[j + side]: skeleton.INDEX["Shoulder" + side]
    for side in ("Left", "Right")
    for j in _ARM
}
"""Each arm joint and the shoulder it is measured from (:attr:`Body.shoulder_relative`)."""
ARM_SHOULDER_RELATIVE = 4.0
"""The shoulder-relative weight of the named arm parts (``arms``, ``left-arm``, ``right-arm``):
four times the root-relative. Chosen on MSR Action3D's arm actions, cross-subject, the queries
of subjects 1–5 (mean AP of a01–a12: 0.479 without, 0.500 / 0.504 / 0.505 / 0.504 / 0.502 at
1 / 2 / 4 / 8 / 100; the whole body 0.464); the queries of subjects 6–10, not used to choose,
0.518 → 0.550 (whole 0.503)."""
_SHOULDER_RELATIVE_PARTS = frozenset({"arms", "left-arm", "right-arm"})

PARTS: dict[str, tuple[frozenset[int], bool]] = {
    "whole": (frozenset(range(skeleton.N_JOINTS)), True),
    "upper": (_TORSO | _LEFT_ARM | _RIGHT_ARM, False),
    "lower": (_LEFT_LEG | _RIGHT_LEG, True),
    "arms": (_LEFT_ARM | _RIGHT_ARM, False),
    "legs": (_LEFT_LEG | _RIGHT_LEG, True),
    "left-arm": (_LEFT_ARM, False),
    "right-arm": (_RIGHT_ARM, False),
    "left-leg": (_LEFT_LEG, False),
    "right-leg": (_RIGHT_LEG, False),
}
"""Each named part: its joints (indices into :data:`motion.skeleton.JOINTS`) and whether the
root velocity counts."""
BODY_NAMES: tuple[str, ...] = tuple(PARTS)
DEFAULT_BODY = "whole"


@dataclass(frozen=True)
class Body:
    """Weights of the joints (and of the root velocity) a query is matched on.

    Attributes
    ----------
    name : str
        The part's name, or its explicit weights written canonically (``Joint=w,…``).
    joints : tuple of float
        One weight per joint of :data:`motion.skeleton.JOINTS`, in [0, 1].
    root_velocity : float
        The weight of the root's velocity, in [0, 1].
    shoulder_relative : float
        The arm joints (elbow, wrist, hand) are also compared relative to their side's
        shoulder, position and velocity, with this many times their joint weight (0: not).
        What an arm does about its shoulder is the gesture; where the shoulder is (the torso's
        lean and twist, the subject's build) is not (:meth:`relative_rows`).
    """

    name: str
    joints: tuple[float, ...]
    root_velocity: float
    shoulder_relative: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.shoulder_relative) and self.shoulder_relative >= 0.0):
            raise BodyWeightError(f"shoulder_relative {self.shoulder_relative!r}: at least 0")

    @property
    def is_whole(self) -> bool:
        """Every weight 1: the ordinary whole-body ranking (bit for bit)."""
        return (
            self.root_velocity == 1.0
            and self.shoulder_relative == 0.0
            and all(w == 1.0 for w in self.joints)
        )

    def feature_weights(self, features: FrameFeatures) -> FloatArray:
        """One weight per feature of ``features`` (a joint's coordinates share its weight)."""
        per_coordinate = np.repeat(np.asarray(self.joints, dtype=np.float64), 3)
        parts = [per_coordinate]
        if features.root_velocity:
            parts.append(np.full(3, self.root_velocity))
        if features.joint_velocity_s > 0:
            parts.append(per_coordinate)
        return np.concatenate(parts)

    def relative_rows(self, features: FrameFeatures) -> FloatArray | None:
        """The shoulder-relative terms of the step cost as rows over the features, or None.

        Each row r adds (r · (x − y))² to the squared distance between feature vectors x and
        y: ``√(w_j s)`` times joint j's coordinate minus its shoulder's, for each axis, each arm
        joint j of weight w_j > 0 and s = :attr:`shoulder_relative`, on the positions and (when
        the features hold them) on the joint velocities.

        Returns
        -------
        ndarray of shape (n_rows, features.n_features), or None without such terms
        """
        if self.shoulder_relative <= 0.0:
            return None
        offsets = [0]
        if features.joint_velocity_s > 0:
            offsets.append(60 + (3 if features.root_velocity else 0))
        rows = []
        for joint, shoulder in _ARM_SHOULDER.items():
            gain = math.sqrt(self.joints[joint] * self.shoulder_relative)
            if gain == 0.0:
                continue
            for offset in offsets:
                for axis in range(3):
                    row = np.zeros(features.n_features)
                    row[offset + 3 * joint + axis] = gain
                    row[offset + 3 * shoulder + axis] = -gain
                    rows.append(row)
        return np.array(rows) if rows else None

    def as_dict(self) -> dict[str, Any]:
        """What a response says of the part: its name and the joints it counts."""
        weights = {
            skeleton.JOINTS[j]: w for j, w in enumerate(self.joints) if w > 0 and j != skeleton.ROOT
        }
        if self.root_velocity > 0:
            weights[ROOT_VELOCITY] = self.root_velocity
        return {"name": self.name, "weights": weights}


def _named(name: str) -> Body:
    joints, velocity = PARTS[name]
    return Body(
        name=name,
        joints=tuple(1.0 if j in joints else 0.0 for j in range(skeleton.N_JOINTS)),
        root_velocity=1.0 if velocity else 0.0,
        shoulder_relative=ARM_SHOULDER_RELATIVE if name in _SHOULDER_RELATIVE_PARTS else 0.0,
    )


WHOLE = _named("whole")


def _weight(joint: str, value: Any) -> float:
    try:
        w = float(value)
    except (TypeError, ValueError):
        raise BodyWeightError(f"weight of {joint} {value!r}: a number in [0, 1]") from None
    if isinstance(value, bool) or not math.isfinite(w) or not 0.0 <= w <= 1.0:
        raise BodyWeightError(f"weight of {joint} {value!r}: a number in [0, 1]")
    return w


def _pairs(text: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in text.split(","):
        joint, sep, value = item.partition("=")
        if not sep or not joint.strip():
            raise UnknownBodyPartError(
                f"body {text!r}: use one of {', '.join(BODY_NAMES)}, or Joint=weight pairs "
                "separated by commas (e.g. HandRight=1,ElbowRight=0.5)"
            )
        out[joint.strip()] = value.strip()
    return out


def parse_body(spec: str | Mapping[str, Any] | Body | None) -> Body:
    """The body part a ``body`` parameter names.

    Parameters
    ----------
    spec : str, mapping, Body or None
        A part's name (:data:`BODY_NAMES`), ``"Joint=w,Joint=w"``, a mapping of joint names
        (and ``root_velocity``) to weights, or None for the whole body.

    Raises
    ------
    UnknownBodyPartError, UnknownJointError, BodyWeightError, EmptyBodyError
    """
    if spec is None:
        return WHOLE
    if isinstance(spec, Body):
        return spec
    if isinstance(spec, str):
        name = spec.strip().lower()
        if name in PARTS:
            return _named(name)
        if "=" not in spec:
            raise UnknownBodyPartError(
                f"unknown body part {spec!r}; known: {', '.join(BODY_NAMES)}, or Joint=weight "
                "pairs (e.g. HandRight=1,ElbowRight=0.5)"
            )
        weights: Mapping[str, Any] = _pairs(spec)
    elif isinstance(spec, Mapping):
        weights = spec
    else:
        raise UnknownBodyPartError(f"body {spec!r}: a part's name or joint weights")
    if not weights:
        raise EmptyBodyError("body: no joint weights given")
    joints = [0.0] * skeleton.N_JOINTS
    velocity = 0.0
    for joint, value in weights.items():
        if joint == ROOT_VELOCITY:
            velocity = _weight(joint, value)
        elif joint in skeleton.INDEX:
            joints[skeleton.INDEX[joint]] = _weight(joint, value)
        else:
            raise UnknownJointError(
                f"unknown joint {joint!r} in body; joints: {', '.join(skeleton.JOINTS)}, "
                f"and {ROOT_VELOCITY}"
            )
    # The root sits at the origin of every frame: its position carries nothing to match.
    if velocity == 0.0 and all(w == 0.0 for j, w in enumerate(joints) if j != skeleton.ROOT):
        raise EmptyBodyError("body: every weight is 0, nothing is left to match")
    name = ",".join(f"{skeleton.JOINTS[j]}={w:g}" for j, w in enumerate(joints) if w > 0) + (
        f",{ROOT_VELOCITY}={velocity:g}" if velocity > 0 else ""
    )
    body = Body(name=name.strip(","), joints=tuple(joints), root_velocity=velocity)
    return WHOLE if body.is_whole else body
