"""Perlin baseline, foot-contact clean-up and the sliding measure."""

from __future__ import annotations

import numpy as np

from motion.clip import BvhClip
from worker.synthesis.baselines import fractal_noise, perlin_variant
from worker.synthesis.footcontact import foot_slide, two_bone_ik


def test_perlin_noise_is_bounded_continuous_and_seeded() -> None:
    t = np.linspace(0, 5, 500)
    a = fractal_noise(t, np.random.default_rng(0))
    b = fractal_noise(t, np.random.default_rng(0))
    np.testing.assert_array_equal(a, b)
    assert np.abs(a).max() <= 1.0 + 1e-9 and np.abs(a).max() > 0.1
    assert np.abs(np.diff(a)).max() < 0.2  # continuous at this sampling


def test_perlin_variant_changes_only_non_root_rotations(walk_clips: list[BvhClip]) -> None:
    clip = walk_clips[0]
    noisy = perlin_variant(clip, np.random.default_rng(1))
    diff = np.abs(noisy.values - clip.values).max(axis=0)
    root = clip.channel_slices()[0]
    assert np.all(diff[root] == 0)
    assert 1.0 < diff.max() <= 5.0 + 1e-9


def test_two_bone_ik_reaches_a_reachable_target() -> None:
    hip = np.array([[0.0, 90.0, 0.0]])
    knee = np.array([[0.0, 50.0, 5.0]])
    ankle = np.array([[0.0, 10.0, 0.0]])
    target = np.array([[10.0, 12.0, 8.0]])
    r1, r2 = two_bone_ik(hip, knee, ankle, target)
    new_knee = hip + (r1[0] @ (knee - hip)[0])
    new_ankle = new_knee + (r2[0] @ r1[0] @ (ankle - knee)[0])
    np.testing.assert_allclose(new_ankle, target, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(new_knee - hip), np.linalg.norm(knee - hip))


def test_foot_slide_counts_only_planted_frames() -> None:
    t = np.arange(60)
    planted = np.zeros((60, 1, 3))
    planted[:, 0, 1] = np.where(t % 20 < 10, 0.0, 15.0)
    planted[:, 0, 0] = np.where(t % 20 < 10, 0.0, t * 3.0)
    speed, count = foot_slide(planted, 30.0)
    assert count > 0 and speed < 1e-9
    sliding = planted.copy()
    sliding[:, 0, 0] = t * 1.0  # 30 cm/s everywhere
    assert foot_slide(sliding, 30.0)[0] > 29.0
