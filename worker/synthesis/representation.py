"""Frame representation of thesis §4.1 on the training clips' own BVH skeleton.

Per frame t:

- **SCF** of every modelled joint: its rotation relative to its parent, as an exponential map
  taken relative to the joint's mean rotation over the training frames (``R = R̄ · exp(q)``), so the
  map stays far from its π singularity and continuous;
- **positional velocity** of every modelled joint: ``Ry(−yaw_t) (p_t − p_{t−1})`` in cm, in the
  heading frame of the root (so a walk towards +Z and one towards −Z look the same);
- **root pose** ``(height, tilt)``: height in cm and the pelvis's rotation with its heading
  removed, as an exponential map relative to its mean;
- **root motion** ``(dx, dz, dyaw)``: ground-plane translation in the previous frame's heading
  frame and the change of heading (radians), integrated into a path when sampling.

The *pelvis* is the first joint below the hierarchy's root with more than one child (Bandai-Namco's
``joint_Root`` → ``Hips``); joints above it are held at their mean. Internally everything is in
centimetres with Y up (the up axis and unit are detected on the common skeleton).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from motion.clip import POSITION_CHANNELS, BvhClip, BvhJoint, FloatArray
from motion.kinematics import (
    forward_kinematics,
    global_transforms,
    local_rotations,
    local_translations,
)
from motion.mapping import map_to_common
from motion.normalise import facing_yaw
from motion.units import CM_PER_UNIT, detect_units, detect_up_axis
from worker.synthesis.errors import (
    ClipTooShortError,
    SkeletonMismatchError,
    TooFewClipsError,
    UnsupportedSkeletonError,
)

IntArray = NDArray[np.int64]
MIN_FRAMES = 8
"""Shortest training clip: the second-order model needs frames t−2, t−1, t and a few rows."""
STATIC_DEG = 1e-3
"""A joint whose rotation never moves further than this from its mean is held constant."""
PARTITION_NAMES = ("torso_head", "left_arm", "right_arm", "left_leg", "right_leg")


def yaw_matrix(yaw: FloatArray) -> FloatArray:
    """Rotation matrices about +Y (the up axis) by ``yaw`` radians.

    Parameters
    ----------
    yaw : ndarray of shape (...)
        Angles; a 0-d array gives one matrix.

    Returns
    -------
    ndarray of shape (..., 3, 3)
        ``[[cos, 0, sin], [0, 1, 0], [−sin, 0, cos]]`` per angle: ``R @ v`` turns a heading-frame
        vector ``v`` into the world frame, ``v @ R`` the other way.
    """
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.zeros((*np.shape(yaw), 3, 3))
    out[..., 0, 0], out[..., 0, 2] = c, s
    out[..., 1, 1] = 1.0
    out[..., 2, 0], out[..., 2, 2] = -s, c
    return out


def _children(joints: list[BvhJoint]) -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in joints]
    for i, joint in enumerate(joints):
        if joint.parent >= 0:
            kids[joint.parent].append(i)
    return kids


def _subtree(kids: list[list[int]], top: int) -> list[int]:
    out, stack = [], [top]
    while stack:
        j = stack.pop()
        out.append(j)
        stack.extend(reversed(kids[j]))
    return sorted(out)


@dataclass
class Structure:
    """What the model knows of the skeleton (derived from the first training clip).

    Attributes
    ----------
    joints : list of BvhJoint
        The output hierarchy (the first training clip's).
    frame_time : float
    pelvis : int
        Joint driven by the root outputs.
    subtree : ndarray of int
        The pelvis and its descendants, parents first (the joints forward kinematics visits).
    modelled : ndarray of int
        Joints whose rotation the model samples, in hierarchy order.
    partition : ndarray of int
        Partition index (into ``PARTITION_NAMES``) of each modelled joint.
    ancestors : list of list of int
        Per modelled joint, the positions in ``modelled`` of its ancestors in its own partition
        (top-down): A_i of the thesis.
    mean_rot : ndarray of shape (n_joints, 3, 3)
        Mean local rotation per joint.
    offsets_cm : ndarray of shape (n_joints, 3)
        Mean local translation per joint, in cm.
    mean_values : ndarray of shape (n_channels,)
        Mean channel values (held for joints that are not modelled).
    parent_world_rot, parent_world_pos : ndarray of shape (3, 3) and (3,)
        World transform of the pelvis's parent (source axes and units; identity for a root).
    up : ndarray of shape (3, 3)
        Rotation taking source axes to Y up.
    cm_per_unit : float
    forward_local : ndarray of shape (3,)
        The body's forward direction in the pelvis's local frame.
    tilt_mean : ndarray of shape (3, 3)
        Mean of the pelvis rotation with heading removed.
    legs : ndarray of shape (2, 4) of int
        Hip, knee, ankle and toe joints of the left and right legs (toe −1 if none).
    """

    joints: list[BvhJoint]
    frame_time: float
    pelvis: int
    subtree: IntArray
    modelled: IntArray
    partition: IntArray
    ancestors: list[list[int]]
    mean_rot: FloatArray
    offsets_cm: FloatArray
    mean_values: FloatArray
    parent_world_rot: FloatArray
    parent_world_pos: FloatArray
    up: FloatArray
    cm_per_unit: float
    forward_local: FloatArray
    tilt_mean: FloatArray
    legs: IntArray

    @property
    def n_modelled(self) -> int:
        return int(self.modelled.size)

    @property
    def parents(self) -> IntArray:
        return np.array([j.parent for j in self.joints], dtype=np.int64)

    # --- persistence ------------------------------------------------------------------------
    def to_bundle(self) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
        meta = {
            "joints": [
                {
                    "name": j.name,
                    "parent": j.parent,
                    "offset": [float(v) for v in j.offset],
                    "channels": list(j.channels),
                    "end_site": None if j.end_site is None else [float(v) for v in j.end_site],
                }
                for j in self.joints
            ],
            "frame_time": self.frame_time,
            "pelvis": self.pelvis,
            "ancestors": self.ancestors,
            "cm_per_unit": self.cm_per_unit,
        }
        arrays: dict[str, NDArray[Any]] = {
            "s_subtree": self.subtree,
            "s_modelled": self.modelled,
            "s_partition": self.partition,
            "s_mean_rot": self.mean_rot,
            "s_offsets_cm": self.offsets_cm,
            "s_mean_values": self.mean_values,
            "s_parent_world_rot": self.parent_world_rot,
            "s_parent_world_pos": self.parent_world_pos,
            "s_up": self.up,
            "s_forward_local": self.forward_local,
            "s_tilt_mean": self.tilt_mean,
            "s_legs": self.legs,
        }
        return meta, arrays

    @classmethod
    def from_bundle(cls, meta: dict[str, Any], arrays: dict[str, NDArray[Any]]) -> Structure:
        joints = [
            BvhJoint(
                name=str(j["name"]),
                parent=int(j["parent"]),
                offset=np.asarray(j["offset"], dtype=np.float64),
                channels=tuple(str(c) for c in j["channels"]),
                end_site=None if j["end_site"] is None else np.asarray(j["end_site"], dtype=float),
            )
            for j in meta["joints"]
        ]

        def f(name: str) -> FloatArray:
            return np.asarray(arrays[name], dtype=np.float64)

        def i(name: str) -> IntArray:
            return np.asarray(arrays[name], dtype=np.int64)

        return cls(
            joints=joints,
            frame_time=float(meta["frame_time"]),
            pelvis=int(meta["pelvis"]),
            subtree=i("s_subtree"),
            modelled=i("s_modelled"),
            partition=i("s_partition"),
            ancestors=[[int(a) for a in row] for row in meta["ancestors"]],
            mean_rot=f("s_mean_rot"),
            offsets_cm=f("s_offsets_cm"),
            mean_values=f("s_mean_values"),
            parent_world_rot=f("s_parent_world_rot"),
            parent_world_pos=f("s_parent_world_pos"),
            up=f("s_up"),
            cm_per_unit=float(meta["cm_per_unit"]),
            forward_local=f("s_forward_local"),
            tilt_mean=f("s_tilt_mean"),
            legs=i("s_legs"),
        )


@dataclass
class FrameData:
    """One clip in the model's representation (see the module docstring).

    Attributes
    ----------
    scf : ndarray of shape (T, n_modelled, 3)
    vel : ndarray of shape (T, n_modelled, 3)
        Frame 0 repeats frame 1 (it is never used as an input).
    root_pose : ndarray of shape (T, 4)
    root_motion : ndarray of shape (T, 3)
        Frame 0 repeats frame 1 (never used).
    root_pos : ndarray of shape (T, 3)
        Pelvis position, Y-up cm.
    yaw : ndarray of shape (T,)
    """

    scf: FloatArray
    vel: FloatArray
    root_pose: FloatArray
    root_motion: FloatArray
    root_pos: FloatArray
    yaw: FloatArray

    @property
    def n_frames(self) -> int:
        return int(self.scf.shape[0])

    def frame_vectors(self) -> FloatArray:
        """[scf, vel, root pose, root motion] flattened, shape (T, 6·n_modelled + 7).

        The model appends the heading relative to the aligned start as one more column.
        """
        t = self.n_frames
        return np.concatenate(
            [self.scf.reshape(t, -1), self.vel.reshape(t, -1), self.root_pose, self.root_motion],
            axis=1,
        )


@dataclass
class Motion:
    """A synthesised motion before export: local rotations and the pelvis's world transform."""

    local: FloatArray
    root_rot: FloatArray
    root_pos: FloatArray
    frames: FloatArray

    @property
    def n_frames(self) -> int:
        return int(self.local.shape[0])


SAME_SKELETON = 0.005
"""Bones within this fraction of their own length (a short bone: of 1 % of the body's size) of the
first clip's: one skeleton, as written to a file with a few decimals."""
RETARGET_LIMIT = 0.05
"""Every bone within this fraction of its own length: one actor's takes, retargeted to the first
clip's lengths (calibrations of one body differ by a few per cent; two people's limbs by more)."""


def _used_translations(clip: BvhClip) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Each joint's translation as the motion uses it (mean over frames), and whether it moves.

    A joint's position channels replace its offset, so a file's offset on such a joint says
    nothing about the skeleton; a translation that changes over the clip is root motion.
    """
    t = local_translations(clip)
    spread = (t.max(axis=0) - t.min(axis=0)).max(axis=1)
    return t.mean(axis=0), spread > 1e-6 * max(1.0, float(np.abs(t).max()))


def _retargeted(clip: BvhClip, first: BvhClip, bones: NDArray[np.bool_]) -> BvhClip:
    """``clip`` with the first clip's offsets and, on ``bones``, its translations."""
    wanted, _ = _used_translations(first)
    values = clip.values.copy()
    for j, (joint, cols) in enumerate(zip(clip.joints, clip.channel_slices(), strict=True)):
        if not bones[j]:
            continue
        for axis, name in enumerate(POSITION_CHANNELS):
            if name in joint.channels:
                values[:, cols.start + joint.channels.index(name)] = wanted[j, axis]
    joints = [
        BvhJoint(
            a.name, a.parent, b.offset.copy() if bones[k] else a.offset, a.channels, a.end_site
        )
        for k, (a, b) in enumerate(zip(clip.joints, first.joints, strict=True))
    ]
    return BvhClip(joints=joints, values=values, frame_time=clip.frame_time)


def check_training_clips(clips: list[BvhClip], names: list[str]) -> list[str]:
    """Refuse fewer than two clips, short clips and clips on different skeletons.

    Skeleton identity is the topology, the channels, the frame time and the bone translations
    the motion uses (offsets that position channels override, and translations that move, are
    not compared). Returns, per clip whose bones differ from the first's by more than
    ``SAME_SKELETON`` but at most ``RETARGET_LIMIT`` of their lengths, a note;
    :func:`one_skeleton` retargets those clips.
    """
    if len(clips) < 2:
        raise TooFewClipsError(f"need at least two training clips, got {len(clips)}")
    first = clips[0]
    first_t, first_moving = _used_translations(first)
    lengths = np.linalg.norm(first_t, axis=1)
    size = float(lengths[~first_moving].sum()) or 1.0
    notes: list[str] = []
    for clip, name in zip(clips, names, strict=True):
        if clip.n_frames < MIN_FRAMES:
            raise ClipTooShortError(
                f"{clip.n_frames} frames; a training clip needs at least {MIN_FRAMES}", file=name
            )
        if [j.name for j in clip.joints] != [j.name for j in first.joints] or [
            j.parent for j in clip.joints
        ] != [j.parent for j in first.joints]:
            raise SkeletonMismatchError(
                f"joint names or hierarchy differ from {names[0]} (all clips must share one "
                "skeleton)",
                file=name,
            )
        for a, b in zip(clip.joints, first.joints, strict=True):
            if set(a.channels) != set(b.channels):
                raise SkeletonMismatchError(
                    f"joint {a.name!r} has channels {a.channels}, {names[0]} has {b.channels}",
                    file=name,
                )
        if abs(clip.frame_time - first.frame_time) > 1e-3 * first.frame_time:
            raise SkeletonMismatchError(
                f"frame time {clip.frame_time:g} s differs from {names[0]}'s "
                f"{first.frame_time:g} s (resample first)",
                file=name,
            )
        t, moving = _used_translations(clip)
        bones = ~(moving | first_moving) & np.array([j.parent >= 0 for j in clip.joints])
        gap = np.linalg.norm(t - first_t, axis=1)
        relative = np.where(bones, gap / np.maximum(lengths, 0.01 * size), 0.0)
        worst = int(np.argmax(relative))
        if relative[worst] <= SAME_SKELETON:
            continue
        if relative[worst] > RETARGET_LIMIT:
            raise SkeletonMismatchError(
                f"bone {clip.joints[worst].name!r} is {np.round(t[worst], 3).tolist()}, "
                f"{names[0]} has {np.round(first_t[worst], 3).tolist()} (different skeletons: "
                f"{relative[worst]:.0%} of its length, more than {RETARGET_LIMIT:.0%})",
                file=name,
            )
        notes.append(
            f"{name}: bones differ from {names[0]}'s by up to {relative[worst]:.1%} "
            f"({clip.joints[worst].name}); retargeted to {names[0]}'s lengths"
        )
    return notes


def one_skeleton(clips: list[BvhClip], names: list[str]) -> tuple[list[BvhClip], list[str]]:
    """The training clips on the first clip's skeleton, and a note per clip that was retargeted.

    Raises the errors of :func:`check_training_clips`.
    """
    notes = check_training_clips(clips, names)
    if not notes:
        return clips, notes
    first = clips[0]
    _, first_moving = _used_translations(first)
    out = [first]
    for clip in clips[1:]:
        _, moving = _used_translations(clip)
        bones = ~(moving | first_moving) & np.array([j.parent >= 0 for j in clip.joints])
        out.append(_retargeted(clip, first, bones))
    return out, notes


def _source_joint(name: str, index: dict[str, int]) -> int:
    return index.get(name.removesuffix("/End"), -1)


def build_structure(clips: list[BvhClip], names: list[str]) -> Structure:
    """Derive pelvis, partitions, means, up axis, unit and facing from the training clips."""
    check_training_clips(clips, names)
    first = clips[0]
    joints = first.joints
    kids = _children(joints)
    index = {j.name: i for i, j in enumerate(joints)}
    points = [forward_kinematics(c) for c in clips]
    commons = [map_to_common(p) for p in points]
    sources = commons[0].report.sources

    def src(target: str) -> int:
        j = _source_joint(sources[target], index)
        if j < 0:
            raise UnsupportedSkeletonError(f"no joint for {target} ({sources[target]})")
        return j

    pelvis = src("HipCenter")
    while pelvis >= 0 and len(kids[pelvis]) < 2 and kids[pelvis]:
        pelvis = kids[pelvis][0]
    if not {"Xposition", "Yposition", "Zposition"} <= set(joints[pelvis].channels):
        raise UnsupportedSkeletonError(
            f"the pelvis joint {joints[pelvis].name!r} has no position channels", file=names[0]
        )
    subtree = _subtree(kids, pelvis)
    # Spine path: pelvis → head; a limb partition is the child subtree of a spine joint that
    # leads to the shoulder or hip.
    head = src("Head")
    spine = [head]
    while spine[-1] != pelvis and spine[-1] >= 0:
        spine.append(joints[spine[-1]].parent)
    if spine[-1] != pelvis:
        raise UnsupportedSkeletonError("the head is not below the pelvis", file=names[0])
    part_of = dict.fromkeys(subtree, 0)
    limbs = {
        1: "ShoulderLeft",
        2: "ShoulderRight",
        3: "HipLeft",
        4: "HipRight",
    }
    limb_top: dict[int, int] = {}
    for part, target in limbs.items():
        j = src(target)
        while joints[j].parent not in spine and joints[j].parent >= 0:
            j = joints[j].parent
        limb_top[part] = j
        for k in _subtree(kids, j):
            part_of[k] = part
    part_of[pelvis] = -1

    all_rot = [local_rotations(c) for c in clips]
    stacked = np.concatenate(all_rot, axis=0)
    mean_rot = np.empty((len(joints), 3, 3))
    modelled: list[int] = []
    for j in range(len(joints)):
        rots = Rotation.from_matrix(stacked[:, j])
        mean = rots.mean()
        mean_rot[j] = mean.as_matrix()
        spread = np.degrees((mean.inv() * rots).magnitude()).max()
        if j in part_of and j != pelvis and joints[j].rotation_order and spread > STATIC_DEG:
            modelled.append(j)
    modelled_arr = np.array(modelled, dtype=np.int64)
    position = {j: k for k, j in enumerate(modelled)}
    ancestors: list[list[int]] = []
    for j in modelled:
        chain: list[int] = []
        a = joints[j].parent
        while a >= 0 and a != pelvis and part_of.get(a) == part_of[j]:
            if a in position:
                chain.append(position[a])
            a = joints[a].parent
        ancestors.append(chain[::-1])

    all_values = np.concatenate([c.values for c in clips], axis=0)
    mean_values = all_values.mean(axis=0)
    trans = np.concatenate([local_translations(c) for c in clips], axis=0).mean(axis=0)
    up_axis = detect_up_axis(commons[0].positions)
    up = up_axis.rotation
    unit = commons[0].units or detect_units(commons[0].positions @ up.T)
    cm = CM_PER_UNIT.get(unit, 1.0)

    parent = joints[pelvis].parent
    if parent >= 0:
        mean_clip = BvhClip(joints=joints, values=mean_values[None], frame_time=first.frame_time)
        wr, wp = global_transforms(mean_clip)
        parent_rot, parent_pos = wr[0, parent], wp[0, parent]
    else:
        parent_rot, parent_pos = np.eye(3), np.zeros(3)

    # Facing from the common skeleton's hips and shoulders, in the pelvis's local frame.
    forwards = []
    for clip, common in zip(clips, commons, strict=True):
        yaw = facing_yaw(common.positions @ up.T)
        world_r, _ = global_transforms(clip)
        pel = np.einsum("ab,fbc->fac", up, world_r[:, pelvis])
        fwd = np.stack([np.sin(yaw), np.zeros_like(yaw), np.cos(yaw)], axis=1)
        forwards.append(np.einsum("fba,fb->fa", pel, fwd))
    f_local = np.concatenate(forwards).mean(axis=0)
    f_local /= np.linalg.norm(f_local)

    legs = np.full((2, 4), -1, dtype=np.int64)
    for row, side in enumerate(("Left", "Right")):
        legs[row, 0] = src(f"Hip{side}")
        legs[row, 1] = src(f"Knee{side}")
        legs[row, 2] = src(f"Ankle{side}")
        legs[row, 3] = _source_joint(sources[f"Foot{side}"], index)
        if legs[row, 3] == legs[row, 2]:
            legs[row, 3] = -1

    structure = Structure(
        joints=joints,
        frame_time=first.frame_time,
        pelvis=pelvis,
        subtree=np.array(subtree, dtype=np.int64),
        modelled=modelled_arr,
        partition=np.array([part_of[j] for j in modelled], dtype=np.int64),
        ancestors=ancestors,
        mean_rot=mean_rot,
        offsets_cm=trans * cm,
        mean_values=mean_values,
        parent_world_rot=parent_rot,
        parent_world_pos=parent_pos,
        up=up,
        cm_per_unit=cm,
        forward_local=f_local,
        tilt_mean=np.eye(3),
        legs=legs,
    )
    tilts = [pelvis_world(clip, structure)[0] for clip in clips]
    heads = [_heading(t, structure) for t in tilts]
    untwisted = np.concatenate(
        [np.einsum("fba,fbc->fac", yaw_matrix(y), r) for y, r in zip(heads, tilts, strict=True)]
    )
    structure.tilt_mean = Rotation.from_matrix(untwisted).mean().as_matrix()
    return structure


def pelvis_world(clip: BvhClip, s: Structure) -> tuple[FloatArray, FloatArray]:
    """Pelvis world rotation (T, 3, 3) and position (T, 3) in Y-up cm."""
    world_r, world_p = global_transforms(clip)
    rot = np.einsum("ab,fbc->fac", s.up, world_r[:, s.pelvis])
    pos = world_p[:, s.pelvis] @ s.up.T * s.cm_per_unit
    return rot, pos


def _heading(rot: FloatArray, s: Structure) -> FloatArray:
    fwd = rot @ s.forward_local
    return np.asarray(np.arctan2(fwd[..., 0], fwd[..., 2]), dtype=np.float64)


def represent(clip: BvhClip, s: Structure) -> FrameData:
    """A training clip in the model's representation."""
    local = local_rotations(clip)[:, s.modelled]
    rel = np.einsum("jba,fjbc->fjac", s.mean_rot[s.modelled], local)
    scf = Rotation.from_matrix(rel.reshape(-1, 3, 3)).as_rotvec().reshape(clip.n_frames, -1, 3)
    rot, pos = pelvis_world(clip, s)
    yaw = np.unwrap(_heading(rot, s))
    tilt = np.einsum("ba,fbc->fac", s.tilt_mean, np.einsum("fba,fbc->fac", yaw_matrix(yaw), rot))
    root_pose = np.concatenate([pos[:, 1:2], Rotation.from_matrix(tilt).as_rotvec()], axis=1)
    step = np.diff(pos, axis=0)
    local_step = np.einsum("fba,fb->fa", yaw_matrix(yaw[:-1]), step)
    motion = np.stack([local_step[:, 0], local_step[:, 2], np.diff(yaw)], axis=1)
    root_motion = np.concatenate([motion[:1], motion], axis=0)
    _, world_p = global_transforms(clip)
    joints_p = world_p[:, s.modelled] @ s.up.T * s.cm_per_unit
    dp = np.diff(joints_p, axis=0)
    vel = np.einsum("fba,fjb->fja", yaw_matrix(yaw[1:]), dp)
    vel = np.concatenate([vel[:1], vel], axis=0)
    return FrameData(
        scf=scf, vel=vel, root_pose=root_pose, root_motion=root_motion, root_pos=pos, yaw=yaw
    )


# --- forward kinematics for sampling (numba) ---------------------------------------------------


@numba.njit(cache=True)
def expmap_matrix(v: FloatArray) -> FloatArray:  # pragma: no cover - jitted
    """Rodrigues: rotation matrix of the rotation vector ``v`` (3,)."""
    theta = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    out = np.eye(3)
    if theta < 1e-12:
        out[0, 1], out[0, 2] = -v[2], v[1]
        out[1, 0], out[1, 2] = v[2], -v[0]
        out[2, 0], out[2, 1] = -v[1], v[0]
        return out
    kx, ky, kz = v[0] / theta, v[1] / theta, v[2] / theta
    c, s = np.cos(theta), np.sin(theta)
    t = 1.0 - c
    out[0, 0] = c + kx * kx * t
    out[0, 1] = kx * ky * t - kz * s
    out[0, 2] = kx * kz * t + ky * s
    out[1, 0] = ky * kx * t + kz * s
    out[1, 1] = c + ky * ky * t
    out[1, 2] = ky * kz * t - kx * s
    out[2, 0] = kz * kx * t - ky * s
    out[2, 1] = kz * ky * t + kx * s
    out[2, 2] = c + kz * kz * t
    return out


@numba.njit(cache=True)
def fk_frame(
    subtree: IntArray,
    parents: IntArray,
    offsets: FloatArray,
    local: FloatArray,
    root_rot: FloatArray,
    root_pos: FloatArray,
    world_r: FloatArray,
    world_p: FloatArray,
) -> None:  # pragma: no cover - jitted
    """World rotations and positions of the pelvis subtree, in place (joints of ``subtree``)."""
    pel = subtree[0]
    world_r[pel] = root_rot
    world_p[pel] = root_pos
    for k in range(1, subtree.shape[0]):
        j = subtree[k]
        p = parents[j]
        world_r[j] = world_r[p] @ local[j]
        world_p[j] = world_p[p] + world_r[p] @ offsets[j]


def to_clip(
    s: Structure,
    local: FloatArray,
    root_rot: FloatArray,
    root_pos: FloatArray,
) -> BvhClip:
    """A BVH clip on the training skeleton from local rotations and the pelvis's world transform.

    Parameters
    ----------
    local : ndarray of shape (T, n_joints, 3, 3)
        Local rotations (joints that are not modelled hold their mean).
    root_rot : ndarray of shape (T, 3, 3)
        Pelvis world rotation, Y up.
    root_pos : ndarray of shape (T, 3)
        Pelvis world position, Y-up cm.
    """
    t = local.shape[0]
    values = np.tile(s.mean_values, (t, 1))
    src_rot = np.einsum("ba,fbc->fac", s.up, root_rot)
    src_pos = root_pos @ s.up / s.cm_per_unit
    pel_local = np.einsum("ba,fbc->fac", s.parent_world_rot, src_rot)
    pel_trans = (src_pos - s.parent_world_pos) @ s.parent_world_rot
    slices = BvhClip(joints=s.joints, values=values[:1], frame_time=s.frame_time).channel_slices()
    rot_of = {j: local[:, j] for j in s.modelled.tolist()}
    rot_of[s.pelvis] = pel_local
    for j, mats in rot_of.items():
        joint = s.joints[j]
        order = joint.rotation_order
        if len(order) != 3:
            continue
        angles = Rotation.from_matrix(mats).as_euler(order, degrees=True)
        angles = np.degrees(np.unwrap(np.radians(angles), axis=0))
        cols = slices[j]
        for a, axis in enumerate(order):
            values[:, cols.start + joint.channels.index(f"{axis}rotation")] = angles[:, a]
    pel = s.joints[s.pelvis]
    for a, name in enumerate(POSITION_CHANNELS):
        values[:, slices[s.pelvis].start + pel.channels.index(name)] = pel_trans[:, a]
    return BvhClip(joints=s.joints, values=values, frame_time=s.frame_time)


def compact_clip(clip: BvhClip, s: Structure) -> BvhClip:
    """The same motion with the pelvis as the root and no position channels below it.

    The static joints above the pelvis are dropped (the pelvis carries its world transform) and
    the position channels of the other joints, constant over the training clips, become their
    offsets. The bones and the motion are unchanged; tools that refuse position channels on
    non-root joints (pybvh, several importers) can then read the file.
    """
    world_r, world_p = global_transforms(clip)
    trans = local_translations(clip)
    keep = [int(j) for j in s.subtree]
    new_index = {j: k for k, j in enumerate(keep)}
    old_slices = clip.channel_slices()
    joints: list[BvhJoint] = []
    columns: list[FloatArray] = []
    for j in keep:
        joint = clip.joints[j]
        order = joint.rotation_order
        rot_channels = tuple(f"{axis}rotation" for axis in order)
        cols = old_slices[j]
        if j == s.pelvis:
            channels = (*POSITION_CHANNELS, *rot_channels)
            angles = Rotation.from_matrix(world_r[:, j]).as_euler(order, degrees=True)
            angles = np.degrees(np.unwrap(np.radians(angles), axis=0))
            columns.extend([world_p[:, j], angles])
            joints.append(BvhJoint(joint.name, -1, np.zeros(3), channels, joint.end_site))
            continue
        block = clip.values[:, cols]
        rot_values = np.stack([block[:, joint.channels.index(c)] for c in rot_channels], axis=1)
        columns.append(rot_values.reshape(clip.n_frames, -1))
        offset = trans[0, j].copy()
        joints.append(
            BvhJoint(joint.name, new_index[joint.parent], offset, rot_channels, joint.end_site)
        )
    values = np.concatenate([c.reshape(clip.n_frames, -1) for c in columns], axis=1)
    return BvhClip(joints=joints, values=values, frame_time=clip.frame_time)
