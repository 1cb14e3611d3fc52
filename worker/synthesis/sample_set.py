"""Same-skeleton training sets from the generated sample motions (demo, docs and tests).

Every generated performer has its own bone lengths, rotation orders and frame rate
(:mod:`motion.sample_data`), but a synthesis training set must share one skeleton: the joint angles
and root path of the others are copied onto the first clip's hierarchy and frame rate (frames are
dropped or repeated).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from motion.clip import POSITION_CHANNELS, BvhClip
from motion.formats.bvh import write_bvh
from motion.kinematics import local_rotations
from motion.sample_data import generate_clip


def same_skeleton_clips(label: str, n: int, seed: int) -> list[BvhClip]:
    """``n`` generated clips of ``label`` on the first one's skeleton and frame rate."""
    clips = [generate_clip(label, np.random.default_rng([seed, i])) for i in range(n)]
    ref = clips[0]
    out = [ref]
    slices = ref.channel_slices()
    for clip in clips[1:]:
        step = ref.frame_time / clip.frame_time
        rows = np.arange(0, clip.n_frames, step).round().astype(np.int64)
        rows = np.minimum(rows, clip.n_frames - 1)
        rots = local_rotations(clip)[rows]
        values = np.zeros((rows.size, ref.values.shape[1]))
        src_slices = clip.channel_slices()
        for j, joint in enumerate(ref.joints):
            cols = slices[j]
            order = joint.rotation_order
            angles = Rotation.from_matrix(rots[:, j]).as_euler(order, degrees=True)
            for a, axis in enumerate(order):
                values[:, cols.start + joint.channels.index(f"{axis}rotation")] = angles[:, a]
            for name in POSITION_CHANNELS:
                if name in joint.channels:
                    src = src_slices[j].start + clip.joints[j].channels.index(name)
                    values[:, cols.start + joint.channels.index(name)] = clip.values[rows, src]
        out.append(BvhClip(joints=ref.joints, values=values, frame_time=ref.frame_time))
    return out


def write_sample_set(
    out_dir: Path, *, label: str = "walk", n: int = 6, seed: int = 0
) -> list[Path]:
    """Write :func:`same_skeleton_clips` as ``<label>_<i>.bvh`` files; returns their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    return [
        write_bvh(clip, out_dir / f"{label}_{i:02d}.bvh")
        for i, clip in enumerate(same_skeleton_clips(label, n, seed))
    ]
