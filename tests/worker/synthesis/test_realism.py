"""Realism measures of ``mocap eval synthesis`` on generated walks and constructed sequences."""

from __future__ import annotations

import numpy as np

from motion.clip import BvhClip
from worker.synthesis.evaluation import dtw_sequence
from worker.synthesis.realism import (
    copied_stretches,
    longest_copied_stretch,
    median_step,
    root_speed,
    takes_vs_takes,
    two_sample_accuracy,
    windows,
    within,
)
from worker.synthesis.representation import build_structure


def _scaled_root_path(clip: BvhClip, factor: float) -> BvhClip:
    """``clip`` with the root's horizontal position channels scaled by ``factor``."""
    values = clip.values.copy()
    root = clip.joints[0]
    cols = clip.channel_slices()[0]
    for axis in ("X", "Z"):
        k = cols.start + root.channels.index(f"{axis}position")
        values[:, k] = values[0, k] + factor * (values[:, k] - values[0, k])
    return BvhClip(joints=clip.joints, values=values, frame_time=clip.frame_time)


def test_root_speed_scales_with_the_path(walk_clips: list[BvhClip]) -> None:
    s = build_structure(walk_clips, [f"c{i}" for i in range(len(walk_clips))])
    v = root_speed(walk_clips[0], s)
    assert 30.0 < v < 300.0  # a walk, cm/s
    assert np.isclose(root_speed(_scaled_root_path(walk_clips[0], 2.0), s), 2.0 * v, rtol=0.05)


def test_within_counts_the_widened_range() -> None:
    assert within([100.0, 104.0, 96.0, 106.0, 94.0], 100.0, 100.0, 0.05) == 0.6


def _smooth_process(rng: np.random.Generator, n: int, d: int, amplitude: float) -> np.ndarray:
    t = np.arange(n)[:, None] / 15.0
    phase = rng.uniform(0, 2 * np.pi, d)
    freq = rng.uniform(0.8, 1.2, d)
    return amplitude * np.sin(2 * np.pi * freq * t + phase) + 0.05 * rng.standard_normal((n, d))


def test_longest_copied_stretch_finds_the_copied_piece() -> None:
    rng = np.random.default_rng(0)
    takes = [_smooth_process(rng, 120, 6, 1.0) + 5.0 * k for k in range(3)]
    tol = 0.5 * median_step(takes)
    assert tol > 0
    piece = np.concatenate([takes[1][10:40], takes[2][50:60]])  # 30 frames, then 10
    assert longest_copied_stretch(piece, takes, tol) == 30
    far = takes[0] + 10.0 * tol
    assert longest_copied_stretch(far, takes, tol) == 0
    of_variants, of_takes = copied_stretches([piece], takes, tol)
    assert of_variants == [30]
    assert len(of_takes) == 3 and max(of_takes) < 30  # the takes are apart from each other


def test_windows_hold_poses_and_velocities() -> None:
    seq = np.arange(40, dtype=np.float64)[:, None] * np.ones((1, 2))
    w = windows(seq, 15.0, 1.0)
    assert w.shape == (4, 2 * 15 * 2)  # 39 frames with a velocity, windows of 15, step 7
    np.testing.assert_allclose(w[0, 30:], 15.0)  # velocity: one unit a frame at 15 fps
    assert windows(seq[:10], 15.0, 1.0).shape[0] == 0


def test_two_sample_test_tells_different_motions_apart_and_not_alike() -> None:
    rng = np.random.default_rng(1)
    real = [_smooth_process(rng, 90, 4, 1.0) for _ in range(8)]
    alike = [_smooth_process(rng, 90, 4, 1.0) for _ in range(8)]
    damped = [_smooth_process(rng, 90, 4, 0.5) for _ in range(8)]
    same = two_sample_accuracy(real, alike, 15.0)
    other = two_sample_accuracy(real, damped, 15.0)
    assert same["accuracy"] < 0.75
    assert other["accuracy"] > 0.9
    assert other["windows_real"] == other["windows_other"] == 8 * 11  # 89 frames, step 7
    halves = takes_vs_takes(real + alike, 15.0)
    assert halves["accuracy"] < 0.75


def test_two_sample_test_is_not_pulled_to_chance_by_a_longer_set() -> None:
    # The same offset motion as eight short clips and as eight clips eight times as long: the
    # long set's windows outnumber the real ones 8 to 1; trained unweighted, both classifiers
    # leaned towards it and scored 0.60 (against 0.91 for the short set).
    rng = np.random.default_rng(3)
    real = [_smooth_process(rng, 90, 4, 1.0) for _ in range(8)]
    short = [_smooth_process(rng, 90, 4, 1.0) + 0.1 for _ in range(8)]
    long = [_smooth_process(rng, 720, 4, 1.0) + 0.1 for _ in range(8)]
    assert two_sample_accuracy(real, short, 15.0)["accuracy"] > 0.85
    r = two_sample_accuracy(real, long, 15.0)
    assert r["windows_other"] > 7 * r["windows_real"]
    assert r["accuracy"] > 0.68


def test_realism_measures_on_generated_walks(walk_clips: list[BvhClip]) -> None:
    from worker.synthesis.baselines import perlin_variant
    from worker.synthesis.evaluation import realism_measures

    s = build_structure(walk_clips, [f"c{i}" for i in range(len(walk_clips))])
    rng = np.random.default_rng(2)
    perlin = [perlin_variant(c, rng) for c in walk_clips]
    slow = [_scaled_root_path(c, 0.5) for c in walk_clips]
    seqs = [dtw_sequence(c) for c in walk_clips]
    r = realism_measures(
        walk_clips, slow, perlin, seqs, [dtw_sequence(c) for c in slow],
        [dtw_sequence(c) for c in perlin], s,
    )  # fmt: skip
    speeds = r["root_speed_cm_s"]
    assert speeds["share_in_range"] < 1.0  # half the pace of the takes
    full = [root_speed(c, s) for c in walk_clips]
    np.testing.assert_allclose(np.asarray(speeds["variants"]) * 2.0, full, rtol=0.05)
    assert np.isclose(r["jerk_ratio"]["training"]["mean"], 1.0)
    assert r["pca1_std_ratio"]["training"]["min"] <= 1.0 <= r["pca1_std_ratio"]["training"]["max"]
    copies = r["longest_copied_stretch"]
    assert len(copies["variants"]) == len(walk_clips) and copies["tolerance"] > 0
    for key in ("variants", "perlin", "takes_vs_takes"):
        assert 0.0 <= r["two_sample"][key]["accuracy"] <= 1.0
