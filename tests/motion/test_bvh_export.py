"""Common-skeleton positions → BVH: the clip reproduces the positions and reads back."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from motion import skeleton
from motion.bvh_export import positions_to_bvh
from motion.formats.bvh import format_bvh, read_bvh
from motion.kinematics import forward_kinematics
from motion.mapping import map_to_common
from motion.normalise import retarget


def _moving_body(frames: int = 25) -> np.ndarray:
    t = np.arange(frames) / 30.0
    out = np.zeros((frames, skeleton.N_JOINTS, 3))
    out[:, skeleton.ROOT] = np.stack([20 * t, 90 + 3 * np.sin(6 * t), 50 * t], axis=1)
    for j in skeleton.hierarchy_order():
        p = skeleton.PARENTS[j]
        if p < 0:
            continue
        swing = Rotation.from_rotvec(
            np.stack(
                [0.6 * np.sin(4 * t + j), 0.4 * np.cos(2 * t), 0.3 * np.sin(3 * t - j)], axis=1
            )
        )
        out[:, j] = (
            out[:, p]
            + swing.apply(skeleton.REST_DIRECTIONS[j]) * 1.1 * (skeleton.BONE_LENGTHS_CM[j])
        )
    return retarget(out)


def test_exact_export_reproduces_every_joint_through_a_file_round_trip() -> None:
    body = _moving_body()
    clip = read_bvh(format_bvh(positions_to_bvh(body, fps=30.0)).encode())
    assert clip.fps == 30.0
    back = map_to_common(forward_kinematics(clip))
    assert back.report.table == "kinect_v1"
    np.testing.assert_allclose(back.positions, body, atol=1e-9)


def test_rotation_only_export_keeps_bone_directions_of_single_child_joints() -> None:
    body = _moving_body()
    clip = positions_to_bvh(body, fps=30.0, exact=False)
    assert all(len(j.channels) == 3 for j in clip.joints[1:])
    back = map_to_common(forward_kinematics(clip)).positions
    i = skeleton.INDEX
    for parent, child in (("ElbowLeft", "WristLeft"), ("KneeRight", "AnkleRight")):
        a = body[:, i[child]] - body[:, i[parent]]
        b = back[:, i[child]] - back[:, i[parent]]
        cos = np.sum(a * b, axis=1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
        np.testing.assert_allclose(cos, 1.0, atol=1e-9)
    np.testing.assert_allclose(back[:, skeleton.ROOT], body[:, skeleton.ROOT], atol=1e-9)
