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
    parents = np.array([j.parent for j in clip.joints], dtype=np.int64)
    if euler == "numba":
        rot_cols, rot_axes, pos_cols, offsets = _channel_tables(clip)
        return _fk_kernel(
            np.ascontiguousarray(clip.values, dtype=np.float64),
            rot_cols,
            rot_axes,
            pos_cols,
            offsets,
            parents,
        )
    local_r = local_rotations(clip, euler=euler)
    local_t = local_translations(clip)
    return _chain_transforms(local_r, local_t, parents)


def _channel_tables(
    clip: BvhClip,
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64], FloatArray]:
    """Per joint: the columns of its rotation channels in file order (-1 past the last), their
    axes (0 x, 1 y, 2 z), the column of each position channel by axis (-1: the offset's), and
    its offset."""
    rot_cols: list[list[int]] = []
    rot_axes: list[list[int]] = []
    pos_cols: list[list[int]] = []
    column = 0
    for joint in clip.joints:
        rot, axes, pos = [-1, -1, -1], [0, 0, 0], [-1, -1, -1]
        k = 0
        for name in joint.channels:
            axis = _AXIS[name[0]]
            if name[1:] == "position":
                pos[axis] = column
            else:
                rot[k], axes[k] = column, axis
                k += 1
            column += 1
        rot_cols.append(rot)
        rot_axes.append(axes)
        pos_cols.append(pos)
    offsets = np.array([joint.offset for joint in clip.joints], dtype=np.float64).reshape(-1, 3)
    return (
        np.array(rot_cols, dtype=np.int64).reshape(-1, 3),
        np.array(rot_axes, dtype=np.int64).reshape(-1, 3),
        np.array(pos_cols, dtype=np.int64).reshape(-1, 3),
        offsets,
    )


_AXIS = {"X": 0, "Y": 1, "Z": 2}


@numba.njit(cache=True, nogil=True)
def _fk_kernel(
    values: FloatArray,
    rot_cols: NDArray[np.int64],
    rot_axes: NDArray[np.int64],
    pos_cols: NDArray[np.int64],
    offsets: FloatArray,
    parents: NDArray[np.int64],
) -> tuple[FloatArray, FloatArray]:
    """World rotations and positions straight from the channel values: each joint's local
    rotation (the product of its elementary rotations in file order, as
    :func:`euler_matrices`) and translation, chained parents first, in one pass."""
    n_frames, n_joints = values.shape[0], rot_cols.shape[0]
    world_r = np.empty((n_frames, n_joints, 3, 3))
    world_p = np.empty((n_frames, n_joints, 3))
    local = np.empty((3, 3))
    tmp = np.empty((3, 3))
    t = np.empty(3)
    for f in range(n_frames):
        for j in range(n_joints):
            local[:] = 0.0
            for a in range(3):
                local[a, a] = 1.0
            for k in range(3):
                col = rot_cols[j, k]
                if col < 0:
                    break
                a = rot_axes[j, k]
                b, c = (a + 1) % 3, (a + 2) % 3
                theta = np.deg2rad(values[f, col])
                cos, sin = np.cos(theta), np.sin(theta)
                # local · R_a(theta): column a unchanged, columns b and c rotate.
                for r in range(3):
                    lb, lc = local[r, b], local[r, c]
                    local[r, b] = lb * cos + lc * sin
                    local[r, c] = lc * cos - lb * sin
            for a in range(3):
                col = pos_cols[j, a]
                t[a] = values[f, col] if col >= 0 else offsets[j, a]
            p = parents[j]
            if p < 0:
                world_r[f, j] = local
                world_p[f, j] = t
                continue
            for a in range(3):
                for b in range(3):
                    tmp[a, b] = (
                        world_r[f, p, a, 0] * local[0, b]
                        + world_r[f, p, a, 1] * local[1, b]
                        + world_r[f, p, a, 2] * local[2, b]
                    )
                world_p[f, j, a] = world_p[f, p, a] + (
                    world_r[f, p, a, 0] * t[0]
                    + world_r[f, p, a, 1] * t[1]
                    + world_r[f, p, a, 2] * t[2]
                )
            world_r[f, j] = tmp
    return world_r, world_p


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
    positions = world_p
    with_site = [j for j, joint in enumerate(clip.joints) if joint.end_site is not None]
    if end_sites and with_site:
        sites = np.array([clip.joints[j].end_site for j in with_site], dtype=np.float64)
        # Every End Site in one stacked product: (F, S, 3, 3) @ (S, 3, 1).
        placed = world_p[:, with_site] + (world_r[:, with_site] @ sites[:, :, None])[..., 0]
        positions = np.concatenate([world_p, placed], axis=1)
        names += [clip.joints[j].name + END_SITE_SUFFIX for j in with_site]
        parents += with_site
    return PointMotion(
        names=names,
        positions=positions,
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
