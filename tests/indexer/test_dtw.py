"""Length-normalised DTW against a brute-force dynamic programme, resampling and LB_Keogh."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indexer.dtw import (
    StepCost,
    dtw_distance,
    dtw_distances,
    dtw_matrix,
    envelope,
    lb_keogh,
    motion_sequence,
    raw_dtw,
    resample,
)
from motion.mapping import map_to_common
from motion.normalise import NormalisedMotion, normalise
from motion.pipeline import to_points
from motion.sample_data import generate_clip


def brute_dtw(a: np.ndarray, b: np.ndarray, window: int | None, step_cost: str) -> float:
    """The textbook DTW recursion over dtaidistance's band (not length-normalised)."""
    n, m = len(a), len(b)
    cost = np.full((n + 1, m + 1), np.inf)
    cost[0, 0] = 0.0
    for i in range(n):
        for j in range(m):
            if window is not None and not (
                i - max(0, n - m) - window < j < i + max(0, m - n) + window
            ):
                continue
            step = float(np.sum((a[i] - b[j]) ** 2))
            if step_cost == "euclidean":
                step = math.sqrt(step)
            cost[i + 1, j + 1] = step + min(cost[i, j], cost[i, j + 1], cost[i + 1, j])
    total = float(cost[n, m])
    return math.sqrt(total) if step_cost == "squared" else total


def _normalised(label: str, seed: int) -> NormalisedMotion:
    return normalise(map_to_common(to_points(generate_clip(label, np.random.default_rng(seed)))))


def _warp(seq: np.ndarray, strength: float) -> np.ndarray:
    """A smoothly time-warped copy (monotone warp, same start and end, 10 % longer)."""
    n = len(seq)
    u = np.linspace(0.0, 1.0, int(n * 1.1))
    t = (u + strength * np.sin(2 * np.pi * u) / (2 * np.pi)) * (n - 1)
    return np.stack([np.interp(t, np.arange(n), seq[:, d]) for d in range(seq.shape[1])], axis=1)


# --- the distance --------------------------------------------------------------------------------


@pytest.mark.parametrize("step_cost", ["squared", "euclidean"])
def test_identity_is_zero_and_distance_is_symmetric(step_cost: StepCost) -> None:
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(30, 5)), rng.normal(size=(41, 5))
    assert dtw_distance(a, a, step_cost=step_cost) == 0.0
    ab = dtw_distance(a, b, step_cost=step_cost)
    assert ab > 0.0
    assert ab == pytest.approx(dtw_distance(b, a, step_cost=step_cost))


@pytest.mark.parametrize("window", [None, 1, 2, 5])
@pytest.mark.parametrize("step_cost", ["squared", "euclidean"])
@pytest.mark.parametrize(("n", "m"), [(12, 12), (9, 14), (15, 8)])
def test_matches_brute_force_and_length_normalisation(
    n: int, m: int, window: int | None, step_cost: StepCost
) -> None:
    rng = np.random.default_rng(n * 100 + m)
    a, b = rng.normal(size=(n, 3)), rng.normal(size=(m, 3))
    expected = brute_dtw(a, b, window, step_cost)
    assert raw_dtw(a, b, window=window, step_cost=step_cost) == pytest.approx(expected)
    scale = math.sqrt(n + m) if step_cost == "squared" else float(n + m)
    assert dtw_distance(a, b, window=window, step_cost=step_cost) == pytest.approx(expected / scale)


def test_window_one_is_the_euclidean_distance() -> None:
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(20, 4)), rng.normal(size=(20, 4))
    euclid = float(np.linalg.norm(a - b))
    assert raw_dtw(a, b, window=1) == pytest.approx(euclid)
    assert dtw_distance(a, b, window=1) == pytest.approx(euclid / math.sqrt(40))


def test_a_wider_window_never_costs_more() -> None:
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(25, 3)), rng.normal(size=(25, 3))
    costs = [dtw_distance(a, b, window=w) for w in (1, 2, 3, 5, 10, 25)]
    assert all(x >= y - 1e-12 for x, y in itertools.pairwise(costs))
    assert costs[0] > costs[-1]
    assert costs[-1] == pytest.approx(dtw_distance(a, b))  # window ≥ n is no constraint


def test_a_shift_needs_a_window_wide_enough() -> None:
    t = np.arange(40.0)[:, None]
    base, late = np.exp(-(((t - 18.0) / 4.0) ** 2)), np.exp(-(((t - 21.0) / 4.0) ** 2))
    # |i - j| < 4 allows the 3-frame shift; |i - j| < 3 does not.
    assert dtw_distance(base, late, window=4) < 0.01 * dtw_distance(base, late, window=3)


@pytest.mark.parametrize("window", [0, -1, 1.5, True])
def test_bad_windows_are_refused(window: object) -> None:
    a = np.zeros((4, 2))
    with pytest.raises(ValueError, match="window"):
        dtw_distance(a, a, window=window)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("a", "b", "message"),
    [
        (np.zeros((4, 2)), np.zeros((4, 3)), "dims"),
        (np.zeros((0, 2)), np.zeros((4, 2)), "shape"),
        (np.zeros(4), np.zeros(4), "shape"),
        (np.full((3, 2), np.nan), np.zeros((3, 2)), "NaN"),
    ],
)
def test_bad_sequences_are_refused(a: np.ndarray, b: np.ndarray, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        dtw_distance(a, b)


def test_time_warped_copies_are_closer_than_other_motions() -> None:
    walk = motion_sequence(_normalised("walk", 1), target_fps=30.0)
    others = [motion_sequence(_normalised(c, 1), target_fps=30.0) for c in ("squat", "wave")]
    warped = [_warp(walk, s) for s in (0.3, -0.4, 0.6)]
    to_copies = dtw_distances(walk, warped)
    to_others = dtw_distances(walk, others)
    assert to_copies.max() < 0.5 * to_others.min()
    # Warping is what makes them close: frame against frame, the copies are far.
    same_length = [resample(w, len(w), len(walk)) for w in warped]
    lockstep = [dtw_distance(walk, w, window=1) for w in same_length]
    assert min(lockstep) > 2.0 * to_copies.max()


def test_one_against_many_and_the_matrix_agree_with_pairs() -> None:
    rng = np.random.default_rng(3)
    seqs = [rng.normal(size=(int(rng.integers(5, 30)), 4)) for _ in range(7)]
    matrix = dtw_matrix(seqs, window=6)
    for i, s in enumerate(seqs):
        pairs = [dtw_distance(s, t, window=6) for t in seqs]
        np.testing.assert_allclose(matrix[i], pairs, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(dtw_distances(s, seqs, window=6), pairs, rtol=1e-12)
        np.testing.assert_allclose(dtw_distances(s, seqs, window=6, parallel=False), pairs)
    assert np.array_equal(matrix, matrix.T) and not np.diag(matrix).any()
    euclid = dtw_matrix(seqs, step_cost="euclidean")
    assert euclid[1, 2] == pytest.approx(dtw_distance(seqs[1], seqs[2], step_cost="euclidean"))
    assert dtw_distances(seqs[0], []).shape == (0,)
    assert dtw_matrix(seqs[:1]).shape == (1, 1)


# --- resampling ----------------------------------------------------------------------------------


def test_halving_the_rate_of_an_odd_length_takes_every_other_frame() -> None:
    seq = np.random.default_rng(4).normal(size=(31, 3))
    np.testing.assert_array_equal(resample(seq, 30.0, 15.0), seq[::2])


@pytest.mark.parametrize(
    ("n", "fps", "target"), [(50, 30.0, 15.0), (40, 15.0, 30.0), (97, 120.0, 30.0), (10, 30.0, 7.0)]
)
def test_resampling_interpolates_in_time(n: int, fps: float, target: float) -> None:
    t = np.arange(n) / fps
    seq = np.stack([3.0 * t + 1.0, -2.0 * t], axis=1)  # linear in time: interpolation is exact
    out = resample(seq, fps, target)
    assert len(out) == round((n - 1) * target / fps) + 1
    np.testing.assert_allclose(out[[0, -1]], seq[[0, -1]])
    step = np.diff(out[:, 0]) / 3.0  # seconds between output frames
    np.testing.assert_allclose(step, step[0])
    assert abs(1.0 / step[0] - target) <= target / (len(out) - 1) + 1e-9


def test_resampling_at_the_same_rate_is_a_copy() -> None:
    seq = np.ones((5, 2))
    out = resample(seq, 30.0, 30.0)
    np.testing.assert_array_equal(out, seq)
    assert out is not seq
    assert resample(np.ones((1, 2)), 30.0, 15.0).shape == (1, 2)
    with pytest.raises(ValueError, match="fps"):
        resample(seq, 0.0, 15.0)


def test_motion_sequences_of_different_rates_compare_alike() -> None:
    motion, other = _normalised("walk", 2), _normalised("walk", 3)
    native = motion_sequence(motion)
    assert native.shape == (motion.n_frames, 63)
    assert motion_sequence(motion, root_velocity=False).shape == (motion.n_frames, 60)
    rate = motion.fps / 2.0
    half = motion_sequence(motion, target_fps=rate)
    assert len(half) == round((motion.n_frames - 1) / 2) + 1
    # A capture of the same performance at half the rate (sampled half a frame apart at worst)
    # is much closer to the resampled clip than another walk is.
    capture = native[::2]
    to_other = dtw_distance(half, motion_sequence(other, target_fps=rate))
    assert dtw_distance(half, capture) < 0.6 * to_other


# --- LB_Keogh ------------------------------------------------------------------------------------


def test_envelope_against_brute_force() -> None:
    seq = np.random.default_rng(5).normal(size=(12, 2))
    for window in (1, 2, 4, None):
        lower, upper = envelope(seq, window)
        radius = 11 if window is None else window - 1
        for i in range(12):
            part = seq[max(0, i - radius) : i + radius + 1]
            np.testing.assert_array_equal(lower[i], part.min(axis=0))
            np.testing.assert_array_equal(upper[i], part.max(axis=0))


def test_lb_keogh_is_tight_without_warping() -> None:
    rng = np.random.default_rng(6)
    a, b = rng.normal(size=(15, 3)), rng.normal(size=(15, 3))
    assert lb_keogh(a, b, 1) == pytest.approx(raw_dtw(a, b, window=1))
    assert lb_keogh(a, a, 3) == 0.0
    with pytest.raises(ValueError, match="one shape"):
        lb_keogh(a, b[:-1], 2)


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(min_value=2, max_value=12),
    d=st.integers(min_value=1, max_value=4),
    window=st.one_of(st.none(), st.integers(min_value=1, max_value=13)),
    step_cost=st.sampled_from(["squared", "euclidean"]),
    seed=st.integers(min_value=0, max_value=2**32 - 1),
    smooth=st.booleans(),
)
def test_lb_keogh_never_exceeds_dtw(
    n: int, d: int, window: int | None, step_cost: StepCost, seed: int, smooth: bool
) -> None:
    rng = np.random.default_rng(seed)
    q, c = rng.normal(size=(n, d)), rng.normal(size=(n, d))
    if smooth:  # random walks: closer to motion data than white noise
        q, c = np.cumsum(q, axis=0), np.cumsum(c, axis=0)
    exact = brute_dtw(q, c, window, step_cost)
    assert raw_dtw(q, c, window=window, step_cost=step_cost) == pytest.approx(exact)
    assert lb_keogh(q, c, window, step_cost=step_cost) <= exact + 1e-9
