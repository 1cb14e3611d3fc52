"""Body frame, retargeting, features and missing joints."""

from __future__ import annotations

import numpy as np

from motion import skeleton
from worker.correction.frames import (
    CANONICAL_LENGTHS,
    N_FEATURES,
    N_VIEW,
    STATE_SCALE_CM,
    VIEW_SCALE_CM,
    bone_lengths,
    features,
    from_body,
    missing_mask,
    prior_states,
    retarget,
    sensor_direction,
    to_body,
    with_lengths,
)


def _pose(rng: np.random.Generator, n: int = 5) -> np.ndarray:
    rest = skeleton.rest_pose()
    return rest[None] * rng.uniform(0.8, 1.2) + rng.normal(0, 3, (n, 20, 3)) + [10, 90, 250]


def test_body_frame_round_trips_and_faces_forward() -> None:
    rng = np.random.default_rng(0)
    pose = _pose(rng)
    turned = pose.copy()
    turned[..., [0, 2]] = pose[..., [2, 0]] * [1, -1]  # a quarter turn about +Y
    body, yaw, root = to_body(turned)
    np.testing.assert_allclose(from_body(body, yaw, root), turned, atol=1e-9)
    np.testing.assert_allclose(body[:, skeleton.ROOT], 0.0, atol=1e-9)
    i = skeleton.INDEX
    across = body[:, i["ShoulderLeft"]] - body[:, i["ShoulderRight"]]
    across += body[:, i["HipLeft"]] - body[:, i["HipRight"]]
    assert np.all(np.abs(across[:, 2]) < 1e-6) and np.all(across[:, 0] > 0)


def test_retarget_sets_canonical_lengths_and_keeps_directions() -> None:
    pose = _pose(np.random.default_rng(1))
    out = retarget(pose)
    np.testing.assert_allclose(bone_lengths(out), np.broadcast_to(CANONICAL_LENGTHS, (5, 19)))
    longer = with_lengths(pose, CANONICAL_LENGTHS * 2)
    np.testing.assert_allclose(bone_lengths(longer), 2 * bone_lengths(out))


def test_features_hold_the_joint_its_neighbours_and_their_states() -> None:
    pose = retarget(_pose(np.random.default_rng(2), 1))
    states = np.full((1, 20), 2)
    states[0, skeleton.INDEX["ElbowRight"]] = 1
    f = features(pose, states)
    assert f.shape == (1, 20, N_FEATURES)
    hand = f[0, skeleton.INDEX["HandRight"]]
    np.testing.assert_allclose(hand[:3], pose[0, skeleton.INDEX["HandRight"]])
    np.testing.assert_allclose(hand[4:7], pose[0, skeleton.INDEX["WristRight"]])
    assert hand[8:-N_VIEW].sum() == 0.0  # the hand has one neighbour, the rest is padding
    np.testing.assert_allclose(hand[-N_VIEW:], [0.0, VIEW_SCALE_CM])  # sensor straight ahead
    wrist = f[0, skeleton.INDEX["WristRight"]]
    assert wrist[3] == 0.0 and wrist[7] == STATE_SCALE_CM / 2  # tracked wrist, inferred elbow


def test_the_prior_reads_a_filled_missing_joint_as_inferred() -> None:
    states = np.array([[2, 1, 0, 2]])
    missing = np.array([[False, False, True, True]])
    np.testing.assert_array_equal(prior_states(states, missing), [[2, 1, 1, 1]])


def test_missing_mask_flags_nan_zero_and_not_tracked() -> None:
    pos = np.ones((1, 20, 3))
    pos[0, 3] = np.nan
    pos[0, 4] = 0.0
    states = np.full((1, 20), 2)
    states[0, 5] = 0
    states[0, 6] = 1
    mask = missing_mask(pos, states)
    assert sorted(np.flatnonzero(mask[0])) == [3, 4, 5]


def test_sensor_direction_is_in_the_body_frame() -> None:
    # A performer 2 m in front of the sensor, facing it (yaw pi): the sensor is straight ahead.
    root = np.array([[0.0, 0.0, 200.0]])
    np.testing.assert_allclose(sensor_direction(np.array([np.pi]), root), [[0.0, 1.0]], atol=1e-12)
    # Turned a quarter turn (yaw pi/2): the sensor is to one side.
    side = sensor_direction(np.array([np.pi / 2]), root)
    assert abs(side[0, 1]) < 1e-12 and abs(abs(side[0, 0]) - 1.0) < 1e-12
