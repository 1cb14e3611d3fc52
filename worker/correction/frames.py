"""Per-frame geometry of posture correction: the body frame, retargeting and GP features.

Camera space (Kinect): metres, x to the sensor's left, y up, z away from the sensor; a
right-handed frame, like the common space (cm, Y up, facing +Z, left on +X). A frame is taken
into its *body frame* by moving its root (HipCenter) to the origin and removing its rotation
about the vertical axis (thesis §5.1, SPEC §0 "per frame"); *retargeting* then gives every bone
its canonical length. Both are vectorised over frames, and work on a single frame of shape
(1, 20, 3) quickly enough for the live path.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from motion import normalise, skeleton
from motion.clip import FloatArray

CM_PER_M = 100.0
_DEGENERATE = 1e-6

PARENT_IDX = np.array([p for p, _ in skeleton.BONES], dtype=np.intp)
CHILD_IDX = np.array([c for _, c in skeleton.BONES], dtype=np.intp)
N_BONES = len(skeleton.BONES)
CANONICAL_LENGTHS = skeleton.BONE_LENGTHS_CM[CHILD_IDX].copy()
"""Canonical length of each bone in ``BONES`` order, shape (19,)."""


def _ancestor_matrix() -> FloatArray:
    """A[j, b] = 1 when bone b lies on the path from the root to joint j, shape (20, 19)."""
    out = np.zeros((skeleton.N_JOINTS, N_BONES))
    bone_of_child = {c: b for b, c in enumerate(CHILD_IDX)}
    for j in range(skeleton.N_JOINTS):
        k = j
        while skeleton.PARENTS[k] >= 0:
            out[j, bone_of_child[k]] = 1.0
            k = skeleton.PARENTS[k]
    return out


ANCESTORS = _ancestor_matrix()


def _neighbours() -> tuple[tuple[int, ...], ...]:
    """Joints joined to each joint by one bone (its parent and children), thesis Fig. 5.3."""
    out: list[tuple[int, ...]] = []
    for j in range(skeleton.N_JOINTS):
        near = [skeleton.PARENTS[j]] if skeleton.PARENTS[j] >= 0 else []
        near += [c for c, p in enumerate(skeleton.PARENTS) if p == j]
        out.append(tuple(near))
    return tuple(out)


NEIGHBOURS = _neighbours()
MAX_FEATURE_JOINTS = 1 + max(len(n) for n in NEIGHBOURS)
N_VIEW = 2
N_FEATURES = 4 * MAX_FEATURE_JOINTS + N_VIEW
"""GP input size: the joint and its neighbours, 3 coordinates and a state each, padded (20),
then the horizontal direction to the sensor in the body frame (2)."""
VIEW_SCALE_CM = 30.0
"""Length of the sensor-direction feature (cm), comparable to the joint coordinates."""
STATE_SCALE_CM = 30.0
"""Feature value of a not-tracked joint (inferred: half), so that the RBF kernel tells apart
an inferred joint from a tracked one at the same place."""

FEATURE_INDEX = np.full((skeleton.N_JOINTS, MAX_FEATURE_JOINTS), skeleton.N_JOINTS, dtype=np.intp)
for _j, _near in enumerate(NEIGHBOURS):
    FEATURE_INDEX[_j, : 1 + len(_near)] = (_j, *_near)
"""Rows of a (21, 3) padded pose that make each joint's features; 20 is the zero row."""

INCIDENT_BONES: tuple[tuple[int, ...], ...] = tuple(
    tuple(b for b, (p, c) in enumerate(skeleton.BONES) if j in (p, c))
    for j in range(skeleton.N_JOINTS)
)
_INCIDENT = np.zeros((skeleton.N_JOINTS, N_BONES), dtype=bool)
for _j, _bones in enumerate(INCIDENT_BONES):
    _INCIDENT[_j, list(_bones)] = True
INCIDENT = _INCIDENT
"""INCIDENT[j, b]: bone b ends at joint j, shape (20, 19)."""


def facing_yaw(positions: FloatArray) -> FloatArray:
    """Facing angle about +Y per frame (0 when facing +Z), shape (n_frames,).

    The hip and shoulder lines summed as they are (``motion.normalise.facing_yaw`` with
    ``width_weighted``): the wider shoulder line, less disturbed by jitter, counts more.
    """
    return normalise.facing_yaw(positions, width_weighted=True)


def rotate_yaw(points: FloatArray, yaw: FloatArray) -> FloatArray:
    """Rotate points of shape (n_frames, n, 3) about +Y by ``yaw[t]`` radians in frame t."""
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x, z = points[..., 0], points[..., 2]
    out = np.array(points, dtype=np.float64, copy=True)
    out[..., 0] = c * x + s * z
    out[..., 2] = -s * x + c * z
    return out


def to_body(positions_cm: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Root-centred, facing-removed poses and the transform that was removed.

    Parameters
    ----------
    positions_cm : ndarray of shape (n_frames, 20, 3)
        Y-up centimetres, all finite.

    Returns
    -------
    body : ndarray of shape (n_frames, 20, 3)
    yaw : ndarray of shape (n_frames,)
    root : ndarray of shape (n_frames, 3)
        ``positions = rotate_yaw(body, yaw) + root``.
    """
    root = positions_cm[:, skeleton.ROOT].copy()
    yaw = facing_yaw(positions_cm)
    body = rotate_yaw(positions_cm - root[:, None, :], -yaw)
    return body, yaw, root


def from_body(body: FloatArray, yaw: FloatArray, root: FloatArray) -> FloatArray:
    """Inverse of :func:`to_body`, shape (n_frames, 20, 3)."""
    return rotate_yaw(body, yaw) + root[:, None, :]


def bone_lengths(positions: FloatArray) -> FloatArray:
    """Lengths of the 19 bones, shape (n_frames, 19)."""
    diff = positions[:, CHILD_IDX] - positions[:, PARENT_IDX]
    return np.asarray(np.sqrt(np.einsum("fbk,fbk->fb", diff, diff)), dtype=np.float64)


def with_lengths(positions: FloatArray, lengths: FloatArray) -> FloatArray:
    """Keep each bone's direction and the root, set the bone lengths (walking from the root).

    A zero-length bone takes its rest direction (the body frame faces +Z).

    Parameters
    ----------
    positions : ndarray of shape (n_frames, 20, 3)
    lengths : ndarray of shape (19,) or (n_frames, 19)

    Returns
    -------
    ndarray of shape (n_frames, 20, 3)
    """
    diff = positions[:, CHILD_IDX] - positions[:, PARENT_IDX]
    norm = np.sqrt(np.einsum("fbk,fbk->fb", diff, diff))[..., None]
    ok = norm > _DEGENERATE
    unit = np.where(ok, diff / np.where(ok, norm, 1.0), skeleton.REST_DIRECTIONS[CHILD_IDX])
    bones = unit * np.broadcast_to(lengths, unit.shape[:2])[..., None]
    return np.asarray(
        positions[:, skeleton.ROOT : skeleton.ROOT + 1]
        + np.einsum("jb,fbk->fjk", ANCESTORS, bones),
        dtype=np.float64,
    )


def retarget(positions: FloatArray) -> FloatArray:
    """Canonical bone lengths (SPEC §0), shape (n_frames, 20, 3)."""
    return with_lengths(positions, CANONICAL_LENGTHS)


def sensor_direction(yaw: FloatArray, root_cm: FloatArray) -> FloatArray:
    """Horizontal unit direction from the root to the sensor in each frame's body frame.

    The sensor sits at the origin of camera space; the body frame faces +Z, so a performer
    facing the sensor squarely gets (0, 1) as (x, z). Shape (n_frames, 2).
    """
    to_sensor = -np.asarray(root_cm, dtype=np.float64).reshape(-1, 1, 3).copy()
    to_sensor[..., 1] = 0.0
    body = rotate_yaw(to_sensor, -np.asarray(yaw, dtype=np.float64).reshape(-1))[:, 0]
    flat = body[:, [0, 2]]
    norm = np.linalg.norm(flat, axis=1, keepdims=True)
    ok = norm > _DEGENERATE
    front = np.array([0.0, 1.0])
    return np.asarray(np.where(ok, flat / np.where(ok, norm, 1.0), front), dtype=np.float64)


def features(
    normalised: FloatArray, tracking: NDArray[np.integer], view: FloatArray | None = None
) -> FloatArray:
    """GP inputs: each joint with its bone neighbours and the view, shape (n_frames, 20, 22).

    Per feature joint: its 3 body-frame coordinates (cm), then its tracking state as
    ``(2 − state) / 2 · STATE_SCALE_CM`` (tracked 0, inferred 15, not tracked 30); absent
    neighbours (padding) are all zero. Last, the direction to the sensor
    (:func:`sensor_direction`, default straight ahead) times ``VIEW_SCALE_CM``: where Kinect
    puts a hidden joint depends on where the sensor looks from, which the body frame removes.

    Parameters
    ----------
    normalised : ndarray of shape (n_frames, 20, 3)
        Body-frame, retargeted poses (cm).
    tracking : ndarray of shape (n_frames, 20)
        Tracking states as the prior reads them (:func:`prior_states`).
    view : ndarray of shape (n_frames, 2), optional
        :func:`sensor_direction` of each frame.
    """
    n = normalised.shape[0]
    state = (2.0 - np.clip(np.asarray(tracking, dtype=np.float64), 0, 2)) / 2.0 * STATE_SCALE_CM
    both = np.concatenate([normalised, state[..., None]], axis=2)
    padded = np.concatenate([both, np.zeros((n, 1, 4))], axis=1)
    joints = padded[:, FEATURE_INDEX].reshape(n, skeleton.N_JOINTS, N_FEATURES - N_VIEW)
    sight = np.broadcast_to([0.0, 1.0], (n, N_VIEW)) if view is None else np.asarray(view)
    sight = np.broadcast_to((sight * VIEW_SCALE_CM)[:, None, :], (n, skeleton.N_JOINTS, N_VIEW))
    return np.asarray(np.concatenate([joints, sight], axis=2))


FILLED_STATE = 1
"""Tracking state the prior reads for a missing joint, whose position is the corrector's own
estimate (filled from the previous output): like an inferred joint's, an estimate."""


def prior_states(tracking: NDArray[np.integer], missing: NDArray[np.bool_]) -> NDArray[np.int8]:
    """The tracking states the GP reads: the sensor's, ``FILLED_STATE`` where missing."""
    return np.asarray(np.where(missing, FILLED_STATE, tracking), dtype=np.int8)


def missing_mask(positions: FloatArray, tracking: NDArray[np.integer] | None) -> NDArray[np.bool_]:
    """Joints with no usable position: not finite, tracking state 0, or exactly (0, 0, 0).

    Parameters
    ----------
    positions : ndarray of shape (n_frames, 20, 3)
    tracking : ndarray of shape (n_frames, 20), optional

    Returns
    -------
    ndarray of shape (n_frames, 20) of bool
    """
    bad = ~np.all(np.isfinite(positions), axis=-1)
    with np.errstate(invalid="ignore"):
        bad |= np.all(positions == 0.0, axis=-1)
    if tracking is not None:
        bad |= np.asarray(tracking) <= 0
    return np.asarray(bad, dtype=np.bool_)
