"""Per-frame features: the root velocity that holds across sensors (indexer/features.py)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from indexer.features import LEG_COLUMNS, LEG_JOINTS, LEGACY_VELOCITY, FrameFeatures
from motion import skeleton
from motion.normalise import NormalisedMotion
from motion.pipeline import read_normalised
from motion.sample_data import generate_library


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> NormalisedMotion:
    out = tmp_path_factory.mktemp("lib")
    clips = generate_library(Path(out), clips_per_class=1, seed=3)
    path = next(c.path for c in clips if c.label == "walk")
    return read_normalised(path, mode="clip")


def _turned(motion: NormalisedMotion, angle: float) -> NormalisedMotion:
    """The same body motion travelling in a direction turned by ``angle`` about +Y."""
    c, s = np.cos(angle), np.sin(angle)
    r = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return dataclasses.replace(motion, root_trajectory=motion.root_trajectory @ r.T)


def _slowed(motion: NormalisedMotion, factor: float) -> NormalisedMotion:
    return dataclasses.replace(motion, root_trajectory=motion.root_trajectory / factor)


def test_the_default_velocity_ignores_the_direction_of_travel(walk: NormalisedMotion) -> None:
    features = FrameFeatures()
    across = features(_turned(walk, np.pi / 2))  # across the camera instead of towards it
    np.testing.assert_allclose(across, features(walk), atol=1e-9)
    clip_frame = FrameFeatures(velocity_frame="clip")
    assert np.abs(clip_frame(_turned(walk, np.pi / 2)) - clip_frame(walk)).max() > 5.0


def test_a_slow_walk_keeps_most_of_the_velocity_feature(walk: NormalisedMotion) -> None:
    step_cm = np.linalg.norm(np.diff(walk.root_trajectory[:, [0, 2]], axis=0), axis=1).mean()
    walking_pace_cm_s = step_cm * walk.fps  # of the motion itself, not a timing
    assert walking_pace_cm_s > 60.0
    features, linear = FrameFeatures(), FrameFeatures(**LEGACY_VELOCITY)  # type: ignore[arg-type]

    def magnitude(f: FrameFeatures, m: NormalisedMotion) -> float:
        return float(np.linalg.norm(f.velocity(m), axis=1).mean())

    # a third of the speed: the saturating feature keeps most of its size, the linear a third
    kept = magnitude(features, _slowed(walk, 3.0)) / magnitude(features, walk)
    assert 0.6 < kept < 1.0
    assert magnitude(linear, _slowed(walk, 3.0)) / magnitude(linear, walk) == pytest.approx(
        1 / 3, rel=1e-6
    )
    assert features.velocity_cap_cm is not None
    assert np.linalg.norm(features.velocity(walk), axis=1).max() <= features.velocity_cap_cm + 1e-9


def test_the_legacy_parameters_are_the_linear_clip_frame_velocity(
    walk: NormalisedMotion,
) -> None:
    legacy = FrameFeatures(**LEGACY_VELOCITY)  # type: ignore[arg-type]
    np.testing.assert_allclose(legacy.velocity(walk), walk.root_velocity() * 0.1)
    assert legacy(walk).shape == (walk.n_frames, 63)


def test_heading_frame_velocity_points_forward_for_a_forward_walk(
    walk: NormalisedMotion,
) -> None:
    v = FrameFeatures(velocity_frame="heading").velocity(walk)
    forward, sideways = np.abs(v[:, 2]).mean(), np.abs(v[:, 0]).mean()
    assert forward > 3 * sideways
    one_frame = dataclasses.replace(
        walk,
        positions=walk.positions[:1],
        root_trajectory=walk.root_trajectory[:1],
        tracking=walk.tracking[:1],
        filled=walk.filled[:1],
        valid=walk.valid[:1],
    )
    assert FrameFeatures().velocity(one_frame).shape == (1, 3)


def _legs_apart(motion: NormalisedMotion, cm: float) -> NormalisedMotion:
    """The same motion with a stance ``cm`` wider: every leg joint moved out sideways."""
    positions = np.array(motion.positions)
    for j in LEG_JOINTS:
        side = 1.0 if skeleton.JOINTS[j].endswith("Left") else -1.0
        positions[:, j, 0] += side * cm / 2
    return dataclasses.replace(motion, positions=positions)


def test_the_centred_stance_ignores_how_wide_the_legs_stand(walk: NormalisedMotion) -> None:
    centred, raw = FrameFeatures(stance_centring=1.0), FrameFeatures()
    wide = _legs_apart(walk, 20.0)
    np.testing.assert_allclose(centred.positions(wide), centred.positions(walk), atol=1e-9)
    assert np.abs(raw.positions(wide) - raw.positions(walk)).max() == pytest.approx(10.0)
    out, flat = centred.positions(walk), raw.positions(walk)
    np.testing.assert_allclose(out[:, LEG_COLUMNS].mean(axis=0), 0.0, atol=1e-9)
    # the legs keep their movement about the stance, the rest of the body is untouched
    np.testing.assert_allclose(np.diff(out, axis=0), np.diff(flat, axis=0), atol=1e-9)
    others = np.setdiff1d(np.arange(60), LEG_COLUMNS)
    np.testing.assert_array_equal(out[:, others], flat[:, others])
    half = FrameFeatures(stance_centring=0.5).positions(walk)
    np.testing.assert_allclose(half, (out + flat) / 2, atol=1e-9)


def test_capped_joint_velocities_are_linear_when_slow_and_bounded_when_fast(
    walk: NormalisedMotion,
) -> None:
    linear = FrameFeatures(joint_velocity_s=0.3).joint_velocities(walk).reshape(-1, 3)
    capped = (
        FrameFeatures(joint_velocity_s=0.3, joint_velocity_cap_cm=5.0)
        .joint_velocities(walk)
        .reshape(-1, 3)
    )
    size = np.linalg.norm(linear, axis=1)
    assert size.max() > 10.0  # the walk's feet move fast enough for the cap to matter
    assert np.linalg.norm(capped, axis=1).max() <= 5.0 + 1e-9
    slow = (size > 0) & (size < 0.5)
    np.testing.assert_allclose(capped[slow], linear[slow], rtol=0.01)


@pytest.mark.parametrize(
    "bad",
    [{"stance_centring": 1.5}, {"stance_centring": -0.1}, {"joint_velocity_cap_cm": 0.0}],
)
def test_meaningless_feature_parameters_are_refused(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=next(iter(bad))):
        FrameFeatures(**bad).validate()  # type: ignore[arg-type]
