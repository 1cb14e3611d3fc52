"""Batch-OMP: exact recovery, agreement with scikit-learn, stopping rules, degenerate inputs."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.typing import NDArray

from indexer.bench import bench_data, bench_encode, compare_codes
from indexer.omp import batch_omp, codes_to_csr, codes_to_dense, sklearn_omp

FloatArray = NDArray[np.float64]


def unit_dictionary(rng: np.random.Generator, n_features: int, n_atoms: int) -> FloatArray:
    D = rng.standard_normal((n_features, n_atoms))
    return np.asarray(D / np.linalg.norm(D, axis=0), dtype=np.float64)


def reconstruct(D: FloatArray, indices: NDArray[np.int32], coefs: FloatArray) -> FloatArray:
    return codes_to_dense(indices, coefs, D.shape[1]) @ D.T


@pytest.fixture(scope="module")
def real_frames() -> tuple[FloatArray, FloatArray]:
    """A 300-atom dictionary of library frames and 600 other frames (both mean-removed)."""
    D, X, _ = bench_data(n_frames=600, n_atoms=300, seed=0, clips_per_class=1)
    return D, X


def test_recovers_known_sparse_codes() -> None:
    rng = np.random.default_rng(1)
    D = unit_dictionary(rng, 128, 256)
    n, k = 200, 5
    support = np.array([rng.choice(256, k, replace=False) for _ in range(n)])
    values = rng.uniform(1.0, 2.0, (n, k)) * rng.choice([-1.0, 1.0], (n, k))
    codes = np.zeros((n, 256))
    np.put_along_axis(codes, support, values, axis=1)
    X = codes @ D.T

    indices, coefs = batch_omp(D, X, k)

    assert indices.dtype == np.int32 and indices.shape == (n, k)
    assert coefs.dtype == np.float64 and coefs.shape == (n, k)
    np.testing.assert_allclose(codes_to_dense(indices, coefs, 256), codes, atol=1e-9)


def test_stops_when_the_signal_is_explained() -> None:
    rng = np.random.default_rng(2)
    D = unit_dictionary(rng, 64, 128)
    X = 3.0 * D[:, [5, 40, 99]].sum(axis=1, keepdims=True).T

    indices, coefs = batch_omp(D, X, 10)

    assert sorted(indices[0, :3]) == [5, 40, 99]
    assert np.all(indices[0, 3:] == -1) and np.all(coefs[0, 3:] == 0.0)
    np.testing.assert_allclose(coefs[0, :3], 3.0, rtol=1e-10)


@pytest.mark.parametrize(("n_atoms", "n_nonzero"), [(300, 35), (128, 5)])
def test_supports_and_coefficients_match_sklearn_on_real_frames(
    real_frames: tuple[FloatArray, FloatArray], n_atoms: int, n_nonzero: int
) -> None:
    D, X = real_frames
    D = D[:, :n_atoms]

    ours = batch_omp(D, X, n_nonzero)
    reference = sklearn_omp(D, X, n_nonzero)
    agreement = compare_codes(ours, reference, n_atoms)

    assert agreement["support_agreement"] >= 0.99
    rel_diff = agreement["coef_max_rel_diff"]
    assert rel_diff is not None and rel_diff <= 1e-6
    same = np.all(np.sort(ours[0], axis=1) == np.sort(reference[0], axis=1), axis=1)
    np.testing.assert_allclose(
        codes_to_dense(*ours, n_atoms)[same],
        codes_to_dense(*reference, n_atoms)[same],
        rtol=1e-6,
        atol=1e-6,
    )


def test_residual_decreases_with_more_atoms_and_supports_are_nested(
    real_frames: tuple[FloatArray, FloatArray],
) -> None:
    D, X = real_frames
    X = X[:100]
    previous_norm = np.linalg.norm(X, axis=1)
    previous_idx = np.empty((X.shape[0], 0), dtype=np.int32)
    for m in range(1, 21):
        indices, coefs = batch_omp(D, X, m)
        norm = np.linalg.norm(X - reconstruct(D, indices, coefs), axis=1)
        assert np.all(norm <= previous_norm * (1 + 1e-9))
        np.testing.assert_array_equal(indices[:, : m - 1], previous_idx)
        previous_norm, previous_idx = norm, indices


def test_tolerance_stops_at_the_first_sufficient_support() -> None:
    rng = np.random.default_rng(3)
    D = unit_dictionary(rng, 32, 100)
    X = rng.standard_normal((50, 32))
    X /= np.linalg.norm(X, axis=1, keepdims=True)
    tol = 0.05

    indices, coefs = batch_omp(D, X, 32, tol=tol)

    residual2 = np.sum((X - reconstruct(D, indices, coefs)) ** 2, axis=1)
    assert np.all(residual2 <= tol * (1 + 1e-9))
    by_m = np.stack(
        [np.sum((X - reconstruct(D, *batch_omp(D, X, m))) ** 2, axis=1) for m in range(1, 33)],
        axis=1,
    )
    first_sufficient = np.argmax(by_m <= tol, axis=1) + 1
    np.testing.assert_array_equal((indices >= 0).sum(axis=1), first_sufficient)
    assert first_sufficient.max() < 32
    # A tolerance above every signal's energy selects nothing.
    none_idx, none_coefs = batch_omp(D, X, 5, tol=1.5)
    assert np.all(none_idx == -1) and np.all(none_coefs == 0.0)


def test_zero_signals_give_empty_codes() -> None:
    rng = np.random.default_rng(4)
    D = unit_dictionary(rng, 20, 50)
    X = rng.standard_normal((4, 20))
    X[[1, 3]] = 0.0

    indices, coefs = batch_omp(D, X, 6)

    assert np.all(indices[[1, 3]] == -1) and np.all(coefs[[1, 3]] == 0.0)
    assert np.all(indices[[0, 2]] >= 0)
    assert np.all(np.isfinite(coefs))
    assert np.all(sklearn_omp(D, X, 6)[0][[1, 3]] == -1)


def test_duplicate_atoms_are_never_both_selected() -> None:
    rng = np.random.default_rng(5)
    base = unit_dictionary(rng, 10, 30)
    D = np.concatenate([base, base[:, :15]], axis=1)  # atoms 30..44 repeat atoms 0..14
    X = rng.standard_normal((40, 10))

    indices, coefs = batch_omp(D, X, 10)

    assert np.all(np.isfinite(coefs))
    canonical = np.where(indices >= 30, indices - 30, indices)
    for row in canonical:
        used = row[row >= 0]
        assert len(set(used.tolist())) == used.size
    np.testing.assert_allclose(reconstruct(D, indices, coefs), X, atol=1e-8)


def test_more_atoms_than_features_or_atoms() -> None:
    rng = np.random.default_rng(6)
    D = unit_dictionary(rng, 8, 20)
    X = rng.standard_normal((30, 8))

    indices, coefs = batch_omp(D, X, 15)  # m ≥ n_features
    assert indices.shape == (30, 15)
    assert np.all(np.isfinite(coefs))
    assert np.all((indices >= 0).sum(axis=1) <= 8)
    np.testing.assert_allclose(reconstruct(D, indices, coefs), X, atol=1e-8)

    clipped_idx, clipped_coefs = batch_omp(D, X, 50)  # m > n_atoms: clipped
    assert clipped_idx.shape == clipped_coefs.shape == (30, 20)
    assert np.all(np.isfinite(clipped_coefs))
    assert sklearn_omp(D, X, 50)[0].shape == (30, 20)


def test_invalid_inputs_raise() -> None:
    rng = np.random.default_rng(7)
    D = unit_dictionary(rng, 6, 12)
    X = rng.standard_normal((3, 6))
    with pytest.raises(ValueError, match="unit norm"):
        batch_omp(2.0 * D, X, 3)
    with pytest.raises(ValueError, match="unit norm"):
        sklearn_omp(D * np.linspace(0.5, 1.5, 12), X, 3)
    with pytest.raises(ValueError, match="shape"):
        batch_omp(D, X[:, :5], 3)
    with pytest.raises(ValueError, match="at least 1"):
        batch_omp(D, X, 0)
    with pytest.raises(ValueError, match="tol"):
        batch_omp(D, X, 3, tol=-1.0)
    with pytest.raises(ValueError, match="NaN"):
        batch_omp(D, np.full((1, 6), np.nan), 3)
    empty_idx, empty_coefs = batch_omp(D, np.empty((0, 6)), 3)
    assert empty_idx.shape == empty_coefs.shape == (0, 3)


def test_sklearn_wrapper_layout() -> None:
    rng = np.random.default_rng(8)
    D = unit_dictionary(rng, 16, 40)
    X = rng.standard_normal((5, 16))

    indices, coefs = sklearn_omp(D, X, 4)
    ours_idx, _ = batch_omp(D, X, 4)

    assert indices.dtype == np.int32 and indices.shape == (5, 4)
    assert np.all(np.diff(indices, axis=1) > 0)
    np.testing.assert_array_equal(indices, np.sort(ours_idx, axis=1))
    assert np.all(coefs != 0.0)


def test_dense_and_csr_conversions() -> None:
    indices = np.array([[3, 0, -1], [-1, -1, -1], [1, 4, 2]], dtype=np.int32)
    coefs = np.array([[1.5, -2.0, 0.0], [0.0, 0.0, 0.0], [0.25, 3.0, -1.0]])

    dense = codes_to_dense(indices, coefs, 5)
    expected = np.array(
        [[-2.0, 0.0, 0.0, 1.5, 0.0], [0.0] * 5, [0.0, 0.25, -1.0, 0.0, 3.0]],
    )
    np.testing.assert_array_equal(dense, expected)

    csr = codes_to_csr(indices, coefs, 5)
    assert csr.shape == (3, 5) and csr.nnz == 5
    np.testing.assert_array_equal(csr.toarray(), expected)
    np.testing.assert_array_equal(csr.indptr, [0, 2, 2, 5])
    np.testing.assert_array_equal(csr.indices, [0, 3, 1, 2, 4])

    with pytest.raises(ValueError, match="indices must lie"):
        codes_to_dense(np.array([[5]]), np.array([[1.0]]), 5)
    with pytest.raises(ValueError, match="same shape"):
        codes_to_csr(indices, coefs[:, :2], 5)


def test_dense_codes_reconstruct_frames(real_frames: tuple[FloatArray, FloatArray]) -> None:
    D, X = real_frames
    indices, coefs = batch_omp(D, X[:50], 35)
    dense = codes_to_dense(indices, coefs, D.shape[1])
    sparse = codes_to_csr(indices, coefs, D.shape[1])
    np.testing.assert_allclose(sparse @ D.T, dense @ D.T, atol=1e-9)
    # The least-squares residual is orthogonal to the selected atoms.
    residual = X[:50] - dense @ D.T
    for row, idx in zip(residual, indices, strict=True):
        chosen = D[:, idx[idx >= 0]]
        assert np.abs(chosen.T @ row).max() <= 1e-6 * np.linalg.norm(X[:50], axis=1).max()


def test_bench_encode_reports_json() -> None:
    report = bench_encode(n_frames=200, n_atoms=128, n_nonzero=5, repeats=1, clips_per_class=1)
    json.dumps(report, allow_nan=False)
    for key in ("frames", "n_atoms", "n_nonzero", "frames_per_s", "sklearn_frames_per_s",
                "ratio", "support_agreement", "coef_max_abs_diff", "cores", "repeats",
                "jit_compile_s"):  # fmt: skip
        assert key in report
    assert report["frames"] == 200 and report["n_atoms"] == 128
    assert report["support_agreement"] >= 0.99
