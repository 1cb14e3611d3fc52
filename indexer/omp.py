"""Batch Orthogonal Matching Pursuit (Batch-OMP) in numba.

Implements the Cholesky-based Batch-OMP of Rubinstein, Zibulevsky & Elad (2008), "Efficient
Implementation of the K-SVD Algorithm using Batch Orthogonal Matching Pursuit": the Gram matrix
``G = DᵀD`` is computed once for the whole batch; each signal needs only its correlations
``α⁰ = Dᵀx`` and then works in atom space,

1. select ``λ = argmax |α|``;
2. grow the Cholesky factor ``L`` of ``G[I, I]`` by one row (``w = L⁻¹ G[I, λ]``,
   pivot ``√(1 − wᵀw)``);
3. solve ``L Lᵀ γ = α⁰[I]`` (the forward half is incremental, only the back-substitution is
   redone);
4. update ``α = α⁰ − G[:, I] γ``;

until ``n_nonzero`` atoms are selected or the residual norm² ``‖x‖² − ‖L⁻¹α⁰[I]‖²`` falls to
``tol``. Signals are spread over the numba threads with ``prange``; the kernels are compiled once
per machine (``cache=True``). Neither ``G`` nor the correlations are BLAS products: on a small
machine BLAS's own threads, left spinning after a call, compete with numba's, and the
batch-sized ``(n_signals, n_atoms)`` array of correlations is never needed.

:func:`sklearn_omp` wraps :func:`sklearn.linear_model.orthogonal_mp_gram` with the same inputs
and output layout, as the reference for tests and benchmarks.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.int32]

UNIT_NORM_ATOL = 1e-6
"""How far an atom's Euclidean norm may be from 1 before the dictionary is rejected."""
PIVOT_MIN = 1e-12
"""Smallest admissible squared Cholesky pivot: below it the new atom is (numerically) a linear
combination of the selected ones, and selection stops."""
ALPHA_RTOL = 1e-10
"""Selection stops when ``max |α| ≤ ALPHA_RTOL · ‖x‖``: the residual is then at round-off level."""
_BLOCK_BYTES = 32 * 2**20  # memory for one block of dense codes in sklearn_omp
_SIGNALS_PER_TASK = 64  # signals per prange task; each task allocates its workspace once
# Below this many multiply-adds a batch runs on the calling thread: waking the worker threads
# costs more than it saves, and far more (a scheduler time slice) when the cores are busy.
_PARALLEL_MIN_WORK = 4_000_000

_F = TypeVar("_F", bound=Callable[..., Any])


def _njit(**options: Any) -> Callable[[_F], _F]:
    """``numba.njit`` that keeps the decorated function's signature for the type checker."""
    return cast(Callable[[_F], _F], numba.njit(**options))


@_njit(cache=True, nogil=True)
def _omp_one(
    G: FloatArray,
    alpha0: FloatArray,
    norm2: float,
    n_iter: int,
    tol: float,
    alpha: FloatArray,
    L: FloatArray,
    z: FloatArray,
    gamma: FloatArray,
    support: NDArray[np.int64],
    out_idx: IndexArray,
    out_coef: FloatArray,
) -> None:
    """Batch-OMP of one signal, writing its code into ``out_idx``/``out_coef`` (padded).

    ``alpha0`` (n_atoms,) is ``Dᵀx``; ``norm2`` is ``‖x‖²``; ``tol < 0`` disables the residual
    test. ``alpha`` (n_atoms,), ``L`` (n_iter, n_iter), ``z``, ``gamma`` and ``support``
    (n_iter,) are workspace.
    """
    n_atoms = alpha0.shape[0]
    for j in range(n_atoms):
        alpha[j] = alpha0[j]
    floor = ALPHA_RTOL * math.sqrt(norm2)
    resid2 = norm2
    k = 0
    if not (tol >= 0.0 and resid2 <= tol):
        while k < n_iter:
            lam = 0
            best = -1.0
            for j in range(n_atoms):
                v = abs(alpha[j])
                if v > best:
                    best = v
                    lam = j
            if best <= floor:
                break
            # The residual is orthogonal to selected atoms, so re-selecting one means round-off.
            seen = False
            for i in range(k):
                if support[i] == lam:
                    seen = True
            if seen:
                break
            g_row = G[lam]
            if k > 0:
                # Forward substitution L[:k, :k] w = G[I, λ], w stored as row k of L.
                ssq = 0.0
                for i in range(k):
                    acc = g_row[support[i]]
                    for p in range(i):
                        acc -= L[i, p] * L[k, p]
                    w = acc / L[i, i]
                    L[k, i] = w
                    ssq += w * w
                pivot = g_row[lam] - ssq
                if pivot <= PIVOT_MIN:
                    break
                L[k, k] = math.sqrt(pivot)
            else:
                L[0, 0] = math.sqrt(g_row[lam])
            support[k] = lam
            # z = L⁻¹ α⁰[I] grows by one entry; ‖x − D_I γ‖² = ‖x‖² − ‖z‖².
            acc = alpha0[lam]
            for p in range(k):
                acc -= L[k, p] * z[p]
            z[k] = acc / L[k, k]
            resid2 -= z[k] * z[k]
            k += 1
            # Back substitution Lᵀ γ = z, by rows of L (contiguous, vectorisable).
            for i in range(k):
                gamma[i] = z[i]
            for i in range(k - 1, -1, -1):
                g = gamma[i] / L[i, i]
                gamma[i] = g
                row_l = L[i]
                for p in range(i):
                    gamma[p] -= row_l[p] * g
            if k >= n_iter or (tol >= 0.0 and resid2 <= tol):
                break
            # α = α⁰ − G[:, I] γ, four rows of G per pass over α (G is symmetric, rows are
            # contiguous); the per-element order of operations is unchanged.
            for j in range(n_atoms):
                alpha[j] = alpha0[j]
            i = 0
            while i + 4 <= k:
                c0, c1, c2, c3 = gamma[i], gamma[i + 1], gamma[i + 2], gamma[i + 3]
                r0, r1 = G[support[i]], G[support[i + 1]]
                r2, r3 = G[support[i + 2]], G[support[i + 3]]
                for j in range(n_atoms):
                    a = alpha[j] - c0 * r0[j]
                    a -= c1 * r1[j]
                    a -= c2 * r2[j]
                    alpha[j] = a - c3 * r3[j]
                i += 4
            while i < k:
                c = gamma[i]
                row = G[support[i]]
                for j in range(n_atoms):
                    alpha[j] -= c * row[j]
                i += 1
    width = out_idx.shape[0]
    for i in range(k):
        out_idx[i] = support[i]
        out_coef[i] = gamma[i]
    for i in range(k, width):
        out_idx[i] = -1
        out_coef[i] = 0.0


@_njit(cache=True, nogil=True)
def _omp_range(
    G: FloatArray,
    D: FloatArray,
    X: FloatArray,
    n_iter: int,
    tol: float,
    out_idx: IndexArray,
    out_coef: FloatArray,
    start: int,
    stop: int,
) -> None:
    """Code rows ``start:stop`` of ``X`` (n_signals, n_features) over ``D`` (n_features, n_atoms).

    ``G`` (n_atoms, n_atoms) is ``DᵀD``; results go to the same rows of ``out_idx`` and
    ``out_coef`` (n_signals, width).
    """
    n_features, n_atoms = D.shape
    size = max(n_iter, 1)
    alpha0 = np.empty(n_atoms)
    alpha = np.empty(n_atoms)
    L = np.zeros((size, size))
    z = np.empty(size)
    gamma = np.empty(size)
    support = np.empty(size, dtype=np.int64)
    for s in range(start, stop):
        x = X[s]
        norm2 = 0.0
        for j in range(n_atoms):
            alpha0[j] = 0.0
        for f in range(n_features):
            xf = x[f]
            norm2 += xf * xf
            row = D[f]
            for j in range(n_atoms):
                alpha0[j] += xf * row[j]
        _omp_one(
            G,
            alpha0,
            norm2,
            n_iter,
            tol,
            alpha,
            L,
            z,
            gamma,
            support,
            out_idx[s],
            out_coef[s],
        )


@_njit(cache=True, parallel=True)
def _omp_parallel(
    G: FloatArray,
    D: FloatArray,
    X: FloatArray,
    n_iter: int,
    tol: float,
    out_idx: IndexArray,
    out_coef: FloatArray,
) -> None:
    """:func:`_omp_range` over all rows, in tasks of ``_SIGNALS_PER_TASK`` spread over threads."""
    n_signals = X.shape[0]
    n_tasks = (n_signals + _SIGNALS_PER_TASK - 1) // _SIGNALS_PER_TASK
    for t in numba.prange(n_tasks):
        start = t * _SIGNALS_PER_TASK
        stop = min(n_signals, start + _SIGNALS_PER_TASK)
        _omp_range(G, D, X, n_iter, tol, out_idx, out_coef, start, stop)


@_njit(cache=True, nogil=True)
def _gram(D: FloatArray) -> FloatArray:
    """``DᵀD`` for ``D`` of shape (n_features, n_atoms), as an (n_atoms, n_atoms) array.

    Both triangles are computed (faster than one triangle and a mirror) and come out exactly
    symmetric, the products being summed in the same order.
    """
    n_features, n_atoms = D.shape
    G = np.zeros((n_atoms, n_atoms))
    # Row a of G is finished before the next, so it stays in L1 while D streams from L2.
    for a in range(n_atoms):
        g = G[a]
        for f in range(n_features):
            row = D[f]
            da = row[a]
            for b in range(n_atoms):
                g[b] += da * row[b]
    return G


def jit_cache_misses() -> int:
    """Compilations of the numba kernels in this process (0 when all came from the cache)."""
    kernels: tuple[Any, ...] = (_omp_parallel, _omp_range, _omp_one, _gram)
    return sum(sum(kernel.stats.cache_misses.values()) for kernel in kernels)


def _check_dictionary(dictionary: ArrayLike) -> FloatArray:
    D = np.ascontiguousarray(dictionary, dtype=np.float64)
    if D.ndim != 2 or D.shape[0] == 0 or D.shape[1] == 0:
        raise ValueError(
            f"dictionary must be a non-empty (n_features, n_atoms) array, got shape {D.shape}"
        )
    if not np.all(np.isfinite(D)):
        raise ValueError("dictionary contains NaN or infinite values")
    norms = np.linalg.norm(D, axis=0)
    bad = np.flatnonzero(np.abs(norms - 1.0) > UNIT_NORM_ATOL)
    if bad.size:
        raise ValueError(
            f"dictionary atoms must have unit norm: {bad.size} of {D.shape[1]} do not "
            f"(atom {bad[0]} has norm {norms[bad[0]]:.6g})"
        )
    return D


def _check_signals(signals: ArrayLike, n_features: int) -> FloatArray:
    X = np.ascontiguousarray(signals, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != n_features:
        raise ValueError(
            f"signals must have shape (n_signals, {n_features}) to match the dictionary, "
            f"got {X.shape}"
        )
    if not np.all(np.isfinite(X)):
        raise ValueError("signals contain NaN or infinite values")
    return X


def _check_n_nonzero(n_nonzero: int) -> int:
    if isinstance(n_nonzero, bool) or not isinstance(n_nonzero, int | np.integer):
        raise TypeError(f"n_nonzero must be an integer, got {type(n_nonzero).__name__}")
    if n_nonzero < 1:
        raise ValueError(f"n_nonzero must be at least 1, got {n_nonzero}")
    return int(n_nonzero)


def batch_omp(
    dictionary: ArrayLike,
    signals: ArrayLike,
    n_nonzero: int,
    *,
    tol: float | None = None,
    parallel: bool = True,
) -> tuple[IndexArray, FloatArray]:
    """Sparse-code signals over a unit-norm dictionary with Batch-OMP.

    Parameters
    ----------
    dictionary : array_like of shape (n_features, n_atoms)
        Atoms as columns, each of unit Euclidean norm (within ``UNIT_NORM_ATOL``).
    signals : array_like of shape (n_signals, n_features)
        One signal per row.
    n_nonzero : int
        Maximum number of atoms per signal (at least 1). Values above ``n_atoms`` are clipped;
        at most ``n_features`` atoms can ever be selected, since more are linearly dependent.
    tol : float, optional
        Also stop a signal once its squared residual norm ``‖x − Dγ‖²`` is at most ``tol``.
    parallel : bool
        Spread large batches over the numba threads (``numba.set_num_threads``); small batches
        always run on the calling thread.

    Returns
    -------
    indices : ndarray of shape (n_signals, min(n_nonzero, n_atoms)) of int32
        Selected atoms in selection order, padded with -1 when a signal stopped early (the
        tolerance was met, the residual vanished, or the next atom was linearly dependent on
        the selected ones, which happens with duplicate atoms).
    coefs : ndarray of shape (n_signals, min(n_nonzero, n_atoms)) of float64
        Least-squares coefficients of the selected atoms; 0 where ``indices`` is -1.

    Raises
    ------
    ValueError
        Shapes do not match, values are not finite, an atom is not unit-norm, ``n_nonzero < 1``
        or ``tol < 0``.
    """
    D = _check_dictionary(dictionary)
    n_features, n_atoms = D.shape
    X = _check_signals(signals, n_features)
    m = _check_n_nonzero(n_nonzero)
    if tol is not None and not (math.isfinite(tol) and tol >= 0.0):
        raise ValueError(f"tol must be a non-negative finite number, got {tol}")
    width = min(m, n_atoms)
    n_iter = min(width, n_features)
    n_signals = X.shape[0]
    indices = np.full((n_signals, width), -1, dtype=np.int32)
    coefs = np.zeros((n_signals, width), dtype=np.float64)
    if n_signals == 0:
        return indices, coefs
    # Not a BLAS product: BLAS threads left spinning after it would compete with numba's.
    G = _gram(D)
    tol_value = -1.0 if tol is None else float(tol)
    # Multiply-adds per signal: correlations, then the α updates (which dominate the Cholesky).
    work = n_signals * n_atoms * (n_features + n_iter * (n_iter + 1) // 2)
    if parallel and work >= _PARALLEL_MIN_WORK:
        _omp_parallel(G, D, X, n_iter, tol_value, indices, coefs)
    else:
        _omp_range(G, D, X, n_iter, tol_value, indices, coefs, 0, n_signals)
    return indices, coefs


def sklearn_omp(
    dictionary: ArrayLike, signals: ArrayLike, n_nonzero: int
) -> tuple[IndexArray, FloatArray]:
    """Reference OMP: :func:`sklearn.linear_model.orthogonal_mp_gram` in the layout of
    :func:`batch_omp`.

    The Gram matrix ``DᵀD`` and the correlations ``signals @ D`` are precomputed, as in
    :func:`batch_omp`; scikit-learn then codes the signals one by one in Python.

    Parameters
    ----------
    dictionary : array_like of shape (n_features, n_atoms)
        Unit-norm atoms as columns.
    signals : array_like of shape (n_signals, n_features)
    n_nonzero : int
        Clipped to ``n_atoms``.

    Returns
    -------
    indices : ndarray of shape (n_signals, min(n_nonzero, n_atoms)) of int32
        Selected atoms in **ascending** order (scikit-learn returns dense codes, so the
        selection order is lost), padded with -1.
    coefs : ndarray of shape (n_signals, min(n_nonzero, n_atoms)) of float64
    """
    from sklearn.linear_model import orthogonal_mp_gram  # only the reference needs sklearn

    D = _check_dictionary(dictionary)
    n_features, n_atoms = D.shape
    X = _check_signals(signals, n_features)
    width = min(_check_n_nonzero(n_nonzero), n_atoms)
    n_signals = X.shape[0]
    indices = np.full((n_signals, width), -1, dtype=np.int32)
    coefs = np.zeros((n_signals, width), dtype=np.float64)
    if n_signals == 0:
        return indices, coefs
    gram = D.T @ D
    block = max(1, _BLOCK_BYTES // (8 * n_atoms))
    for start in range(0, n_signals, block):
        stop = min(n_signals, start + block)
        xy = D.T @ X[start:stop].T
        with warnings.catch_warnings():
            # Early stops (zero or fully explained signals) are expected, not news.
            warnings.simplefilter("ignore", RuntimeWarning)
            dense = orthogonal_mp_gram(gram, xy, n_nonzero_coefs=width)
        dense = np.asarray(dense, dtype=np.float64).reshape(n_atoms, stop - start).T
        rows, cols = np.nonzero(dense)
        slot = _slots(rows, stop - start)
        indices[start + rows, slot] = cols
        coefs[start + rows, slot] = dense[rows, cols]
    return indices, coefs


def _slots(rows: NDArray[np.intp], n_rows: int) -> NDArray[np.intp]:
    """Position of each entry within its row, for row-sorted ``rows`` (as ``np.nonzero`` gives)."""
    counts = np.bincount(rows, minlength=n_rows)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    return np.asarray(np.arange(rows.size) - starts[rows], dtype=np.intp)


def _check_codes(
    indices: ArrayLike, coefs: ArrayLike, n_atoms: int
) -> tuple[IndexArray, FloatArray]:
    idx = np.asarray(indices)
    val = np.asarray(coefs, dtype=np.float64)
    if idx.ndim != 2 or idx.shape != val.shape:
        raise ValueError(
            f"indices and coefs must be 2-D arrays of the same shape, got {idx.shape} and "
            f"{val.shape}"
        )
    if not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"indices must be integers, got dtype {idx.dtype}")
    if idx.size and (idx.min() < -1 or idx.max() >= n_atoms):
        raise ValueError(f"indices must lie in [-1, {n_atoms}), got [{idx.min()}, {idx.max()}]")
    return idx.astype(np.int32, copy=False), val


def codes_to_dense(indices: ArrayLike, coefs: ArrayLike, n_atoms: int) -> FloatArray:
    """Expand padded codes into a dense code matrix.

    Parameters
    ----------
    indices : array_like of shape (n_signals, k) of int
        Atom indices, -1 for padding (as returned by :func:`batch_omp`).
    coefs : array_like of shape (n_signals, k)
    n_atoms : int

    Returns
    -------
    ndarray of shape (n_signals, n_atoms)
        Row ``i`` is the code of signal ``i``, so ``signals ≈ dense @ dictionary.T``.
    """
    idx, val = _check_codes(indices, coefs, n_atoms)
    dense = np.zeros((idx.shape[0], n_atoms), dtype=np.float64)
    rows, slots = np.nonzero(idx >= 0)
    # Duplicates cannot come out of OMP, but summing keeps hand-made codes meaningful.
    np.add.at(dense, (rows, idx[rows, slots]), val[rows, slots])
    return dense


def codes_to_csr(indices: ArrayLike, coefs: ArrayLike, n_atoms: int) -> sp.csr_matrix:
    """Padded codes as a sparse matrix.

    Parameters
    ----------
    indices : array_like of shape (n_signals, k) of int
        Atom indices, -1 for padding.
    coefs : array_like of shape (n_signals, k)
    n_atoms : int

    Returns
    -------
    scipy.sparse.csr_matrix of shape (n_signals, n_atoms)
        One stored entry per selected atom, column indices sorted within each row.
    """
    idx, val = _check_codes(indices, coefs, n_atoms)
    keep = idx >= 0
    indptr = np.concatenate([[0], np.cumsum(keep.sum(axis=1))]).astype(np.int64)
    matrix = sp.csr_matrix(
        (val[keep], idx[keep].astype(np.int64), indptr), shape=(idx.shape[0], n_atoms)
    )
    matrix.sum_duplicates()
    return matrix
