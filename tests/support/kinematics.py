"""An independent forward kinematics (SciPy rotations, one frame at a time) to check ours."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from motion.clip import BvhClip
from motion.kinematics import END_SITE_SUFFIX


def reference_fk(clip: BvhClip) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Names, world positions (F, P, 3) and joint world rotations (F, J, 3, 3), frame by frame.

    Each joint: its rotation channels, in file order, through ``Rotation.from_euler`` with the
    upper-case (intrinsic) sequence; its translation is the offset with any position channel
    replacing that component; world = parent world composed with the local transform.
    """
    names = [j.name for j in clip.joints]
    names += [j.name + END_SITE_SUFFIX for j in clip.joints if j.end_site is not None]
    positions = np.zeros((clip.n_frames, len(names), 3))
    rotations = np.zeros((clip.n_frames, len(clip.joints), 3, 3))
    for f in range(clip.n_frames):
        world_r: list[np.ndarray] = []
        world_p: list[np.ndarray] = []
        column = 0
        for joint in clip.joints:
            channel_values = dict(zip(joint.channels, clip.values[f, column:], strict=False))
            column += len(joint.channels)
            order = "".join(c[0] for c in joint.channels if c.endswith("rotation"))
            local_r = np.eye(3)
            if order:
                angles = [channel_values[f"{axis}rotation"] for axis in order]
                local_r = Rotation.from_euler(order, angles, degrees=True).as_matrix()
            local_t = np.array(
                [
                    channel_values.get(f"{axis}position", joint.offset[i])
                    for i, axis in enumerate("XYZ")
                ]
            )
            if joint.parent < 0:
                world_r.append(local_r)
                world_p.append(local_t)
            else:
                parent_r, parent_p = world_r[joint.parent], world_p[joint.parent]
                world_r.append(parent_r @ local_r)
                world_p.append(parent_p + parent_r @ local_t)
        sites = [
            world_p[j] + world_r[j] @ joint.end_site
            for j, joint in enumerate(clip.joints)
            if joint.end_site is not None
        ]
        positions[f] = np.array(world_p + sites)
        rotations[f] = np.array(world_r)
    return names, positions, rotations
