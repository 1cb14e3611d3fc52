"""Kernels of subsequence search: banded DTW from turned queries to stance-centred stretches.

One call compares every stretch of a search (all facing bins at once, in parallel): stretch
i is ``(row, start, length)`` of a :class:`indexer.band_dtw.SequenceStore`, compared with query
``which[i]`` of a stack of queries (the query turned to each facing bin). With ``centring``,
each stretch is centred on its own: the legs' stance of the features is the stretch's mean,
not the whole take's (:class:`indexer.features.FrameFeatures` ``stance_centring``), which in
code space is a constant offset of the stretch, computed from running sums of its codes:

    δ = s · (c̄_stretch − c̄_take) @ M,    M = C_legs C_legsᵀ

(C_legs: the PCA components' leg columns; s: the encoder's ``stance_centring``). Comparing
``b_j − δ`` with ``a_i`` is comparing ``b_j`` with ``a_i + δ``: the offset moves to the query.
The cost is the same banded DTW as :func:`indexer.band_dtw.band_dtw` (squared step cost,
√(total / (n + m))), checked against it in the tests.
"""

from __future__ import annotations

from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
AnyFloats = NDArray[np.floating[Any]]
_INF = 1e300


@numba.njit(cache=True, nogil=True, fastmath=True)
def _shifted_dtw(
    a: FloatArray,
    shift: FloatArray,
    b: AnyFloats,
    window: int,
    squared: bool,
    weights: FloatArray,
    prev: FloatArray,
    cur: FloatArray,
) -> float:  # pragma: no cover - jitted
    """Banded DTW of ``a + shift`` (n, D) against ``b`` (m, D); ``prev``/``cur``: m + 1 scratch."""
    weighted = weights.shape[0] > 0
    n, m = a.shape[0], b.shape[0]
    dims = a.shape[1]
    prev[0] = 0.0
    prev_lo, prev_hi = 0, 0
    for i in range(1, n + 1):
        lo = max(1, ((i - 1) * m) // n + 1 - window)
        hi = min(m, (i * m + n - 1) // n + window)
        left = _INF
        for j in range(lo, hi + 1):
            best = left
            if prev_lo <= j - 1 <= prev_hi and prev[j - 1] < best:
                best = prev[j - 1]
            if prev_lo <= j <= prev_hi and prev[j] < best:
                best = prev[j]
            d = 0.0
            if weighted:
                for k in range(dims):
                    t = a[i - 1, k] + shift[k] - b[j - 1, k]
                    d += weights[i - 1, k] * t * t
                d = max(d, 0.0)
            else:
                for k in range(dims):
                    t = a[i - 1, k] + shift[k] - b[j - 1, k]
                    d += t * t
            cur[j] = (d if squared else np.sqrt(d)) + best
            left = cur[j]
        prev, cur = cur, prev
        prev_lo, prev_hi = lo, hi
    if squared:
        return float(np.sqrt(prev[m] / (n + m)))
    return float(prev[m] / (n + m))


@numba.njit(cache=True, parallel=True)
def _stretches(
    queries: FloatArray,
    which: NDArray[np.int64],
    flat: AnyFloats,
    offsets: NDArray[np.int64],
    dims: int,
    rows: NDArray[np.int64],
    starts: NDArray[np.int64],
    lengths: NDArray[np.int64],
    window: int,
    squared: bool,
    weights: FloatArray,
    basis: FloatArray,
    sums: FloatArray,
    sum_offsets: NDArray[np.int64],
    take_means: FloatArray,
    centre: FloatArray,
) -> FloatArray:  # pragma: no cover - jitted
    """Distances of stretch i = (rows[i], starts[i], lengths[i]) to ``queries[which[i]]``.

    ``sums``: per row, the running sums of its codes (row r's frame f is at
    ``sum_offsets[r] + f``, one more line than frames); ``centre`` (dims, dims): s·M, empty
    for no centring; ``basis`` (dims, u): extend the library side by ``seq @ basis``.
    """
    count = rows.shape[0]
    out = np.empty(count)
    u = basis.shape[1]
    width = dims + u
    centring = centre.shape[0] > 0
    chunk = 64
    n_chunks = (count + chunk - 1) // chunk
    for c in numba.prange(n_chunks):
        longest = 1
        for i in range(c * chunk, min(count, (c + 1) * chunk)):
            longest = max(longest, lengths[i])
        prev = np.empty(longest + 1)
        cur = np.empty(longest + 1)
        shift = np.zeros(width)
        part = np.empty((longest, width))
        delta = np.zeros(dims)
        for i in range(c * chunk, min(count, (c + 1) * chunk)):
            r, s, length = rows[i], starts[i], lengths[i]
            base = offsets[r] // dims
            if centring:
                lo = sum_offsets[r] + s
                hi = lo + length
                for k in range(dims):
                    delta[k] = (sums[hi, k] - sums[lo, k]) / length - take_means[r, k]
                for k in range(dims):
                    acc = 0.0
                    for j in range(dims):
                        acc += delta[j] * centre[j, k]
                    shift[k] = acc
                for e in range(u):
                    acc = 0.0
                    for j in range(dims):
                        acc += shift[j] * basis[j, e]
                    shift[dims + e] = acc
            for f in range(length):
                row_at = (base + s + f) * dims
                for k in range(dims):
                    part[f, k] = flat[row_at + k]
                for e in range(u):
                    acc = 0.0
                    for j in range(dims):
                        acc += part[f, j] * basis[j, e]
                    part[f, dims + e] = acc
            out[i] = _shifted_dtw(
                queries[which[i]], shift, part[:length], window, squared, weights, prev, cur
            )
    return out


_EMPTY = np.empty((0, 0))


def running_sums(
    flat: AnyFloats, offsets: NDArray[np.int64], dims: int
) -> tuple[FloatArray, NDArray[np.int64], FloatArray]:
    """Per row of a packed store: running sums of its codes (a zero line first), where each
    row's sums begin, and each row's mean code.

    Returns ``sums`` (frames + rows, dims), ``sum_offsets`` (rows,), ``means`` (rows, dims).
    """
    sizes = np.diff(offsets) // max(dims, 1)
    codes = np.asarray(flat, dtype=np.float64).reshape(-1, dims)
    rows = sizes.shape[0]
    sums = np.zeros((codes.shape[0] + rows, dims))
    sum_offsets = (np.concatenate([[0], np.cumsum(sizes)])[:-1] + np.arange(rows)).astype(np.int64)
    means = np.zeros((rows, dims))
    frame = 0
    for r, m in enumerate(sizes.tolist()):
        block = codes[frame : frame + m]
        at = int(sum_offsets[r])
        np.cumsum(block, axis=0, out=sums[at + 1 : at + 1 + m])
        means[r] = block.mean(axis=0) if m else 0.0
        frame += m
    return sums, sum_offsets, means


def stretch_dtw(
    queries: AnyFloats,
    which: NDArray[np.int64],
    flat: AnyFloats,
    offsets: NDArray[np.int64],
    dims: int,
    rows: NDArray[np.int64],
    starts: NDArray[np.int64],
    lengths: NDArray[np.int64],
    window: int,
    *,
    squared: bool = True,
    weights: AnyFloats | None = None,
    basis: AnyFloats | None = None,
    centring: tuple[FloatArray, NDArray[np.int64], FloatArray, FloatArray] | None = None,
) -> FloatArray:
    """Banded DTW from stacked queries to stretches, each stretch to its own query.

    Parameters
    ----------
    queries : ndarray of shape (b, n, dims + u)
        The query turned to each facing bin (already extended when ``basis`` is given).
    which : int64 array of shape (s,)
        The query of each stretch.
    flat, offsets, dims
        A packed :class:`indexer.band_dtw.SequenceStore` (``offsets`` in elements).
    rows, starts, lengths : int64 arrays of shape (s,)
        The stretches, in frames; each must lie inside its row.
    window : int
        Band half-width in frames.
    weights : ndarray of shape (n, dims + u), optional
        The query's step weights (the same for every bin).
    basis : ndarray of shape (dims, u), optional
    centring : (sums, sum_offsets, means, centre), optional
        :func:`running_sums` of the store and ``s · M`` (dims, dims): centre each stretch's
        stance on its own (module docstring).

    Returns
    -------
    ndarray of shape (s,)
    """
    q = np.ascontiguousarray(queries, dtype=np.float64)
    b = np.zeros((dims, 0)) if basis is None else np.ascontiguousarray(basis, dtype=np.float64)
    if q.ndim != 3 or q.shape[1] == 0 or q.shape[2] != dims + b.shape[1]:
        raise ValueError(f"queries must be (bins, frames, {dims + b.shape[1]}), got {q.shape}")
    w = _EMPTY if weights is None else np.ascontiguousarray(weights, dtype=np.float64)
    if weights is not None and w.shape != q.shape[1:]:
        raise ValueError(f"weights must be {q.shape[1:]}, got {w.shape}")
    r = np.ascontiguousarray(rows, dtype=np.int64)
    s = np.ascontiguousarray(starts, dtype=np.int64)
    n = np.ascontiguousarray(lengths, dtype=np.int64)
    idx = np.ascontiguousarray(which, dtype=np.int64)
    sizes = np.diff(offsets) // max(dims, 1)
    if r.size and (
        (r < 0).any()
        or (r >= sizes.shape[0]).any()
        or (n < 1).any()
        or (s < 0).any()
        or (s + n > sizes[r]).any()
        or (idx < 0).any()
        or (idx >= q.shape[0]).any()
    ):
        raise ValueError("a stretch lies outside its sequence, or names no query")
    if centring is None:
        sums, sum_offsets, means, centre = _EMPTY, np.zeros(0, np.int64), _EMPTY, _EMPTY
    else:
        sums, sum_offsets, means, centre = centring
    out: FloatArray = _stretches(
        q, idx, flat, offsets, dims, r, s, n, max(0, int(window)), squared, w, b,
        sums, sum_offsets, means, np.ascontiguousarray(centre, dtype=np.float64),
    )  # fmt: skip
    return out
