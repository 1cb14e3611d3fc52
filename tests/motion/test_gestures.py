"""Gesture recognition: synthetic skeleton sequences (self-contained) and MSR Action3D (data tier).

The synthetic performer is the canonical skeleton of ``motion.skeleton`` standing with the arms
down, facing the sensor in Kinect camera space (metres, y up, z away from the sensor, the
performer's right on +x); the hands are then animated by small keyframe functions.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from motion import skeleton
from motion.clip import FloatArray
from motion.formats.kinect_jsonl import read_kinect_jsonl
from motion.formats.msr_action3d import MSR_JOINTS, read_msr_action3d
from motion.gestures import (
    GESTURES,
    GestureEvent,
    GestureRecogniser,
    GestureThresholds,
    kinect_frames,
    synthesise_clap,
)
from motion.mapping import map_to_common
from motion.pipeline import to_points
from motion.sample_data import generate_clip

I = skeleton.INDEX  # noqa: E741
FPS_CHOICES = (15.0, 30.0)
ARM = ("Shoulder", "Elbow", "Wrist", "Hand")


# --- a synthetic performer ----------------------------------------------------------------------


def standing_pose(size: float = 1.0, distance: float = 2.5, lateral: float = 0.0) -> FloatArray:
    """The canonical skeleton with the arms hanging, facing the sensor, in camera metres."""
    pose = np.zeros((skeleton.N_JOINTS, 3))
    for j in skeleton.hierarchy_order():
        parent = skeleton.PARENTS[j]
        if parent < 0:
            continue
        direction = skeleton.REST_DIRECTIONS[j]
        name = skeleton.JOINTS[j]
        if name[:-4] in ARM[1:] or name[:-5] in ARM[1:]:  # elbows, wrists, hands hang down
            direction = np.array([0.0, -1.0, 0.0])
        pose[j] = pose[parent] + direction * skeleton.BONE_LENGTHS_CM[j]
    # Common space (left on +X, facing +Z) → camera space facing the sensor (right on +x).
    camera = pose * np.array([-1.0, 1.0, -1.0]) * (size / 100.0)
    camera[:, 1] += 0.2  # hip centre about 20 cm above the sensor's height
    return camera + np.array([lateral, 0.0, distance])


def frame_of(pose: FloatArray) -> dict[str, FloatArray]:
    """Body axes of a pose: right, up, forward unit vectors and the shoulder width."""
    right = pose[I["ShoulderRight"]] - pose[I["ShoulderLeft"]]
    width = float(np.linalg.norm(right))
    right = right / width
    up = np.array([0.0, 1.0, 0.0])
    return {"right": right, "up": up, "forward": np.cross(up, right), "width": np.array(width)}


def place_arm(pose: FloatArray, side: str, hand: FloatArray) -> None:
    """Put a hand at ``hand`` and bend the arm plausibly (elbow below the shoulder-hand line)."""
    shoulder = pose[I["Shoulder" + side]]
    elbow = 0.5 * (shoulder + hand) - np.array([0.0, 0.08, 0.0])
    pose[I["Elbow" + side]] = elbow
    pose[I["Wrist" + side]] = hand + 0.25 * (elbow - hand)
    pose[I["Hand" + side]] = hand


Animator = Callable[[FloatArray, float], None]
"""Changes a copy of the base pose in place for time t (seconds)."""


def animate(base: FloatArray, fps: float, duration: float, move: Animator) -> FloatArray:
    n = round(duration * fps)
    frames = np.repeat(base[None], n, axis=0)
    for i in range(n):
        move(frames[i], i / fps)
    return frames


def smooth(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def lerp(a: FloatArray, b: FloatArray, s: float) -> FloatArray:
    return np.asarray(a + smooth(s) * (b - a), dtype=np.float64)


def clap_motion(base: FloatArray, fps: float, times: tuple[float, ...]) -> FloatArray:
    """Claps whose contacts happen at ``times``: hands open in front, meet, open, rest."""
    ax = frame_of(base)
    w = float(ax["width"])
    centre = base[I["ShoulderCenter"]] + ax["forward"] * 0.9 * w - ax["up"] * 0.6 * w
    rest = {s: base[I["Hand" + s]].copy() for s in ("Left", "Right")}
    sign = {"Left": -1.0, "Right": 1.0}

    def move(pose: FloatArray, t: float) -> None:
        near = min(times, key=lambda c: abs(t - c))
        u = t - near
        for side in ("Left", "Right"):
            opened = centre + sign[side] * ax["right"] * 0.7 * w
            shut = centre + sign[side] * ax["right"] * 0.05 * w
            if abs(u) <= 0.12:  # closing / opening, 0.12 s each way
                hand = lerp(shut, opened, abs(u) / 0.12)
            elif abs(u) <= 0.45:
                hand = lerp(opened, rest[side], (abs(u) - 0.12) / 0.33)
            else:
                hand = rest[side]
            place_arm(pose, side, hand)

    return animate(base, fps, max(times) + 1.5, move)


def raise_motion(base: FloatArray, fps: float, hold: float = 1.5) -> FloatArray:
    ax = frame_of(base)
    w = float(ax["width"])
    top = base[I["ShoulderRight"]] + ax["up"] * 1.4 * w + ax["right"] * 0.2 * w
    rest = base[I["HandRight"]].copy()

    def move(pose: FloatArray, t: float) -> None:
        if t < 0.5:
            hand = rest
        elif t < 1.0:
            hand = lerp(rest, top, (t - 0.5) / 0.5)
        elif t < 1.0 + hold:
            hand = top
        else:
            hand = lerp(top, rest, (t - 1.0 - hold) / 0.5)
        place_arm(pose, "Right", hand)

    return animate(base, fps, 2.5 + hold, move)


def wave_motion(
    base: FloatArray, fps: float, cycles: float = 3.0, hz: float = 1.5, first: float = 1.0
) -> FloatArray:
    """The right hand up at head height, swinging ±0.5 S sideways; ``first`` = +1 starts to the
    performer's right."""
    ax = frame_of(base)
    w = float(ax["width"])
    centre = base[I["ShoulderRight"]] + ax["up"] * 0.5 * w + ax["right"] * 0.3 * w
    rest = base[I["HandRight"]].copy()
    wave_end = 0.8 + cycles / hz

    def move(pose: FloatArray, t: float) -> None:
        if t < 0.8:
            hand = lerp(rest, centre, t / 0.6)
        elif t < wave_end:
            phase = 2 * math.pi * hz * (t - 0.8)
            hand = centre + ax["right"] * (first * 0.5 * w * math.sin(phase))
        else:
            hand = lerp(centre, rest, (t - wave_end) / 0.6)
        place_arm(pose, "Right", hand)

    return animate(base, fps, wave_end + 1.5, move)


def zoom_motion(base: FloatArray, fps: float, start: float = 0.8, end: float = 2.0) -> FloatArray:
    """Both hands forward at chest height, held still, then spread from ``start`` to ``end``
    shoulder widths apart."""
    ax = frame_of(base)
    w = float(ax["width"])
    centre = base[I["ShoulderCenter"]] + ax["forward"] * 1.2 * w - ax["up"] * 0.3 * w
    rest = {s: base[I["Hand" + s]].copy() for s in ("Left", "Right")}
    sign = {"Left": -1.0, "Right": 1.0}

    def move(pose: FloatArray, t: float) -> None:
        for side in ("Left", "Right"):
            first = centre + sign[side] * ax["right"] * 0.5 * start * w
            last = centre + sign[side] * ax["right"] * 0.5 * end * w
            if t < 0.6:
                hand = lerp(rest[side], first, t / 0.6)
            elif t < 1.6:
                hand = first
            elif t < 2.6:
                hand = lerp(first, last, t - 1.6)
            elif t < 3.2:
                hand = last
            else:
                hand = lerp(last, rest[side], (t - 3.2) / 0.6)
            place_arm(pose, side, hand)

    return animate(base, fps, 4.3, move)


def rotate_motion(
    base: FloatArray, fps: float, turns: float = 2.0, hz: float = 1.0, direction: float = 1.0
) -> FloatArray:
    """The right arm circles in the frontal plane (``direction`` +1: right → up → left as the
    performer sees it)."""
    ax = frame_of(base)
    w = float(ax["width"])
    centre = base[I["ShoulderRight"]] + ax["right"] * 0.6 * w
    radius = 0.8 * w
    rest = base[I["HandRight"]].copy()
    start = centre - ax["up"] * radius
    end_t = 0.8 + turns / hz

    def move(pose: FloatArray, t: float) -> None:
        if t < 0.8:
            hand = lerp(rest, start, t / 0.6)
        elif t < end_t:
            angle = -math.pi / 2 + direction * 2 * math.pi * hz * (t - 0.8)
            hand = centre + radius * (math.cos(angle) * ax["right"] + math.sin(angle) * ax["up"])
        else:
            hand = lerp(start, rest, (t - end_t) / 0.6)
        place_arm(pose, "Right", hand)

    return animate(base, fps, end_t + 1.5, move)


def run(
    frames: FloatArray,
    fps: float,
    tracking: np.ndarray | None = None,
    rec: GestureRecogniser | None = None,
    t0: float = 0.0,
) -> list[GestureEvent]:
    rec = rec or GestureRecogniser(fps=fps)
    events: list[GestureEvent] = []
    for i, pose in enumerate(frames):
        state = None if tracking is None else tracking[i]
        events += rec.update(pose, state, t0 + i / fps)
    return events


def run_with(
    rec: GestureRecogniser, frames: FloatArray, stamps: list[np.float32]
) -> list[GestureEvent]:
    return [e for pose, t in zip(frames, stamps, strict=True) for e in rec.update(pose, None, t)]


def names(events: list[GestureEvent]) -> list[str]:
    return [e.name for e in events]


# --- each gesture once, at 15 and 30 fps, for different bodies and distances -------------------

BODIES = [(1.0, 2.5, 0.0), (0.8, 1.8, 0.3), (1.2, 3.5, -0.4)]


@pytest.mark.parametrize("fps", FPS_CHOICES)
@pytest.mark.parametrize(("size", "distance", "lateral"), BODIES)
def test_one_clap(fps: float, size: float, distance: float, lateral: float) -> None:
    base = standing_pose(size, distance, lateral)
    events = run(clap_motion(base, fps, (1.0,)), fps)
    assert names(events) == ["clap"]
    assert abs(events[0].timestamp - 1.0) <= 0.15
    assert events[0].value is None and events[0].detail["distance_m"] < 0.2 * size
    # The closing began 0.12 s before the contact (the hands 1.4 S apart then 0.1 S).
    assert 0.0 < events[0].timestamp - events[0].detail["apart_timestamp"] <= 0.15


@pytest.mark.parametrize("fps", FPS_CHOICES)
@pytest.mark.parametrize(("size", "distance", "lateral"), BODIES)
def test_hand_raised_once(fps: float, size: float, distance: float, lateral: float) -> None:
    events = run(raise_motion(standing_pose(size, distance, lateral), fps), fps)
    assert names(events) == ["hand_raised"]
    # Above the head from about t = 0.85 s; held 0.8 s.
    assert 1.5 <= events[0].timestamp <= 1.9


def test_hand_raised_briefly_is_not_held() -> None:
    assert run(raise_motion(standing_pose(), 30.0, hold=0.2), 30.0) == []


@pytest.mark.parametrize("fps", FPS_CHOICES)
@pytest.mark.parametrize(("size", "distance", "lateral"), BODIES)
@pytest.mark.parametrize("first", [1.0, -1.0])
def test_wave_once_with_direction(
    fps: float, size: float, distance: float, lateral: float, first: float
) -> None:
    events = run(wave_motion(standing_pose(size, distance, lateral), fps, first=first), fps)
    assert names(events) == ["wave"]
    assert events[0].value == first
    assert events[0].detail["strokes"] >= 3


def test_one_back_and_forth_is_not_a_wave() -> None:
    assert run(wave_motion(standing_pose(), 30.0, cycles=0.5), 30.0) == []


@pytest.mark.parametrize("fps", FPS_CHOICES)
@pytest.mark.parametrize(("size", "distance", "lateral"), BODIES)
def test_zoom_reports_the_distance_ratio(
    fps: float, size: float, distance: float, lateral: float
) -> None:
    events = run(zoom_motion(standing_pose(size, distance, lateral), fps), fps)
    assert set(names(events)) == {"zoom"}
    assert all(e.timestamp >= 1.6 for e in events)  # engaged after 0.5 s held still
    spread = [e for e in events if e.timestamp < 3.2]
    ratios = [e.value for e in spread]
    assert ratios == sorted(ratios)  # spreading the hands only ever zooms in
    assert ratios[-1] == pytest.approx(2.0 / 0.8, rel=0.1)  # 0.8 → 2.0 shoulder widths
    assert 8 <= len(spread) <= 16  # one per 0.1 of ratio change, not one per frame
    width = size * 0.36
    assert spread[-1].detail["distance_m"] == pytest.approx(2.0 * width, rel=0.1)
    # Dropping the hands (they move away together) ends the zoom within one more event.
    assert len(events) - len(spread) <= 1


def test_zoom_in_and_out() -> None:
    events = run(zoom_motion(standing_pose(), 30.0, start=1.6, end=0.8), 30.0)
    assert set(names(events)) == {"zoom"}
    assert events[-1].value == pytest.approx(0.5, abs=0.06)


@pytest.mark.parametrize("fps", FPS_CHOICES)
@pytest.mark.parametrize(("size", "distance", "lateral"), BODIES)
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_rotate_counts_turns(
    fps: float, size: float, distance: float, lateral: float, direction: float
) -> None:
    events = run(
        rotate_motion(standing_pose(size, distance, lateral), fps, turns=2.6, direction=direction),
        fps,
    )
    assert names(events) == ["rotate", "rotate"]  # one per full turn
    for e in events:
        assert e.value is not None and np.sign(e.value) == direction
        assert 360.0 <= abs(e.value) < 400.0


def test_rotate_back_and_forth_does_not_add_up() -> None:
    """0.9 turn forward, 0.5 back, three times over (1.7 turns net, at one turn per second):
    no full turn in one direction, so no event, since each reversal clears the sum."""
    fps = 30.0
    base = standing_pose()
    ax = frame_of(base)
    w = float(ax["width"])
    centre = base[I["ShoulderRight"]] + ax["right"] * 0.6 * w
    turns_at = [0.0, 0.9, 0.4, 1.3, 0.8, 1.7]  # at 0, 0.9, 1.4, 2.3, 2.8, 3.7 s
    times = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(turns_at)))])

    def move(pose: FloatArray, t: float) -> None:
        angle = -math.pi / 2 + 2 * math.pi * float(np.interp(t, times, turns_at))
        hand = centre + 0.8 * w * (math.cos(angle) * ax["right"] + math.sin(angle) * ax["up"])
        place_arm(pose, "Right", hand)

    assert run(animate(base, fps, 4.0, move), fps) == []


# --- debounce, refractory period ------------------------------------------------------------


@pytest.mark.parametrize("fps", FPS_CHOICES)
def test_a_burst_of_claps_is_one_clap(fps: float) -> None:
    events = run(clap_motion(standing_pose(), fps, (1.0, 1.5, 2.0, 2.5)), fps)
    assert names(events) == ["clap"]
    assert abs(events[0].timestamp - 1.0) <= 0.15


@pytest.mark.parametrize("fps", FPS_CHOICES)
def test_claps_further_apart_than_the_refractory_period_count(fps: float) -> None:
    events = run(clap_motion(standing_pose(), fps, (1.0, 3.0, 6.0)), fps)
    assert names(events) == ["clap"] * 3
    refractory = GestureThresholds().clap_refractory_s
    custom = run(
        clap_motion(standing_pose(), fps, (1.0, 3.0, 6.0)),
        fps,
        rec=GestureRecogniser(fps, clap_refractory_s=2.5),
    )
    assert refractory < 2.0 and names(custom) == ["clap", "clap"]  # 3.0 falls in 1.0 + 2.5


def test_hands_held_together_is_not_a_clap() -> None:
    """Hands brought together slowly (more than clap_max_approach_s) and kept there."""
    base = standing_pose()
    ax = frame_of(base)
    w = float(ax["width"])
    centre = base[I["ShoulderCenter"]] + ax["forward"] * 0.9 * w - ax["up"] * 0.6 * w

    def move(pose: FloatArray, t: float) -> None:
        for side, sign in (("Left", -1.0), ("Right", 1.0)):
            far = centre + sign * ax["right"] * 0.6 * w
            near = centre + sign * ax["right"] * 0.05 * w
            place_arm(pose, side, lerp(far, near, (t - 0.5) / 2.0))

    assert "clap" not in names(run(animate(base, 30.0, 4.0, move), 30.0))  # (it zooms)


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
