"""Turn joint positions on the common skeleton into a BVH clip (for Kinect, TRC or corrected data).

The hierarchy is the common skeleton's own, with canonical offsets (T-pose, facing +Z). Each
joint's rotation is the smallest one, in its parent's frame, that turns its rest bone onto the
observed bone; a joint with several children (HipCenter, ShoulderCenter) takes the rotation
that best aligns all of them (scipy's ``align_vectors``). Bone twist is not observable from
positions and is left at zero. With ``exact=True`` (the default) the children of a branching joint
also carry position channels (legal BVH, as in the Bandai-Namco files), so the clip reproduces the
positions exactly; with ``exact=False`` every non-root joint has 3 rotation channels and the
siblings of a branch keep their canonical angles to each other.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from motion import skeleton
from motion.clip import BvhClip, BvhJoint, FloatArray

ROTATION_ORDER = "ZXY"
_CHANNELS_ROOT = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")
_CHANNELS_BRANCH = ("Xposition", "Yposition", "Zposition", *_CHANNELS)
_END_SITES_CM = {"Head": 10.0, "HandLeft": 6.0, "HandRight": 6.0, "FootLeft": 5.0, "FootRight": 5.0}


def _branch_children() -> set[int]:
    """Joints whose parent has several children (Spine, Head, shoulders, hips)."""
    counts = np.bincount([p for p in skeleton.PARENTS if p >= 0], minlength=skeleton.N_JOINTS)
    return {c for c, p in enumerate(skeleton.PARENTS) if p >= 0 and counts[p] > 1}


def common_hierarchy(*, exact: bool = True) -> list[BvhJoint]:
    """The 20 common joints as a BVH hierarchy with canonical offsets (SDK order is DFS)."""
    branch = _branch_children() if exact else set()
    rest = skeleton.rest_pose()
    joints = []
    for j, name in enumerate(skeleton.JOINTS):
        p = skeleton.PARENTS[j]
        offset = rest[j] - rest[p] if p >= 0 else np.zeros(3)
        end = None
        if name in _END_SITES_CM:
            end = skeleton.REST_DIRECTIONS[j] * _END_SITES_CM[name]
            if name == "Head":
                end = np.array([0.0, _END_SITES_CM[name], 0.0])
        channels = _CHANNELS_ROOT if p < 0 else _CHANNELS_BRANCH if j in branch else _CHANNELS
        joints.append(BvhJoint(name=name, parent=p, offset=offset, channels=channels, end_site=end))
    return joints


def _minimal_rotation(a: FloatArray, b: FloatArray) -> Rotation:
    """Per-row smallest rotation taking unit vectors ``a`` onto unit vectors ``b``, (F, 3)."""
    axis = np.cross(a, b)
    sin = np.linalg.norm(axis, axis=1)
    cos = np.sum(a * b, axis=1)
    angle = np.arctan2(sin, cos)
    unit = np.divide(axis, sin[:, None], out=np.zeros_like(axis), where=sin[:, None] > 1e-9)
    opposite = (sin <= 1e-9) & (cos < 0)
    if opposite.any():
        helper = np.where(np.abs(a[opposite, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        perp = np.cross(a[opposite], helper)
        unit[opposite] = perp / np.linalg.norm(perp, axis=1, keepdims=True)
    return Rotation.from_rotvec(unit * angle[:, None])


def _unit(v: FloatArray) -> FloatArray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    out: FloatArray = np.divide(v, n, out=np.zeros_like(v), where=n > 1e-9)
    return out


def positions_to_bvh(positions: FloatArray, *, fps: float, exact: bool = True) -> BvhClip:
    """A BVH clip whose skeleton follows ``positions``.

    Parameters
    ----------
    positions : ndarray of shape (n_frames, 20, 3)
        Common-skeleton joints in Y-up centimetres (for example
        ``NormalisedMotion.world_positions``).
    fps : float
    exact : bool
        Position channels on the children of branching joints, so FK reproduces every joint.

    Returns
    -------
    BvhClip
        20 joints in SDK order, root with 6 channels, the others ``Zrotation Xrotation
        Yrotation`` (preceded by position channels on branch children when ``exact``).
    """
    n_frames = positions.shape[0]
    joints = common_hierarchy(exact=exact)
    branch = _branch_children() if exact else set()
    rest_dirs = skeleton.REST_DIRECTIONS
    children: dict[int, list[int]] = {j: [] for j in range(skeleton.N_JOINTS)}
    for c, p in enumerate(skeleton.PARENTS):
        if p >= 0:
            children[p].append(c)
    world: list[Rotation] = []
    columns: list[FloatArray] = [positions[:, skeleton.ROOT]]
    for j in skeleton.hierarchy_order():
        p = skeleton.PARENTS[j]
        parent_world = world[p] if p >= 0 else Rotation.identity(n_frames)
        kids = children[j]
        if not kids:
            local = Rotation.identity(n_frames)
        else:
            observed = np.stack([_unit(positions[:, c] - positions[:, j]) for c in kids], axis=1)
            observed_local = np.stack(
                [parent_world.inv().apply(observed[:, k]) for k in range(len(kids))], axis=1
            )
            if len(kids) == 1:
                local = _minimal_rotation(
                    np.broadcast_to(rest_dirs[kids[0]], (n_frames, 3)), observed_local[:, 0]
                )
            else:
                rest = rest_dirs[kids]
                local = Rotation.concatenate(
                    [Rotation.align_vectors(observed_local[f], rest)[0] for f in range(n_frames)]
                )
        world.append(parent_world * local)
        if j in branch:
            columns.append(parent_world.inv().apply(positions[:, j] - positions[:, p]))
        columns.append(local.as_euler(ROTATION_ORDER, degrees=True))
    values = np.concatenate(columns, axis=1)
    return BvhClip(joints=joints, values=values, frame_time=1.0 / fps)
