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


def _library(seed: int, count: int, dims: int) -> list[np.ndarray]:
    """Random walks of 5–90 frames: some near a common motion, most not."""
    rng = np.random.default_rng(seed)
    base = np.cumsum(rng.normal(size=(30, dims)), axis=0)
    out = []
    for i in range(count):
        n = int(rng.integers(5, 90))
        if i % 4 == 0:
            idx = np.linspace(0, 29, n)
            out.append(base[np.round(idx).astype(int)] + rng.normal(scale=0.3, size=(n, dims)))
        else:
            out.append(np.cumsum(rng.normal(size=(n, dims)), axis=0))
    return out


def _check_top(full: np.ndarray, kept: np.ndarray, penalty: np.ndarray, keep: int) -> None:
    """The kept run ranks the same top ``keep`` (values and order, ties included); every
    other value is a lower bound of its distance above the ``keep``-th best."""
    order_full = np.argsort(full + penalty, kind="stable")[:keep]
    order_kept = np.argsort(kept + penalty, kind="stable")[:keep]
    np.testing.assert_array_equal(order_kept, order_full)
    np.testing.assert_array_equal(kept[order_full], full[order_full])
    kth = (full + penalty)[order_full[-1]]
    others = np.setdiff1d(np.arange(full.size), order_full)
    assert (kept[others] <= full[others] + 1e-12).all()
    assert (kept[others] + penalty[others] >= kth).all()


@pytest.mark.parametrize("squared", [True, False])
@pytest.mark.parametrize("sub", [None, "min", "mean"])
def test_keeping_the_best_ranks_them_exactly_and_abandons_the_rest(
    squared: bool, sub: str | None
) -> None:
    seqs = _library(5, 400, 4)
    store = SequenceStore(seqs)
    query = seqs[0][::2][:20].copy()
    subsequence = None if sub is None else Subsequence(ratio=2.0, hop=4, reduce=sub, most=4)  # type: ignore[arg-type]
    rng = np.random.default_rng(1)
    rows = rng.permutation(len(seqs)).astype(np.int64)
    lengths = np.array([len(s) for s in seqs])[rows]
    penalty = np.where(lengths < 8, 1e6, 0.0)  # a duration gate
    full = store.distances(query, rows, 3, squared=squared, subsequence=subsequence)
    for keep in (1, 20, 100):
        kept = store.distances(
            query, rows, 3, squared=squared, subsequence=subsequence, keep=keep, penalty=penalty
        )
        _check_top(full, kept, penalty, keep)
    abandoned = store.distances(query, rows, 3, squared=squared, subsequence=subsequence, keep=5)
    assert (abandoned < full - 1e-9).sum() > 100  # most comparisons were cut short


def test_keeping_the_best_with_weighted_extended_steps() -> None:
    seqs = _library(8, 300, 5)
    store = SequenceStore(seqs)
    rng = np.random.default_rng(2)
    basis = rng.normal(size=(5, 3))
    query = np.concatenate([seqs[4][:25], seqs[4][:25] @ basis], axis=1)
    weights = np.concatenate([np.ones((25, 5)), -rng.uniform(0, 0.9, size=(25, 3))], axis=1)
    rows = np.arange(len(seqs), dtype=np.int64)
    kw = {"squared": True, "weights": weights, "basis": basis}
    full = store.distances_extended(query, rows, 2, **kw)  # type: ignore[arg-type]
    kept = store.distances_extended(query, rows, 2, keep=10, **kw)  # type: ignore[arg-type]
    _check_top(full, kept, np.zeros(len(seqs)), 10)


def test_keep_best_takes_the_rows_in_order_and_checks_the_penalty() -> None:
    from indexer.band_dtw import keep_best

    calls: list[tuple[int, bool]] = []

    def kernel(rows: np.ndarray, limits: np.ndarray) -> np.ndarray:
        calls.append((len(rows), limits.size > 0))
        return rows.astype(np.float64)

    rows = np.arange(300, dtype=np.int64)
    np.testing.assert_array_equal(keep_best(kernel, rows, 10), rows)
    assert calls[0] == (64, False) and all(bounded for _, bounded in calls[1:])
    assert sum(n for n, _ in calls) == 300
    with pytest.raises(ValueError, match="penalty"):
        keep_best(kernel, rows, 10, np.zeros(3))
