"""The three reliability cues and their combination."""

from __future__ import annotations

import numpy as np

from motion import skeleton
from worker.correction.frames import CHILD_IDX, PARENT_IDX, bone_lengths
from worker.correction.reliability import (
    BoneLengthTracker,
    ReliabilityConfig,
    ReliabilityEstimator,
)

ALL = np.ones(20, dtype=bool)
TRACKED = np.full(20, 2)
HAND = skeleton.INDEX["HandRight"]


def _reference(pose: np.ndarray) -> np.ndarray:
    return np.asarray(bone_lengths(pose[None])[0])


def test_tracking_state_sets_the_ceiling_and_missing_is_zero() -> None:
    est = ReliabilityEstimator(ReliabilityConfig(inferred=0.3))
    pose = skeleton.rest_pose()
    states = TRACKED.copy()
    states[3] = 1
    present = ALL.copy()
    present[4] = False
    r = est(pose, present, states, 0.0, _reference(pose))
    assert r[0] == 1.0 and r[3] == 0.3 and r[4] == 0.0


def test_a_fast_reversal_is_unreliable_but_jitter_at_rest_is_not() -> None:
    pose = skeleton.rest_pose()
    ref = _reference(pose)
    est = ReliabilityEstimator()
    step = np.zeros((20, 3))
    step[HAND] = [5.0, 0, 0]  # 5 cm per frame at 30 fps = 150 cm/s
    for t, p in enumerate((pose, pose + step, pose)):  # out and straight back
        r = est(p, ALL, TRACKED, t / 30, ref)
    assert r[HAND] < 0.6
    est = ReliabilityEstimator()
    tiny = step * 0.05  # 0.25 cm per frame: sensor jitter
    for t, p in enumerate((pose, pose + tiny, pose)):
        r = est(p, ALL, TRACKED, t / 30, ref)
    assert r[HAND] > 0.99


def test_the_jump_back_at_reacquisition_is_not_abnormal_behaviour() -> None:
    pose = skeleton.rest_pose()
    ref = _reference(pose)
    step = np.zeros((20, 3))
    step[HAND] = [5.0, 0, 0]
    inferred = TRACKED.copy()
    inferred[HAND] = 1
    frames = ((pose, TRACKED), (pose + step, inferred), (pose, TRACKED))  # hidden, then seen
    for skip, expected in ((True, 1.0), (False, 0.6)):
        est = ReliabilityEstimator(ReliabilityConfig(skip_state_changes=skip))
        for t, (p, states) in enumerate(frames):
            r = est(p, ALL, states, t / 30, ref)
        assert (r[HAND] == expected) if skip else (r[HAND] < expected)


def test_a_stretched_bone_lowers_both_its_joints() -> None:
    pose = skeleton.rest_pose()
    ref = _reference(pose)
    stretched = pose.copy()
    stretched[HAND] += (pose[HAND] - pose[skeleton.INDEX["WristRight"]]) * 0.5
    r = ReliabilityEstimator()(stretched, ALL, TRACKED, 0.0, ref)
    assert r[HAND] < 0.7 and r[skeleton.INDEX["WristRight"]] < 0.7
    assert r[skeleton.INDEX["Head"]] == 1.0


def test_a_bone_to_an_inferred_joint_is_that_joint_s_fault() -> None:
    pose = skeleton.rest_pose()
    ref = _reference(pose)
    stretched = pose.copy()
    stretched[HAND] += (pose[HAND] - pose[skeleton.INDEX["WristRight"]]) * 0.5
    states = TRACKED.copy()
    states[HAND] = 1  # the sensor lost the hand: the stretched forearm is the hand's fault
    wrist = skeleton.INDEX["WristRight"]
    r = ReliabilityEstimator()(stretched, ALL, states, 0.0, ref)
    assert r[wrist] == 1.0 and r[HAND] < 0.1
    blamed = ReliabilityEstimator(ReliabilityConfig(blame_less_trusted=False))
    assert blamed(stretched, ALL, states, 0.0, ref)[wrist] < 0.7


def test_the_length_tolerance_has_an_absolute_floor_for_short_bones() -> None:
    pose = skeleton.rest_pose()
    ref = _reference(pose)
    hip = skeleton.INDEX["HipLeft"]
    moved = pose.copy()
    # 1 cm along the short HipCenter-HipLeft bone: the sensor's noise, not a broken bone.
    centre = pose[skeleton.INDEX["HipCenter"]]
    moved[hip] += (pose[hip] - centre) / np.linalg.norm(pose[hip] - centre)
    relative = ReliabilityEstimator()(moved, ALL, TRACKED, 0.0, ref)
    floored = ReliabilityEstimator(ReliabilityConfig(length_noise_cm=1.13))(
        moved, ALL, TRACKED, 0.0, ref
    )
    assert relative[hip] < 0.65 and floored[hip] > 0.75


def test_bone_length_tracker_pools_left_and_right_and_rejects_outliers() -> None:
    tracker = BoneLengthTracker(warmup=3)
    pose = skeleton.rest_pose()
    lengths = _reference(pose)
    for _ in range(5):
        tracker.update(lengths, np.ones(19, dtype=bool))
    np.testing.assert_allclose(tracker.lengths(), lengths)
    wild = lengths * 2.0
    tracker.update(wild, np.ones(19, dtype=bool))
    np.testing.assert_allclose(tracker.lengths(), lengths)
    fresh = BoneLengthTracker()
    only_left = np.array([skeleton.JOINTS[c].endswith("Left") for c in CHILD_IDX])
    fresh.update(lengths * 1.1, only_left)
    right = [b for b, c in enumerate(CHILD_IDX) if skeleton.JOINTS[c].endswith("Right")]
    np.testing.assert_allclose(fresh.reference()[right], lengths[right] * 1.1)
    assert PARENT_IDX.shape == (19,)
