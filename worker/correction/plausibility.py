"""Checks of a recording that need no ground truth (issue 14, step 4).

Measured the same way on the raw Kinect input and on the corrected output of a real recording:

- ``joint_angle_violations``: share of elbow and knee joint-frames that break a joint limit:
  an interior angle under :data:`MIN_INTERIOR_DEG` (the segments folded through each other), or
  a knee bent backwards (hyperextended) by more than :data:`KNEE_BACK_CM` behind the hip–ankle
  line, in the body frame (facing +z);
- ``floor_penetration``: share of frames whose lowest foot or ankle is more than
  :data:`FLOOR_TOLERANCE_CM` below the floor, the floor being the 5th percentile of the raw
  recording's lowest foot height (camera y; the same floor before and after correction; a
  tilted camera makes this rough);
- ``crossed_legs``: share of frames where the knees and ankles are crossed over the hip line
  (the static cue of :func:`~worker.correction.corrector.legs_swapped`), a sign of a swap.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from motion import skeleton
from motion.clip import FloatArray
from worker.correction.corrector import (
    HINGES,
    KNEE_BACK_CM,
    LEG_PAIRS,
    MIN_INTERIOR_DEG,
    legs_swapped,
)
from worker.correction.frames import to_body

# The joint limits (MIN_INTERIOR_DEG, KNEE_BACK_CM, HINGES) live in the corrector, whose
# ``angles_from_input`` rule keeps the output inside them.
FLOOR_TOLERANCE_CM = 3.0

_I = skeleton.INDEX
_FEET = [_I[n] for n in ("FootLeft", "FootRight", "AnkleLeft", "AnkleRight")]


def joint_angle_violations(positions_cm: FloatArray, present: NDArray[np.bool_]) -> FloatArray:
    """Per frame and hinge, whether a joint limit is broken, shape (n_frames, 4) of bool.

    Parameters
    ----------
    positions_cm : ndarray of shape (n_frames, 20, 3)
    present : ndarray of shape (n_frames, 20) of bool
        Hinges with a missing joint count as not violated.
    """
    body, _, _ = to_body(positions_cm)
    out = np.zeros((positions_cm.shape[0], len(HINGES)), dtype=bool)
    for k, (a, b, c) in enumerate(HINGES):
        u, v = body[:, a] - body[:, b], body[:, c] - body[:, b]
        cos = np.einsum("fk,fk->f", u, v) / np.maximum(
            np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1), 1e-9
        )
        folded = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))) < MIN_INTERIOR_DEG
        bad = folded
        if skeleton.JOINTS[b].startswith("Knee"):
            # Where the hip–ankle line passes at the knee's height; the knee must not be behind it.
            span = body[:, c, 1] - body[:, a, 1]
            t = np.clip(
                (body[:, b, 1] - body[:, a, 1]) / np.where(np.abs(span) > 1e-6, span, 1.0), 0, 1
            )
            line_z = body[:, a, 2] + t * (body[:, c, 2] - body[:, a, 2])
            bad = bad | (body[:, b, 2] - line_z < -KNEE_BACK_CM)
        out[:, k] = bad & present[:, a] & present[:, b] & present[:, c]
    return out


def floor_height(raw_cm: FloatArray, present: NDArray[np.bool_]) -> float | None:
    """The floor (camera y, cm): 5th percentile of the lowest present foot or ankle per frame."""
    heights = np.where(present[:, _FEET], raw_cm[:, _FEET, 1], np.inf).min(axis=1)
    heights = heights[np.isfinite(heights)]
    return float(np.percentile(heights, 5)) if heights.size >= 10 else None


def floor_penetration(
    positions_cm: FloatArray, present: NDArray[np.bool_], floor_cm: float
) -> NDArray[np.bool_]:
    """Frames whose lowest present foot or ankle is below the floor by the tolerance, (n,)."""
    heights = np.where(present[:, _FEET], positions_cm[:, _FEET, 1], np.inf).min(axis=1)
    return np.asarray(heights < floor_cm - FLOOR_TOLERANCE_CM, dtype=np.bool_)


def crossed_legs(
    positions_cm: FloatArray, present: NDArray[np.bool_], margin_cm: float = 4.0
) -> NDArray[np.bool_]:
    """Frames whose knees and ankles are crossed over the hip line, shape (n_frames,)."""
    return np.array(
        [legs_swapped(positions_cm[t], present[t], margin_cm) for t in range(len(present))],
        dtype=np.bool_,
    )


__all__ = [
    "HINGES",
    "KNEE_BACK_CM",
    "LEG_PAIRS",
    "MIN_INTERIOR_DEG",
    "crossed_legs",
    "floor_height",
    "floor_penetration",
    "joint_angle_violations",
]
