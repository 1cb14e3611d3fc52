"""The recogniser as a whole: ordinary motions, robustness, its API, MSR Action3D (data tier)."""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from motion.clip import FloatArray
from motion.formats.msr_action3d import read_msr_action3d
from motion.gestures import GESTURES, GestureRecogniser, kinect_frames
from motion.mapping import map_to_common
from motion.pipeline import to_points
from motion.sample_data import generate_clip
from tests.motion.gestures.performer import (
    I,
    clap_motion,
    names,
    raise_motion,
    run,
    run_with,
    standing_pose,
    wave_motion,
)

# --- ordinary motions give nothing ------------------------------------------------------------


def test_standing_still_with_noise_gives_nothing() -> None:
    rng = np.random.default_rng(0)
    frames = np.repeat(standing_pose()[None], 300, axis=0) + rng.normal(0, 0.01, (300, 20, 3))
    assert run(frames, 30.0) == []


def common_to_camera(positions: FloatArray) -> FloatArray:
    """Common space (cm, left on +X, facing +Z) to camera metres, the performer facing the
    sensor from at least 1.5 m."""
    camera = positions * np.array([-1.0, 1.0, -1.0]) / 100.0
    camera[..., 2] += 1.5 - np.nanmin(camera[..., 2])
    return np.asarray(camera, dtype=np.float64)


@pytest.mark.parametrize("label", ["walk", "run", "jump", "kick", "squat", "punch"])
def test_sample_motions_give_no_gesture(label: str) -> None:
    for seed in range(3):
        clip = generate_clip(label, np.random.default_rng(seed))
        frames = common_to_camera(map_to_common(to_points(clip)).positions)
        assert run(frames, clip.fps) == [], (label, seed)


def test_sample_clap_and_wave_clips_are_recognised() -> None:
    """The generator's own clap and wave classes (another author's animation of them)."""
    for seed in range(3):
        clap = generate_clip("clap", np.random.default_rng(seed))
        frames = common_to_camera(map_to_common(to_points(clap)).positions)
        assert names(run(frames, clap.fps)) == ["clap"], seed
        wave = generate_clip("wave", np.random.default_rng(seed))
        frames = common_to_camera(map_to_common(to_points(wave)).positions)
        assert Counter(names(run(frames, wave.fps)))["wave"] == 1, seed


# --- robustness -----------------------------------------------------------------------------


def test_mirrored_stream_gives_the_same_gestures() -> None:
    """Labels come from the skeleton, so a mirrored sensor (x negated) changes nothing,
    not even the wave direction, which is relative to the performer."""
    fps = 30.0
    base = standing_pose()
    mirror = np.array([-1.0, 1.0, 1.0])
    for frames in (clap_motion(base, fps, (1.0,)), wave_motion(base, fps, first=-1.0)):
        plain = run(frames, fps)
        flipped = run(frames * mirror, fps)
        assert [(e.name, e.frame, e.value) for e in plain] == [
            (e.name, e.frame, e.value) for e in flipped
        ]
        assert plain


def test_invalid_frames_are_ignored_without_exceptions() -> None:
    fps = 30.0
    rec = GestureRecogniser(fps)
    junk: list[tuple[np.ndarray, np.ndarray | None]] = [
        (np.zeros((20, 3)), None),
        (np.full((20, 3), np.nan), None),
        (np.full((20, 3), np.inf), np.full(20, 2)),
        (standing_pose(), np.zeros(20, dtype=int)),
        (np.zeros((25, 3)), np.zeros(25, dtype=int)),
    ]
    for i, (pose, state) in enumerate(junk * 10):
        assert rec.update(pose, state, i / fps) == []
    assert rec.frame_count == 50 and rec.body_scale is None
    # Afterwards it works, with untracked and NaN hands sprinkled over the approach.
    frames = clap_motion(standing_pose(), fps, (1.0,))
    tracking = np.full(frames.shape[:2], 2)
    tracking[10:20:3, I["HandLeft"]] = 0
    frames[11:21:3, I["HandRight"]] = np.nan
    events = run(frames, fps, tracking, rec=rec, t0=50 / fps)
    assert names(events) == ["clap"]
    assert events[0].frame >= 50


def test_inferred_joints_are_used_and_tracking_lists_accepted() -> None:
    fps = 30.0
    frames = clap_motion(standing_pose(), fps, (1.0,))
    rec = GestureRecogniser(fps)
    got = []
    for i, pose in enumerate(frames):
        got += rec.update(pose.tolist(), [1] * 20, i / fps)
    assert names(got) == ["clap"]


def test_long_tracking_loss_resets_a_pending_gesture() -> None:
    """A raise interrupted by 1 s of lost tracking starts its hold again."""
    fps = 30.0
    frames = raise_motion(standing_pose(), fps, hold=1.2)
    tracking = np.full(frames.shape[:2], 2)
    tracking[33:63] = 0  # from 1.1 s to 2.1 s: only 0.1 s above the head remain before it
    assert run(frames, fps, tracking) == []
    short = np.full(frames.shape[:2], 2)
    short[33:39] = 0  # 0.2 s: shorter than max_gap_s, the hold goes on
    assert names(run(frames, fps, short)) == ["hand_raised"]


def test_timestamps_drive_time_not_frame_counts() -> None:
    """The same 15 fps frames announced as 30 fps still give one clap when timestamps are
    given, and missing or NaN timestamps fall back to 1 / fps."""
    frames = clap_motion(standing_pose(), 15.0, (1.0, 1.6))  # one burst at 15 fps
    assert names(run(frames, 15.0, rec=GestureRecogniser(fps=30.0))) == ["clap"]
    rec = GestureRecogniser(fps=15.0)
    events = []
    for i, pose in enumerate(frames):
        events += rec.update(pose, None, None if i % 2 else math.nan)
    rec32 = GestureRecogniser(fps=30.0)  # numpy scalars are timestamps too
    assert names(run_with(rec32, frames, [np.float32(i / 15) for i in range(len(frames))])) == [
        "clap"
    ]
    assert names(events) == ["clap"]
    assert events[0].timestamp == pytest.approx(events[0].frame / 15.0)


def test_time_never_runs_backwards() -> None:
    rec = GestureRecogniser(30.0)
    frames = clap_motion(standing_pose(), 30.0, (1.0,))
    events = []
    for i, pose in enumerate(frames):
        events += rec.update(pose, None, -5.0 if 25 <= i <= 35 else i / 30.0)
    assert names(events) == ["clap"]
    assert events[0].timestamp == pytest.approx(24 / 30)  # the clock held at its last value


def test_kinect_v2_frames() -> None:
    """25-joint frames: the first 20 joints share v1's indices; SpineShoulder (20) stands for
    ShoulderCenter."""
    fps = 30.0
    frames = clap_motion(standing_pose(), fps, (1.0,))
    v2 = np.concatenate([frames, np.zeros((len(frames), 5, 3))], axis=1)
    v2[:, 20] = frames[:, I["ShoulderCenter"]]
    v2[:, 2] = frames[:, I["ShoulderCenter"]] + np.array([0.0, 0.05, 0.0])  # Neck
    assert names(run(v2, fps)) == ["clap"]


def test_reset_forgets_state_and_frame_count() -> None:
    fps = 30.0
    frames = clap_motion(standing_pose(), fps, (1.0,))
    rec = GestureRecogniser(fps)
    first = run(frames, fps, rec=rec)
    rec.reset()
    assert rec.frame_count == 0 and rec.body_scale is None
    again = run(frames, fps, rec=rec)  # timestamps start at 0 again
    assert first == again and len(first) == 1


def test_bad_arguments() -> None:
    with pytest.raises(TypeError):
        GestureRecogniser(30.0, no_such_threshold=1.0)
    with pytest.raises(ValueError):
        GestureRecogniser(30.0, clap_refractory_s=-1.0)
    with pytest.raises(ValueError):
        GestureRecogniser(30.0, clap_close=1.2, clap_apart=1.0)
    with pytest.raises(ValueError):
        GestureRecogniser(0.0)
    rec = GestureRecogniser(30.0)
    with pytest.raises(ValueError):
        rec.update(np.zeros((19, 3)))
    with pytest.raises(ValueError):
        rec.update(np.zeros((20, 3)), np.zeros(19))


def test_event_message_is_plain_json() -> None:
    (event,) = run(clap_motion(standing_pose(), 30.0, (1.0,)), 30.0)
    message = json.loads(json.dumps(event.to_message()))
    assert message["type"] == "gesture" and message["name"] == "clap"
    assert message["frame"] == event.frame and message["timestamp"] == event.timestamp
    assert set(GESTURES) == {"clap", "hand_raised", "wave", "zoom", "rotate"}
    hash(event)  # the detail mapping is not part of the hash


# --- the real data: MSR Action3D -------------------------------------------------------------


def _msr_events(shared_data: Path) -> dict[int, list[Counter[str]]]:
    folder = shared_data / "msr-action3d" / "skeleton_real3d"
    files = sorted(folder.glob("a*_s*_e*_skeleton3D.txt"))
    assert len(files) == 567, folder
    per_action: dict[int, list[Counter[str]]] = {}
    for path in files:
        motion = read_msr_action3d(path)
        positions, tracking, timestamps = kinect_frames(motion)
        rec = GestureRecogniser(fps=motion.fps)
        got: Counter[str] = Counter()
        for pose, state, t in zip(positions, tracking, timestamps, strict=True):
            got.update(e.name for e in rec.update(pose, state, float(t)))
        per_action.setdefault(int(str(motion.meta["action"])), []).append(got)
    return per_action


@pytest.fixture(scope="module")
def msr_events(shared_data: Path) -> dict[int, list[Counter[str]]]:
    return _msr_events(shared_data)


def _rate(runs: list[Counter[str]], gesture: str) -> float:
    return sum(1 for c in runs if c[gesture]) / len(runs)


def _rate_over(events: dict[int, list[Counter[str]]], actions: set[int], gesture: str) -> float:
    runs = [c for a, rs in events.items() if a in actions for c in rs]
    return _rate(runs, gesture)


@pytest.mark.data
def test_msr_clap_recall_and_false_claps(msr_events: dict[int, list[Counter[str]]]) -> None:
    """Measured with the defaults: recall 29/30 = 0.97 on a10 (hand clap); false claps in
    14 of the 537 other recordings (0.026), most in a19 golf swing (hands meet on the club)."""
    recall = _rate(msr_events[10], "clap")
    false_rate = _rate_over(msr_events, set(range(1, 21)) - {10}, "clap")
    assert recall >= 0.9, recall
    assert false_rate <= 0.05, false_rate
    # No other action is confused with a clap in more than a third of its recordings.
    assert max(_rate(runs, "clap") for a, runs in msr_events.items() if a != 10) <= 0.34


@pytest.mark.data
def test_msr_wave_recall_and_false_waves(msr_events: dict[int, list[Counter[str]]]) -> None:
    """Measured: a wave in 18/27 of a01 (high arm wave) and 18/27 of a02 (horizontal arm
    wave), 0.67: many MSR waves are a single back-and-forth, short of the 3 strokes asked for;
    false waves in 6 of the 513 other recordings (0.012), none in a10 (clap) or a11 (two hand
    wave), where both hands swing."""
    recall = _rate_over(msr_events, {1, 2}, "wave")
    false_rate = _rate_over(msr_events, set(range(3, 21)), "wave")
    assert recall >= 0.6, recall
    assert false_rate <= 0.03, false_rate
    assert _rate(msr_events[10], "wave") == 0.0 and _rate(msr_events[11], "wave") == 0.0


@pytest.mark.data
def test_msr_other_gestures_are_rare(msr_events: dict[int, list[Counter[str]]]) -> None:
    """No MSR action holds both hands forward and still, so zoom never fires; rotate (a full
    turn) fires in 5 of the 30 a09 (draw circle) recordings and 4 of the 537 others;
    hand_raised (held 0.8 s) in 17/27 a01, 16/30 a11, 4/26 a06 (high throw), none elsewhere."""
    everything = set(range(1, 21))
    assert _rate_over(msr_events, everything, "zoom") == 0.0
    assert _rate_over(msr_events, everything - {9}, "rotate") <= 0.03
    assert _rate_over(msr_events, everything - {1, 6, 11}, "hand_raised") <= 0.02
    assert _rate(msr_events[1], "hand_raised") >= 0.5
