"""The synthetic BVH library: files, determinism, performer variation and physical plausibility."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from motion.clip import POSITION_CHANNELS, BvhClip
from motion.formats.bvh import read_bvh
from motion.kinematics import forward_kinematics
from motion.sample_data import CLASSES, SampleClip, generate_clip, generate_library

EXPECTED_JOINTS = [
    "pelvis", "spine_01", "spine_02", "spine_03", "neck_01", "head",
    "clavicle_l", "upperarm_l", "lowerarm_l", "hand_l",
    "clavicle_r", "upperarm_r", "lowerarm_r", "hand_r",
    "thigh_l", "calf_l", "foot_l", "ball_l",
    "thigh_r", "calf_r", "foot_r", "ball_r",
]  # fmt: skip
FOOT_POINTS = ["foot_l", "ball_l", "ball_l/End", "foot_r", "ball_r", "ball_r/End"]
CLIPS_PER_CLASS = 6


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[SampleClip]]:
    out = tmp_path_factory.mktemp("library")
    return out, generate_library(out, clips_per_class=CLIPS_PER_CLASS, seed=0)


@pytest.fixture(scope="module")
def clips(library: tuple[Path, list[SampleClip]]) -> dict[str, list[BvhClip]]:
    _, samples = library
    out: dict[str, list[BvhClip]] = {label: [] for label in CLASSES}
    for sample in samples:
        out[sample.label].append(read_bvh(sample.path))
    return out


def points(clip: BvhClip, names: list[str]) -> np.ndarray:
    """World positions (F, len(names), 3) of named joints or End Sites."""
    motion = forward_kinematics(clip)
    return motion.positions[:, [motion.names.index(n) for n in names]]


def heading_deg(clip: BvhClip) -> float:
    """Facing direction at frame 0 from the hip axis (0 = +Z)."""
    hips = points(clip, ["thigh_l", "thigh_r"])[0]
    axis = hips[0] - hips[1]
    return float(np.degrees(np.arctan2(-axis[2], axis[0])))


def test_every_class_is_written_and_reads_back(
    library: tuple[Path, list[SampleClip]], clips: dict[str, list[BvhClip]]
) -> None:
    out, samples = library
    assert len(samples) == len(CLASSES) * CLIPS_PER_CLASS
    assert [s.label for s in samples] == [c for c in CLASSES for _ in range(CLIPS_PER_CLASS)]
    for sample in samples:
        assert sample.path.parent == out
        assert sample.path.name == f"{sample.label}_{sample.path.stem[-2:]}.bvh"
        clip = read_bvh(sample.path)
        assert clip.n_frames == sample.frames
        assert clip.fps == pytest.approx(sample.fps)
    for label in CLASSES:
        assert len(clips[label]) == CLIPS_PER_CLASS


def test_hierarchy_uses_the_unreal_names_and_channels(clips: dict[str, list[BvhClip]]) -> None:
    for clip in (c for group in clips.values() for c in group):
        assert clip.joint_names == EXPECTED_JOINTS
        root = clip.joints[0]
        assert root.parent == -1
        assert root.channels[:3] == POSITION_CHANNELS
        assert len(root.channels) == 6
        for joint in clip.joints[1:]:
            assert len(joint.channels) == 3
            assert all(c.endswith("rotation") for c in joint.channels)
        with_end = {j.name for j in clip.joints if j.end_site is not None}
        assert with_end == {"head", "hand_l", "hand_r", "ball_l", "ball_r"}
        for joint in clip.joints:
            if joint.end_site is not None:
                assert np.linalg.norm(joint.end_site) > 1.0


def test_rest_pose_is_a_t_pose_facing_z(clips: dict[str, list[BvhClip]]) -> None:
    clip = clips["walk"][0]
    offsets = {j.name: j.offset for j in clip.joints}
    assert offsets["lowerarm_l"][0] > 20 and offsets["lowerarm_r"][0] < -20  # arms along ±X
    assert offsets["calf_l"][1] < -30  # legs down
    assert offsets["ball_l"][2] > 5  # feet forward
    assert offsets["thigh_l"][0] > 0 > offsets["thigh_r"][0]  # left on +X


def test_labels_csv_lists_every_file(library: tuple[Path, list[SampleClip]]) -> None:
    out, samples = library
    with (out / "labels.csv").open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["file", "label"]
    assert rows[1:] == [[s.path.name, s.label] for s in samples]
    for name, label in rows[1:]:
        assert (out / name).is_file()
        assert label in CLASSES


def test_same_seed_same_bytes_other_seed_other_clips(tmp_path: Path) -> None:
    a = generate_library(tmp_path / "a", clips_per_class=1, seed=3)
    b = generate_library(tmp_path / "b", clips_per_class=1, seed=3)
    c = generate_library(tmp_path / "c", clips_per_class=1, seed=4)
    for x, y, z in zip(a, b, c, strict=True):
        assert x.path.read_bytes() == y.path.read_bytes()
        assert x.path.read_bytes() != z.path.read_bytes()
    assert (tmp_path / "a" / "labels.csv").read_text() == (
        tmp_path / "b" / "labels.csv"
    ).read_text()


def test_generate_clip_is_a_function_of_the_generator_state() -> None:
    first = generate_clip("punch", np.random.default_rng(11))
    again = generate_clip("punch", np.random.default_rng(11))
    np.testing.assert_array_equal(first.values, again.values)
    assert first.frame_time == again.frame_time


def test_performers_vary(clips: dict[str, list[BvhClip]]) -> None:
    every = [c for group in clips.values() for c in group]
    thighs = [
        float(np.linalg.norm(c.joints[EXPECTED_JOINTS.index("calf_l")].offset)) for c in every
    ]
    forearms = [
        float(np.linalg.norm(c.joints[EXPECTED_JOINTS.index("hand_l")].offset)) for c in every
    ]
    assert np.ptp(thighs) > 4.0
    assert np.ptp(forearms) > 2.5
    assert len(set(np.round(np.array(thighs) / np.array(forearms), 3))) > 10  # not one scale
    assert {round(c.fps) for c in every} == {30, 60}
    assert len({c.joints[1].rotation_order for c in every}) >= 2
    headings = np.array([heading_deg(c) for c in every])
    spread = np.abs(np.angle(np.exp(1j * np.radians(headings[:, None] - headings[None]))))
    assert np.degrees(spread.max()) > 120
    starts = np.array([c.values[0, [0, 2]] for c in every])
    assert np.ptp(starts, axis=0).min() > 100


def test_durations_and_heights_are_plausible(clips: dict[str, list[BvhClip]]) -> None:
    for clip in (c for group in clips.values() for c in group):
        assert 2.0 - 1e-9 <= clip.n_frames * clip.frame_time <= 4.0 + 1e-9
        rest = BvhClip(clip.joints, np.zeros((1, clip.values.shape[1])), clip.frame_time)
        rest.values[0, 1] = clip.joints[0].offset[1]
        head, toe = points(rest, ["head/End", "ball_l/End"])[0]
        assert 150.0 < head[1] < 200.0
        assert abs(toe[1]) < 0.01  # the root offset stands the rest pose on the floor


def test_walk_keeps_the_feet_on_the_floor(clips: dict[str, list[BvhClip]]) -> None:
    for clip in clips["walk"]:
        feet = points(clip, FOOT_POINTS)[:, :, 1]
        assert abs(feet.min()) < 2.0
        # Some foot point is always near the floor (the heel, at strike, is not a joint).
        assert feet.min(axis=1).max() < 5.0
        assert feet.min() > -0.05


@pytest.mark.parametrize("label", ["walk", "squat", "punch", "clap", "wave", "kick"])
def test_ground_motions_never_leave_or_sink_into_the_floor(
    clips: dict[str, list[BvhClip]], label: str
) -> None:
    for clip in clips[label]:
        lowest = points(clip, FOOT_POINTS)[:, :, 1].min(axis=1)
        assert lowest.min() > -0.05
        assert lowest.max() < (5.0 if label == "walk" else 3.0)


def test_nothing_is_static(clips: dict[str, list[BvhClip]]) -> None:
    for label, group in clips.items():
        for clip in group:
            motion = forward_kinematics(clip).positions
            local = motion - motion[:, :1]
            assert local.std(axis=0).max() > 3.0, label


def test_walk_and_run_travel_forwards(clips: dict[str, list[BvhClip]]) -> None:
    for label, least_speed in (("walk", 50.0), ("run", 150.0)):
        for clip in clips[label]:
            pelvis = points(clip, ["pelvis"])[:, 0]
            travel = pelvis[-1, [0, 2]] - pelvis[0, [0, 2]]
            seconds = clip.n_frames * clip.frame_time
            assert np.linalg.norm(travel) / seconds > least_speed
            heading = np.radians(heading_deg(clip))
            forward = np.array([np.sin(heading), np.cos(heading)])
            assert travel @ forward > 0.9 * np.linalg.norm(travel)


def test_walk_alternates_the_legs(clips: dict[str, list[BvhClip]]) -> None:
    for clip in clips["walk"]:
        feet = points(clip, ["ball_l", "ball_r"])[:, :, 1]
        left_higher = feet[:, 0] > feet[:, 1] + 3.0
        right_higher = feet[:, 1] > feet[:, 0] + 3.0
        assert left_higher.any() and right_higher.any()


def test_jump_leaves_the_ground(clips: dict[str, list[BvhClip]]) -> None:
    for clip in clips["jump"]:
        lowest = points(clip, FOOT_POINTS)[:, :, 1].min(axis=1)
        assert lowest.max() > 10.0
        assert np.mean(lowest < 2.0) > 0.4  # mostly standing
        assert lowest.min() > -0.05


def test_class_signatures(clips: dict[str, list[BvhClip]]) -> None:
    for clip in clips["wave"]:
        hand, head = points(clip, ["hand_r/End", "head/End"]).transpose(1, 0, 2)
        assert (hand[:, 1] > head[:, 1]).mean() > 0.5
    for clip in clips["squat"]:
        pelvis = points(clip, ["pelvis"])[:, 0, 1]
        assert pelvis.max() - pelvis.min() > 25.0
    for clip in clips["clap"]:
        hands = points(clip, ["hand_l", "hand_r"])
        gap = np.linalg.norm(hands[:, 0] - hands[:, 1], axis=1)
        assert gap.min() < 10.0 < gap.max()
    for clip in clips["kick"]:
        ankles, knees = points(clip, ["foot_l", "foot_r"]), points(clip, ["calf_l", "calf_r"])
        assert (ankles[:, :, 1] > knees[:, :, 1].min(axis=1, keepdims=True)).any()
    for clip in clips["punch"]:
        hands, neck = points(clip, ["hand_l", "hand_r"]), points(clip, ["neck_01"])
        reach = np.linalg.norm((hands - neck)[:, :, [0, 2]], axis=2)
        assert reach.max() > 45.0


def test_bad_arguments_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown class"):
        generate_clip("dance", np.random.default_rng(0))
    with pytest.raises(ValueError, match="clips_per_class"):
        generate_library(tmp_path, clips_per_class=0)


def test_progress_bar_does_not_change_the_output(tmp_path: Path) -> None:
    quiet = generate_library(tmp_path / "quiet", clips_per_class=1, seed=9)
    loud = generate_library(tmp_path / "loud", clips_per_class=1, seed=9, progress=True)
    assert [s.path.read_bytes() for s in quiet] == [s.path.read_bytes() for s in loud]
