"""The common skeleton: the 20 joints of Kinect v1, in SDK order, and its canonical proportions.

Coordinates of the common space: centimetres, Y up, the body facing +Z, its left side on +X
(a right-handed frame, the usual BVH convention).
"""

from __future__ import annotations

import numpy as np

from motion.clip import FloatArray

JOINTS: tuple[str, ...] = (
    "HipCenter", "Spine", "ShoulderCenter", "Head",
    "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft",
    "ShoulderRight", "ElbowRight", "WristRight", "HandRight",
    "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft",
    "HipRight", "KneeRight", "AnkleRight", "FootRight",
)  # fmt: skip
N_JOINTS = len(JOINTS)
INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINTS)}

_PARENT_NAMES: dict[str, str | None] = {
    "HipCenter": None, "Spine": "HipCenter", "ShoulderCenter": "Spine", "Head": "ShoulderCenter",
    "ShoulderLeft": "ShoulderCenter", "ElbowLeft": "ShoulderLeft", "WristLeft": "ElbowLeft",
    "HandLeft": "WristLeft",
    "ShoulderRight": "ShoulderCenter", "ElbowRight": "ShoulderRight", "WristRight": "ElbowRight",
    "HandRight": "WristRight",
    "HipLeft": "HipCenter", "KneeLeft": "HipLeft", "AnkleLeft": "KneeLeft", "FootLeft": "AnkleLeft",
    "HipRight": "HipCenter", "KneeRight": "HipRight", "AnkleRight": "KneeRight",
    "FootRight": "AnkleRight",
}  # fmt: skip

PARENTS: tuple[int, ...] = tuple(
    -1 if (p := _PARENT_NAMES[name]) is None else INDEX[p] for name in JOINTS
)
ROOT = INDEX["HipCenter"]
BONES: tuple[tuple[int, int], ...] = tuple((p, c) for c, p in enumerate(PARENTS) if p >= 0)
"""(parent, child) index pairs, 19 bones."""

LEFT = tuple(i for i, n in enumerate(JOINTS) if n.endswith("Left"))
RIGHT = tuple(i for i, n in enumerate(JOINTS) if n.endswith("Right"))

# Canonical adult proportions (cm) and rest directions (T-pose, facing +Z, left on +X). The
# directions also stand in for a bone whose source length is zero (see ``normalise``).
_CANONICAL: dict[str, tuple[float, tuple[float, float, float]]] = {
    "Spine": (10.0, (0.0, 1.0, 0.0)),
    "ShoulderCenter": (40.0, (0.0, 1.0, 0.0)),
    "Head": (20.0, (0.0, 1.0, 0.0)),
    "ShoulderLeft": (18.0, (1.0, 0.0, 0.0)),
    "ElbowLeft": (28.0, (1.0, 0.0, 0.0)),
    "WristLeft": (25.0, (1.0, 0.0, 0.0)),
    "HandLeft": (8.0, (1.0, 0.0, 0.0)),
    "ShoulderRight": (18.0, (-1.0, 0.0, 0.0)),
    "ElbowRight": (28.0, (-1.0, 0.0, 0.0)),
    "WristRight": (25.0, (-1.0, 0.0, 0.0)),
    "HandRight": (8.0, (-1.0, 0.0, 0.0)),
    "HipLeft": (10.0, (0.8, -0.6, 0.0)),
    "KneeLeft": (42.0, (0.0, -1.0, 0.0)),
    "AnkleLeft": (40.0, (0.0, -1.0, 0.0)),
    "FootLeft": (12.0, (0.0, -0.5, 0.866)),
    "HipRight": (10.0, (-0.8, -0.6, 0.0)),
    "KneeRight": (42.0, (0.0, -1.0, 0.0)),
    "AnkleRight": (40.0, (0.0, -1.0, 0.0)),
    "FootRight": (12.0, (0.0, -0.5, 0.866)),
}

BONE_LENGTHS_CM: FloatArray = np.array(
    [0.0 if PARENTS[i] < 0 else _CANONICAL[name][0] for i, name in enumerate(JOINTS)]
)
"""Length of the bone ending at each joint (0 for the root), shape (20,)."""

REST_DIRECTIONS: FloatArray = np.array(
    [(0.0, 0.0, 0.0) if PARENTS[i] < 0 else _CANONICAL[name][1] for i, name in enumerate(JOINTS)]
)
REST_DIRECTIONS /= np.maximum(np.linalg.norm(REST_DIRECTIONS, axis=1, keepdims=True), 1e-12)

UP = np.array([0.0, 1.0, 0.0])
FORWARD = np.array([0.0, 0.0, 1.0])
LEFTWARD = np.array([1.0, 0.0, 0.0])


def hierarchy_order() -> tuple[int, ...]:
    """Joint indices with every parent before its children (SDK order already is)."""
    return tuple(range(N_JOINTS))


def rest_pose() -> FloatArray:
    """The canonical T-pose, root at the origin, shape (20, 3)."""
    pose = np.zeros((N_JOINTS, 3))
    for j in hierarchy_order():
        p = PARENTS[j]
        if p >= 0:
            pose[j] = pose[p] + REST_DIRECTIONS[j] * BONE_LENGTHS_CM[j]
    return pose


def bone_lengths(positions: FloatArray) -> FloatArray:
    """Lengths of the 19 bones per frame.

    Parameters
    ----------
    positions : ndarray of shape (..., 20, 3)

    Returns
    -------
    ndarray of shape (..., 19), in ``BONES`` order
    """
    parents = np.array([p for p, _ in BONES])
    children = np.array([c for _, c in BONES])
    diff = positions[..., children, :] - positions[..., parents, :]
    return np.asarray(np.linalg.norm(diff, axis=-1), dtype=np.float64)
