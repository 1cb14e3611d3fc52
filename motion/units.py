"""Find the up axis, the length unit and the handedness of a motion on the common skeleton."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motion import skeleton
from motion.clip import FloatArray
from motion.errors import NormalisationError

CM_PER_UNIT: dict[str, float] = {
    "mm": 0.1,
    "cm": 1.0,
    "in": 2.54,
    "cmu": 2.54 / 0.45,  # CMU ASF "length 0.45": one unit is 1/0.45 inch
    "m": 100.0,
}
_UNIT_ALIASES = {
    "millimeters": "mm",
    "millimetres": "mm",
    "centimeters": "cm",
    "centimetres": "cm",
    "meters": "m",
    "metres": "m",
    "inch": "in",
    "inches": "in",
}

# Head → ShoulderCenter → Spine → HipCenter → Hip → Knee → Ankle, per side.
_HEIGHT_CHAINS = tuple(
    tuple(
        skeleton.INDEX[n]
        for n in (
            "Head",
            "ShoulderCenter",
            "Spine",
            "HipCenter",
            f"Hip{side}",
            f"Knee{side}",
            f"Ankle{side}",
        )
    )
    for side in ("Left", "Right")
)


def unit_name(units: str) -> str:
    key = units.strip().lower()
    key = _UNIT_ALIASES.get(key, key)
    if key not in CM_PER_UNIT:
        raise NormalisationError(f"unknown unit {units!r} (known: {', '.join(CM_PER_UNIT)})")
    return key


def _chain_length(positions: FloatArray) -> float:
    """Median over frames of the head-to-ankle chain length, averaged over both sides."""
    lengths = []
    for chain in _HEIGHT_CHAINS:
        seg = positions[:, chain[1:]] - positions[:, chain[:-1]]
        lengths.append(np.linalg.norm(seg, axis=-1).sum(axis=-1))
    per_frame = np.mean(lengths, axis=0)
    per_frame = per_frame[np.isfinite(per_frame) & (per_frame > 0)]
    if per_frame.size == 0:
        raise NormalisationError("no frame with a measurable body (all joints missing or equal)")
    return float(np.median(per_frame))


CANONICAL_CHAIN_CM = _chain_length(skeleton.rest_pose()[None])


def detect_units(positions: FloatArray) -> str:
    """The unit that makes the body's head-to-ankle chain closest to the canonical one.

    Parameters
    ----------
    positions : ndarray of shape (n_frames, 20, 3)
    """
    chain = _chain_length(positions)
    return min(CM_PER_UNIT, key=lambda u: abs(np.log(chain * CM_PER_UNIT[u] / CANONICAL_CHAIN_CM)))


def _rotation_taking(axis: int, sign: float) -> FloatArray:
    """A proper rotation that maps the signed source axis onto +Y."""
    if axis == 1:
        return np.eye(3) if sign > 0 else np.diag([1.0, -1.0, -1.0])
    if axis == 2:  # +Z up → rotate -90° about X; -Z up → +90°
        return np.array([[1.0, 0, 0], [0, 0, sign], [0, -sign, 0]])
    # +X up → rotate +90° about Z; -X up → -90°
    return np.array([[0, -sign, 0], [sign, 0, 0], [0, 0, 1.0]])


@dataclass(frozen=True)
class UpAxis:
    """The source's up axis as an index and sign, and the rotation taking it to +Y."""

    axis: int
    sign: float

    @property
    def label(self) -> str:
        return ("+" if self.sign > 0 else "-") + "XYZ"[self.axis]

    @property
    def rotation(self) -> FloatArray:
        return _rotation_taking(self.axis, self.sign)


def detect_up_axis(positions: FloatArray) -> UpAxis:
    """The axis along which the body (ankles → hips → head) points, over all frames.

    Parameters
    ----------
    positions : ndarray of shape (n_frames, 20, 3)
    """
    i = skeleton.INDEX
    ankles = positions[:, [i["AnkleLeft"], i["AnkleRight"]]].mean(axis=1)
    up = positions[:, i["Head"]] - ankles
    up = up[np.all(np.isfinite(up), axis=1)]
    if up.size == 0:
        raise NormalisationError("no frame with both head and ankles to find the up axis")
    mean = up.mean(axis=0)
    axis = int(np.argmax(np.abs(mean)))
    return UpAxis(axis=axis, sign=float(np.sign(mean[axis]) or 1.0))
