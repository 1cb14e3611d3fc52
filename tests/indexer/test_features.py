"""Per-frame features: the root velocity that holds across sensors (indexer/features.py)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from indexer.features import LEGACY_VELOCITY, FrameFeatures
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
