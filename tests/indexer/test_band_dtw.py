"""Banded DTW against brute force, and its band semantics."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from indexer.band_dtw import SequenceStore, Subsequence, band_dtw


def _full_dtw(a: np.ndarray, b: np.ndarray) -> float:
    n, m = len(a), len(b)
    D = np.full((n + 1, m + 1), np.inf)
    D[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            cost = np.linalg.norm(a[i - 1] - b[j - 1])
            D[i, j] = cost + min(D[i - 1, j - 1], D[i - 1, j], D[i, j - 1])
    return float(D[n, m] / (n + m))


@pytest.mark.parametrize(("n", "m"), [(10, 10), (12, 30), (30, 7), (3, 40)])
def test_a_wide_band_is_full_dtw(n: int, m: int) -> None:
    rng = np.random.default_rng(n * 100 + m)
    a, b = rng.normal(size=(n, 4)), rng.normal(size=(m, 4))
    assert band_dtw(a, b, 1000) == pytest.approx(_full_dtw(a, b))


def test_narrowing_the_band_never_lowers_the_distance_and_stays_finite() -> None:
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(20, 3)), rng.normal(size=(90, 3))
    values = [band_dtw(a, b, w) for w in (0, 1, 2, 4, 8, 100)]
    assert all(np.isfinite(values))
    assert all(x >= y - 1e-12 for x, y in itertools.pairwise(values))


def test_identity_is_zero_and_time_scaled_copies_are_close() -> None:
    t = np.linspace(0, 2 * np.pi, 40)
    a = np.stack([np.sin(t), np.cos(t)], axis=1)
    slow = np.stack(
        [np.sin(np.linspace(0, 2 * np.pi, 60)), np.cos(np.linspace(0, 2 * np.pi, 60))], axis=1
    )
    other = np.stack([np.sin(3 * t), np.cos(2 * t)], axis=1)
    assert band_dtw(a, a, 0) == 0.0
    assert band_dtw(a, slow, 2) < 0.1 < band_dtw(a, other, 2)


def test_the_store_agrees_with_pairwise_calls() -> None:
    rng = np.random.default_rng(2)
    seqs = [rng.normal(size=(int(rng.integers(5, 40)), 6)) for _ in range(12)]
    store = SequenceStore(seqs)
    q = rng.normal(size=(17, 6))
    expected = [band_dtw(q, s, 3) for s in seqs]
    np.testing.assert_allclose(store.distances(q, None, 3), expected)
    rows = np.array([5, 1, 7], dtype=np.int64)
    np.testing.assert_allclose(store.distances(q, rows, 3), [expected[r] for r in rows])


def test_bad_shapes_are_refused() -> None:
    with pytest.raises(ValueError):
        band_dtw(np.zeros((3, 2)), np.zeros((3, 3)), 1)
    with pytest.raises(ValueError):
        band_dtw(np.zeros((0, 2)), np.zeros((3, 2)), 1)
    with pytest.raises(ValueError):
        SequenceStore([np.zeros((4, 2))]).distances(np.zeros((3, 5)), None, 1)


def _stretches(a: np.ndarray, b: np.ndarray, sub: Subsequence, window: int) -> list[float]:
    """Brute force: DTW against every stretch the kernel compares."""
    _, length, hop = sub.frames(len(a))
    starts = list(range(0, len(b) - length + 1, hop))
    if starts[-1] != len(b) - length:
        starts.append(len(b) - length)
    return [band_dtw(a, b[s : s + length], window) for s in starts]


@pytest.mark.parametrize("reduce", ["min", "mean"])
def test_a_long_sequence_is_compared_by_its_stretches(reduce: str) -> None:
    rng = np.random.default_rng(7)
    a, long, short = rng.normal(size=(12, 3)), rng.normal(size=(50, 3)), rng.normal(size=(15, 3))
    sub = Subsequence(ratio=1.5, hop=5, reduce=reduce)  # type: ignore[arg-type]
    store = SequenceStore([long, short])
    d = store.distances(a, None, 2, subsequence=sub)
    values = _stretches(a, long, sub, 2)
    assert d[0] == pytest.approx(min(values) if reduce == "min" else np.mean(values))
    assert d[1] == pytest.approx(band_dtw(a, short, 2))  # 15 ≤ 1.5 × 12 frames: whole
    np.testing.assert_allclose(
        store.distances(a, None, 2), [band_dtw(a, long, 2), band_dtw(a, short, 2)]
    )


def test_a_query_inside_a_long_take_is_found_there() -> None:
    rng = np.random.default_rng(3)
    take = rng.normal(size=(80, 4))
    query = take[40:56].copy()
    store = SequenceStore([take])
    found = store.distances(query, None, 2, subsequence=Subsequence(ratio=1.5, hop=8))[0]
    assert found == pytest.approx(0.0, abs=1e-12)
    assert store.distances(query, None, 2)[0] > 0.5  # stretched whole, it matches nothing


def test_at_most_so_many_stretches_are_compared() -> None:
    rng = np.random.default_rng(11)
    a, long = rng.normal(size=(10, 3)), rng.normal(size=(100, 3))
    sub = Subsequence(ratio=1.5, hop=2, reduce="mean", most=3)
    # 90 frames of starts, 3 stretches: the hop widens to 45 (starts 0, 45, 90)
    expected = np.mean([band_dtw(a, long[s : s + 10], 2) for s in (0, 45, 90)])
    assert SequenceStore([long]).distances(a, None, 2, subsequence=sub)[0] == pytest.approx(
        expected
    )


def test_warm_up_compiles_the_kernels_it_will_serve() -> None:
    from indexer.band_dtw import _band_dtw_many, warm_up

    warm_up()
    assert len(_band_dtw_many.signatures) >= 2  # the float32 (mapped) and float64 stores
