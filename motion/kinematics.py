"""Forward kinematics and rotation conversions.

BVH convention: a joint's rotation channels, read left to right, are *intrinsic* rotations, so
``Zrotation Xrotation Yrotation`` is ``R = Rz · Rx · Ry`` acting on column vectors; scipy's
upper-case sequences (``"ZXY"``) are exactly that. Forward kinematics builds those products from
elementary matrices in a numba kernel (:func:`euler_matrices`, several times faster than scipy's
``from_euler`` on a clip's worth of angles); every other conversion goes through scipy, which is
also the reference the tests hold :func:`euler_matrices` to.
"""

from __future__ import annotations

from typing import Literal

import numba
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from motion.clip import POSITION_CHANNELS, BvhClip, FloatArray, PointMotion

END_SITE_SUFFIX = "/End"


Euler = Literal["numba", "scipy"]


def local_rotations(clip: BvhClip, *, euler: Euler = "numba") -> FloatArray:
    """Each joint's rotation relative to its parent.

    Parameters
    ----------
    clip : BvhClip
    euler : {"numba", "scipy"}
        Who turns the angles into matrices: :func:`euler_matrices`, or scipy's ``from_euler``
        (the same matrices to rounding, slower; ``mocap bench read``'s baseline).

    Returns
    -------
    ndarray of shape (n_frames, n_joints, 3, 3)
    """
    n_frames = clip.n_frames
    out = np.broadcast_to(np.eye(3), (n_frames, len(clip.joints), 3, 3)).copy()
    # One conversion per distinct rotation order (usually one for the whole skeleton), its
    # angles gathered by one fancy index: (frames, joints, axes) columns of the value block.
    by_order: dict[str, tuple[list[int], list[list[int]]]] = {}
    for j, (joint, cols) in enumerate(zip(clip.joints, clip.channel_slices(), strict=True)):
        order = joint.rotation_order
        if not order:
            continue
        joints, columns = by_order.setdefault(order, ([], []))
        joints.append(j)
        columns.append([cols.start + joint.channels.index(f"{axis}rotation") for axis in order])
    for order, (joints, columns) in by_order.items():
        angles = clip.values[:, np.array(columns)].transpose(1, 0, 2).reshape(-1, len(order))
        if euler == "numba":
            mats = euler_matrices(angles, order)
        else:
            mats = Rotation.from_euler(order, angles, degrees=True).as_matrix()
        out[:, joints] = mats.reshape(len(joints), n_frames, 3, 3).transpose(1, 0, 2, 3)
    return out


def euler_matrices(angles_deg: FloatArray, order: str) -> FloatArray:
    """Intrinsic Euler angles in degrees to rotation matrices, ``R = R_order[0] · R_order[1] · …``.

    Parameters
    ----------
    angles_deg : ndarray of shape (n, len(order))
    order : str
        Axes, e.g. ``"ZXY"`` (case-insensitive; always intrinsic, as BVH reads).

    Returns
    -------
    ndarray of shape (n, 3, 3)
    """
    angles = np.ascontiguousarray(angles_deg, dtype=np.float64)
    axes = np.array(["XYZ".index(a) for a in order.upper()], dtype=np.int64)
    return _euler_kernel(angles, axes)


@numba.njit(cache=True, nogil=True)
def _euler_kernel(angles_deg: FloatArray, axes: NDArray[np.int64]) -> FloatArray:
    """Products of elementary rotations about ``axes`` (0 x, 1 y, 2 z), left to right."""
    n = angles_deg.shape[0]
    out = np.zeros((n, 3, 3))
    m = np.empty((3, 3))
    tmp = np.empty((3, 3))
    for i in range(n):
        for a in range(3):
            out[i, a, a] = 1.0
        for k in range(axes.shape[0]):
            a = axes[k]
            b, c = (a + 1) % 3, (a + 2) % 3
            theta = np.deg2rad(angles_deg[i, k])
            cos, sin = np.cos(theta), np.sin(theta)
            m[:] = 0.0
            m[a, a] = 1.0
            m[b, b] = cos
            m[c, c] = cos
            m[b, c] = -sin
            m[c, b] = sin
            for r in range(3):
                for q in range(3):
                    tmp[r, q] = (
                        out[i, r, 0] * m[0, q] + out[i, r, 1] * m[1, q] + out[i, r, 2] * m[2, q]
                    )
            out[i] = tmp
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


def global_transforms(clip: BvhClip, *, euler: Euler = "numba") -> tuple[FloatArray, FloatArray]:
    """World rotation and position of every joint in every frame (``euler``: see
    :func:`local_rotations`).

    Returns
    -------
    rotations : ndarray of shape (n_frames, n_joints, 3, 3)
    positions : ndarray of shape (n_frames, n_joints, 3)
    """
    local_r = local_rotations(clip, euler=euler)
    local_t = local_translations(clip)
    parents = np.array([j.parent for j in clip.joints], dtype=np.int64)
    return _chain_transforms(local_r, local_t, parents)


@numba.njit(cache=True, nogil=True)
def _chain_transforms(
    local_r: FloatArray, local_t: FloatArray, parents: NDArray[np.int64]
) -> tuple[FloatArray, FloatArray]:
    """World rotations and positions from local ones, parents before children (numpy's stacked
    3×3 products cost about a microsecond each; here a clip takes a few tens of them)."""
    n_frames, n_joints = local_r.shape[0], local_r.shape[1]
    world_r = np.empty_like(local_r)
    world_p = np.empty_like(local_t)
    for f in range(n_frames):
        for j in range(n_joints):
            p = parents[j]
            if p < 0:
                world_r[f, j] = local_r[f, j]
                world_p[f, j] = local_t[f, j]
                continue
            for a in range(3):
                for b in range(3):
                    acc = 0.0
                    for k in range(3):
                        acc += world_r[f, p, a, k] * local_r[f, j, k, b]
                    world_r[f, j, a, b] = acc
                world_p[f, j, a] = world_p[f, p, a] + (
                    world_r[f, p, a, 0] * local_t[f, j, 0]
                    + world_r[f, p, a, 1] * local_t[f, j, 1]
                    + world_r[f, p, a, 2] * local_t[f, j, 2]
                )
    return world_r, world_p


def forward_kinematics(
    clip: BvhClip, *, end_sites: bool = True, euler: Euler = "numba"
) -> PointMotion:
    """World positions of all joints (and End Sites, named ``<joint>/End``) for all frames.

    Parameters
    ----------
    clip : BvhClip
    end_sites : bool
        Also return End Site positions.
    euler : {"numba", "scipy"}
        See :func:`local_rotations`.

    Returns
    -------
    PointMotion
        ``positions`` of shape (n_frames, n_points, 3) in the file's units and axes, with
        ``parents`` giving the hierarchy.
    """
    world_r, world_p = global_transforms(clip, euler=euler)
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
