"""Forward kinematics and rotation conversions (all rotation maths goes through scipy).

BVH convention: a joint's rotation channels, read left to right, are *intrinsic* rotations, so
``Zrotation Xrotation Yrotation`` is ``R = Rz · Rx · Ry`` acting on column vectors; scipy's
upper-case sequences (``"ZXY"``) are exactly that.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from motion.clip import POSITION_CHANNELS, BvhClip, FloatArray, PointMotion

END_SITE_SUFFIX = "/End"


def local_rotations(clip: BvhClip) -> FloatArray:
    """Each joint's rotation relative to its parent.

    Returns
    -------
    ndarray of shape (n_frames, n_joints, 3, 3)
    """
    n_frames = clip.n_frames
    out = np.broadcast_to(np.eye(3), (n_frames, len(clip.joints), 3, 3)).copy()
    # One scipy call per distinct rotation order (usually one for the whole skeleton).
    by_order: dict[str, list[tuple[int, FloatArray]]] = {}
    for j, (joint, cols) in enumerate(zip(clip.joints, clip.channel_slices(), strict=True)):
        order = joint.rotation_order
        if not order:
            continue
        block = clip.values[:, cols]
        angles = np.stack(
            [block[:, joint.channels.index(f"{axis}rotation")] for axis in order], axis=1
        )
        by_order.setdefault(order, []).append((j, angles))
    for order, items in by_order.items():
        joints = [j for j, _ in items]
        angles = np.concatenate([a for _, a in items], axis=0)
        mats = Rotation.from_euler(order, angles, degrees=True).as_matrix()
        out[:, joints] = mats.reshape(len(joints), n_frames, 3, 3).transpose(1, 0, 2, 3)
    return out


def local_translations(clip: BvhClip) -> FloatArray:
    """Each joint's translation from its parent: the offset, with position channels replacing it.

    Returns
    -------
    ndarray of shape (n_frames, n_joints, 3)
    """
    out = np.broadcast_to(
        np.stack([j.offset for j in clip.joints]), (clip.n_frames, len(clip.joints), 3)
    ).copy()
    for j, (joint, cols) in enumerate(zip(clip.joints, clip.channel_slices(), strict=True)):
        block = clip.values[:, cols]
        for axis, name in enumerate(POSITION_CHANNELS):
            if name in joint.channels:
                out[:, j, axis] = block[:, joint.channels.index(name)]
    return out


def global_transforms(clip: BvhClip) -> tuple[FloatArray, FloatArray]:
    """World rotation and position of every joint in every frame.

    Returns
    -------
    rotations : ndarray of shape (n_frames, n_joints, 3, 3)
    positions : ndarray of shape (n_frames, n_joints, 3)
    """
    local_r = local_rotations(clip)
    local_t = local_translations(clip)
    world_r = np.empty_like(local_r)
    world_p = np.empty_like(local_t)
    for j, joint in enumerate(clip.joints):
        p = joint.parent
        if p < 0:
            world_r[:, j] = local_r[:, j]
            world_p[:, j] = local_t[:, j]
        else:
            world_r[:, j] = world_r[:, p] @ local_r[:, j]
            world_p[:, j] = world_p[:, p] + np.einsum("fab,fb->fa", world_r[:, p], local_t[:, j])
    return world_r, world_p


def forward_kinematics(clip: BvhClip, *, end_sites: bool = True) -> PointMotion:
    """World positions of all joints (and End Sites, named ``<joint>/End``) for all frames.

    Parameters
    ----------
    clip : BvhClip
    end_sites : bool
        Also return End Site positions.

    Returns
    -------
    PointMotion
        ``positions`` of shape (n_frames, n_points, 3) in the file's units and axes, with
        ``parents`` giving the hierarchy.
    """
    world_r, world_p = global_transforms(clip)
    names = clip.joint_names
    parents = [j.parent for j in clip.joints]
    points = [world_p]
    if end_sites:
        for j, joint in enumerate(clip.joints):
            if joint.end_site is None:
                continue
            site = world_p[:, j] + world_r[:, j] @ joint.end_site
            points.append(site[:, None, :])
            names.append(joint.name + END_SITE_SUFFIX)
            parents.append(j)
    return PointMotion(
        names=names,
        positions=np.concatenate(points, axis=1),
        fps=clip.fps,
        parents=parents,
        meta={"rest": rest_positions(clip, end_sites=end_sites)},
    )


def rest_positions(clip: BvhClip, *, end_sites: bool = True) -> FloatArray:
    """The hierarchy's rest pose from its offsets alone (no channel applied).

    Returns
    -------
    ndarray of shape (n_points, 3)
        In :func:`forward_kinematics`'s point order (joints, then End Sites).
    """
    joints = np.zeros((len(clip.joints), 3))
    for j, joint in enumerate(clip.joints):
        base = joints[joint.parent] if joint.parent >= 0 else np.zeros(3)
        joints[j] = base + joint.offset
    sites = [
        joints[j] + joint.end_site
        for j, joint in enumerate(clip.joints)
        if end_sites and joint.end_site is not None
    ]
    return np.vstack([joints, *sites]) if sites else joints


def euler_to_rotation(angles_deg: FloatArray, order: str) -> Rotation:
    """Intrinsic Euler angles in degrees (shape (..., len(order))) to scipy rotations."""
    return Rotation.from_euler(order.upper(), angles_deg, degrees=True)


def rotation_to_euler(rotations: Rotation, order: str) -> FloatArray:
    """scipy rotations to intrinsic Euler angles in degrees, shape (n, len(order))."""
    return np.asarray(rotations.as_euler(order.upper(), degrees=True), dtype=np.float64)


def euler_to_expmap(angles_deg: FloatArray, order: str) -> FloatArray:
    """Intrinsic Euler angles (degrees) to exponential maps (rotation vectors, radians)."""
    return np.asarray(euler_to_rotation(angles_deg, order).as_rotvec(), dtype=np.float64)


def expmap_to_euler(expmap: FloatArray, order: str) -> FloatArray:
    """Exponential maps (radians) to intrinsic Euler angles (degrees) in ``order``."""
    return rotation_to_euler(Rotation.from_rotvec(expmap), order)


def matrix_to_quaternion(matrices: FloatArray) -> FloatArray:
    """Rotation matrices (..., 3, 3) to unit quaternions (..., 4) in scalar-last order."""
    shape = matrices.shape[:-2]
    quats = Rotation.from_matrix(matrices.reshape(-1, 3, 3)).as_quat()
    return np.asarray(quats, dtype=np.float64).reshape(*shape, 4)


def quaternion_to_expmap(quats: NDArray[np.float64]) -> FloatArray:
    """Unit quaternions (..., 4, scalar-last) to exponential maps (..., 3)."""
    shape = quats.shape[:-1]
    rotvec = Rotation.from_quat(quats.reshape(-1, 4)).as_rotvec()
    return np.asarray(rotvec, dtype=np.float64).reshape(*shape, 3)
