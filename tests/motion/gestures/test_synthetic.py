"""synthesise_clap and kinect_frames, on synthetic poses and on MSR Action3D (data tier)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from motion import skeleton
from motion.formats.kinect_jsonl import read_kinect_jsonl
from motion.formats.msr_action3d import MSR_JOINTS, read_msr_action3d
from motion.gestures import kinect_frames, synthesise_clap
from tests.motion.gestures.performer import (
    ARM,
    BODIES,
    FPS_CHOICES,
    I,
    names,
    raise_motion,
    run,
    standing_pose,
)

# --- synthesise_clap, kinect_frames ---------------------------------------------------------


@pytest.mark.parametrize("fps", FPS_CHOICES)
@pytest.mark.parametrize(("size", "distance", "lateral"), BODIES)
def test_synthesised_clap_is_one_clap(
    fps: float, size: float, distance: float, lateral: float
) -> None:
    base = standing_pose(size, distance, lateral)
    frames = synthesise_clap(base, fps, lead_s=0.5, tail_s=1.2)
    assert frames.shape[1:] == (20, 3)
    np.testing.assert_array_equal(frames[0], base)
    np.testing.assert_array_equal(frames[-1], base)
    still = [
        j
        for j in range(20)
        if skeleton.JOINTS[j][:-4] not in ARM[1:] and skeleton.JOINTS[j][:-5] not in ARM[1:]
    ]
    np.testing.assert_array_equal(
        frames[:, still], np.broadcast_to(base[still], frames[:, still].shape)
    )
    assert names(run(frames, fps)) == ["clap"]
    # Bracketing: clap, 1.2 s of stillness, clap again: two events.
    twice = np.concatenate([frames, synthesise_clap(base, fps, lead_s=0.1)])
    assert names(run(twice, fps)) == ["clap", "clap"]


def test_synthesised_clap_from_a_raised_pose_and_25_joints() -> None:
    base = raise_motion(standing_pose(), 30.0)[45]  # right hand above the head
    assert names(run(synthesise_clap(base, 30.0, tail_s=0.5), 30.0)) == ["clap"]
    v2 = np.concatenate([base, np.zeros((5, 3))])
    v2[20] = base[I["ShoulderCenter"]]
    assert synthesise_clap(v2, 30.0).shape[1:] == (25, 3)
    with pytest.raises(ValueError):
        synthesise_clap(np.zeros((20, 3)), 30.0)


def test_kinect_frames_of_an_msr_file_reorders_joints(tmp_path: Path) -> None:
    pose = standing_pose()
    msr_order = [I[_MSR_TO_COMMON[name]] for name in MSR_JOINTS]
    rows = [f"{x:.6f} {y:.6f} {z:.6f} 1" for x, y, z in pose[msr_order]] * 3
    path = tmp_path / "a10_s01_e01_skeleton3D.txt"
    path.write_text("\n".join(rows) + "\n")
    positions, tracking, timestamps = kinect_frames(read_msr_action3d(path))
    assert positions.shape == (3, 20, 3) and tracking.shape == (3, 20)
    np.testing.assert_allclose(positions[1], pose, atol=1e-6)
    np.testing.assert_allclose(timestamps, [0.0, 1 / 15, 2 / 15])


def test_kinect_frames_of_a_jsonl_file(tmp_path: Path) -> None:
    pose = standing_pose()
    lines = [json.dumps({"format": "kinect-jsonl", "version": 1, "fps": 30.0})]
    for i in range(3):
        lines.append(json.dumps({"timestamp": 5.0 + i / 30, "joints": pose.tolist()}))
    path = tmp_path / "rec.jsonl"
    path.write_text("\n".join(lines) + "\n")
    positions, tracking, timestamps = kinect_frames(read_kinect_jsonl(path))
    np.testing.assert_allclose(positions[2], pose)
    assert (tracking == 2).all()
    np.testing.assert_allclose(timestamps, [0.0, 1 / 30, 2 / 30])


_MSR_TO_COMMON = {
    "L-shoulder": "ShoulderLeft", "R-shoulder": "ShoulderRight", "neck": "ShoulderCenter",
    "spine": "Spine", "L-hip": "HipLeft", "R-hip": "HipRight", "hip centre": "HipCenter",
    "L-elbow": "ElbowLeft", "R-elbow": "ElbowRight", "L-wrist": "WristLeft",
    "R-wrist": "WristRight", "L-hand": "HandLeft", "R-hand": "HandRight", "L-knee": "KneeLeft",
    "R-knee": "KneeRight", "L-ankle": "AnkleLeft", "R-ankle": "AnkleRight",
    "L-foot": "FootLeft", "R-foot": "FootRight", "head": "Head",
}  # fmt: skip


@pytest.mark.data
def test_msr_camera_space_convention(shared_data: Path) -> None:
    """MSR Real3D is already Kinect camera space in metres: y up, z the distance from the
    sensor, the subject's right on +x, head above feet, a shoulder width of adult size."""
    path = shared_data / "msr-action3d" / "skeleton_real3d" / "a01_s01_e01_skeleton3D.txt"
    positions, tracking, _ = kinect_frames(read_msr_action3d(path))
    ok = tracking.min(axis=1) > 0
    pose = np.median(positions[ok], axis=0)
    assert pose[I["Head"], 1] > pose[I["HipCenter"], 1] > pose[I["FootLeft"], 1]
    assert 1.5 < pose[I["Head"], 1] - pose[I["FootLeft"], 1] < 2.0
    assert 2.0 < pose[I["HipCenter"], 2] < 4.0
    assert pose[I["ShoulderRight"], 0] > pose[I["ShoulderLeft"], 0]
    width = np.linalg.norm(pose[I["ShoulderRight"]] - pose[I["ShoulderLeft"]])
    assert 0.25 < width < 0.5
    # a01 is a right-arm action: the right hand travels far more than the left.
    travel = np.ptp(positions[ok][:, [I["HandRight"], I["HandLeft"]], 1], axis=0)
    assert travel[0] > 3 * travel[1]
