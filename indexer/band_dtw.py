"""Banded DTW: dynamic time warping restricted to a band around the time-scaled diagonal.

The step cost is the Euclidean distance between two frames (not its square) and the total is
normalised by n + m. Row i admits only the columns that the diagonal (0, 0)–(n, m) crosses,
widened by w on each side: the two clips are stretched onto each other, then warped by at most
w frames. On Bandai-Namco dataset-2 this lifted mAP from 0.78 (unconstrained) to 0.84 at
w = 4 frames at 15 fps, and each comparison costs O((n + m)·w) instead of O(n·m)
(docs/retrieval.md).

A query may carry a weight per frame and dimension (its reliability, see
:meth:`indexer.sequences.SequenceEncoder.step_weights`): the squared step cost becomes
Σ_k w_ik (a_ik − b_jk)², so that what the sensor did not see counts less.

A search that keeps only the best k (``keep``, :func:`keep_best`) abandons each comparison
once it is sure to exceed the k-th best found so far (early abandoning): the top k are those
of the full computation, the others get lower bounds (docs/retrieval.md, "Scale").
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
AnyFloats = NDArray[np.floating[Any]]
_INF = 1e300
_NO_LIMIT = 1e100
"""Limits at or above this abandon nothing (the kernels run with fastmath: no infinities)."""


@numba.njit(cache=True, nogil=True, fastmath=True)
def shifted_band_dtw(
    a: FloatArray,
    shift: FloatArray,
    b: AnyFloats,
    window: int,
    squared: bool,
    weights: FloatArray,
    limit: float,
    prev: FloatArray,
    cur: FloatArray,
) -> float:  # pragma: no cover - jitted
    """The banded DTW distance of ``a + shift`` (n, D; ``shift`` (D,)) against ``b`` (m, D),
    or, once it is sure to exceed ``limit``, a lower bound of it that exceeds ``limit`` (early
    abandoning: every path crosses every row, and the step costs are ≥ 0, so a row's cheapest
    cell bounds the total from below). ``prev`` and ``cur``: scratch of m + 1 each.

    The one cell loop of every DTW kernel here and in :mod:`indexer.subsequence_kernels`.
    """
    weighted = weights.shape[0] > 0
    n, m = a.shape[0], b.shape[0]
    dims = a.shape[1]
    if limit < 0.0:
        return 0.0
    # The limit on the row totals, a hair above the distance's so that rounding never
    # abandons a comparison that would have ended exactly at the limit.
    if limit >= _NO_LIMIT:
        cap = _INF
    elif squared:
        cap = limit * limit * (n + m) * (1.0 + 1e-9) + 1e-300
    else:
        cap = limit * (n + m) * (1.0 + 1e-9) + 1e-300
    prev[0] = 0.0
    prev_lo, prev_hi = 0, 0
    for i in range(1, n + 1):
        # Row i holds the columns the diagonal (0, 0)–(n, m) crosses, widened by w each side:
        # connected, and nested in w, even when one clip is many times longer than the other.
        lo = max(1, ((i - 1) * m) // n + 1 - window)
        hi = min(m, (i * m + n - 1) // n + window)
        left = _INF
        row_min = _INF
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
                d = max(d, 0.0)  # negative weights (weighted_steps) may round below zero
            else:
                for k in range(dims):
                    t = a[i - 1, k] + shift[k] - b[j - 1, k]
                    d += t * t
            cur[j] = (d if squared else np.sqrt(d)) + best
            left = cur[j]
            row_min = min(row_min, left)
        if row_min > cap:
            return float(np.sqrt(row_min / (n + m)) if squared else row_min / (n + m))
        prev, cur = cur, prev
        prev_lo, prev_hi = lo, hi
    if squared:
        return float(np.sqrt(prev[m] / (n + m)))
    return float(prev[m] / (n + m))


@numba.njit(cache=True, nogil=True, fastmath=True)
def _band_dtw(
    a: FloatArray,
    b: AnyFloats,
    window: int,
    squared: bool,
    weights: FloatArray,
    limit: float = _INF,
) -> float:  # pragma: no cover - jitted
    """:func:`shifted_band_dtw` of ``a`` itself, with its own scratch."""
    scratch = np.empty((2, b.shape[0] + 1))
    shift = np.zeros(a.shape[1])
    return shifted_band_dtw(a, shift, b, window, squared, weights, limit, scratch[0], scratch[1])


@numba.njit(cache=True, nogil=True, fastmath=True)
def _extend(seq: AnyFloats, basis: FloatArray) -> FloatArray:  # pragma: no cover - jitted
    m, k = seq.shape
    u = basis.shape[1]
    out = np.empty((m, k + u))
    for i in range(m):
        for c in range(k):
            out[i, c] = seq[i, c]
        for j in range(u):
            acc = 0.0
            for c in range(k):
                acc += seq[i, c] * basis[c, j]
            out[i, k + j] = acc
    return out


@numba.njit(cache=True, parallel=True)
def _band_dtw_many(
    query: FloatArray,
    flat: AnyFloats,
    offsets: NDArray[np.int64],
    rows: NDArray[np.int64],
    window: int,
    squared: bool,
    weights: FloatArray,
    basis: FloatArray,
    sub_min: int,
    sub_len: int,
    sub_hop: int,
    sub_mean: int,
    sub_most: int,
    limits: FloatArray,
) -> FloatArray:  # pragma: no cover - jitted
    """Row r: DTW against sequence ``rows[r]``, extended by ``seq @ basis`` if it has columns.

    A sequence of more than ``sub_min`` frames (``sub_min > 0``) is compared by its stretches
    of ``sub_len`` frames, starting every ``sub_hop`` frames (and at its end; at most
    ``sub_most`` of them when that is above 1): the best one's distance, or with ``sub_mean``
    their mean. ``limits[r]``: abandon row r once its distance is sure to exceed it
    (:func:`_band_dtw`); an empty array abandons nothing.
    """
    out = np.empty(rows.shape[0])
    dims = basis.shape[0]
    extend = basis.shape[1] > 0
    bounded = limits.shape[0] > 0
    for r in numba.prange(rows.shape[0]):
        limit = limits[r] if bounded else _INF
        if limit < 0.0:
            out[r] = 0.0  # a lower bound above the limit: the row cannot be among the best
            continue
        c = rows[r]
        start, end = offsets[c], offsets[c + 1]
        seq = flat[start:end].reshape(((end - start) // dims, dims))
        if extend:
            seq64 = _extend(seq, basis)
            out[r] = _best_stretch(
                query,
                seq64,
                window,
                squared,
                weights,
                sub_min,
                sub_len,
                sub_hop,
                sub_mean,
                sub_most,
                limit,
            )
        else:
            out[r] = _best_stretch(
                query,
                seq,
                window,
                squared,
                weights,
                sub_min,
                sub_len,
                sub_hop,
                sub_mean,
                sub_most,
                limit,
            )
    return out


@numba.njit(cache=True, nogil=True, fastmath=True)
def _best_stretch(
    query: FloatArray,
    seq: AnyFloats,
    window: int,
    squared: bool,
    weights: FloatArray,
    sub_min: int,
    sub_len: int,
    sub_hop: int,
    sub_mean: int,
    sub_most: int,
    limit: float = _INF,
) -> float:  # pragma: no cover - jitted
    """DTW against ``seq`` whole, or against its best stretch (see :func:`_band_dtw_many`).

    With a ``limit``: the distance, or a lower bound of it above ``limit``. The best stretch
    abandons a stretch once it cannot beat ``min(limit, best so far)``; the mean, once the
    stretches so far (the others cost ≥ 0) put the mean above ``limit``.
    """
    m = seq.shape[0]
    if sub_min <= 0 or m <= sub_min or sub_len >= m:
        return _band_dtw(query, seq, window, squared, weights, limit)
    last = m - sub_len
    if sub_most > 1:
        sub_hop = max(sub_hop, -(-last // (sub_most - 1)))
    count = -(-last // sub_hop) + 1  # the starts 0, hop, 2 hop, … and ``last``
    bounded = limit < _NO_LIMIT
    best = _INF
    total = 0.0
    s = 0
    while True:
        if sub_mean == 0:
            stretch_limit = min(limit, best) if bounded else _INF
        else:
            stretch_limit = count * limit - total if bounded else _INF
        d = _band_dtw(query, seq[s : s + sub_len], window, squared, weights, stretch_limit)
        best = min(best, d)
        total += d
        if sub_mean != 0 and bounded and d > stretch_limit:
            return float(total / count)  # the stretches left cost ≥ 0: a bound above ``limit``
        if s == last:
            break
        s = min(s + sub_hop, last)
    return best if sub_mean == 0 else total / count


_UNWEIGHTED = np.empty((0, 0))
_UNLIMITED = np.empty(0)

FIRST_CHUNK = 64
"""Rows compared in full before the first limit is set (see :func:`keep_best`)."""


def keep_best(
    kernel: Callable[[NDArray[np.int64], FloatArray], FloatArray],
    rows: NDArray[np.int64],
    keep: int,
    penalty: AnyFloats | None = None,
) -> FloatArray:
    """Distances to ``rows`` of which the ``keep`` smallest ``distance + penalty`` are exact.

    ``kernel(rows, limits)`` returns, per row, its distance, or a lower bound of it above
    ``limits[row]`` (early abandoning). The rows are taken in the given order (best guesses
    first: a first stage's order) in chunks of growing size: the first ``max(keep,
    FIRST_CHUNK)`` in full, then each chunk with the limit ``t − penalty``, ``t`` the
    ``keep``-th smallest total so far. ``t`` only falls, so every row abandoned is sure to
    total more than the final ``keep``-th smallest: the top ``keep`` (and their order, ties
    included) are those of the exact distances, and every other value is a lower bound of
    its distance above them.

    Parameters
    ----------
    kernel : callable
    rows : int64 array of shape (r,)
    keep : int
    penalty : ndarray of shape (r,), optional
        Added to the distances to rank them (≥ 0; ≥ ``_NO_LIMIT`` only for rows that can
        never be kept).

    Returns
    -------
    ndarray of shape (r,)
    """
    total = rows.shape[0]
    add = np.zeros(total) if penalty is None else np.asarray(penalty, dtype=np.float64)
    if add.shape != (total,):
        raise ValueError(f"penalty must have one value per row ({total}), got {add.shape}")
    out = np.empty(total)
    done = min(total, max(keep, FIRST_CHUNK))
    out[:done] = kernel(rows[:done], _UNLIMITED)
    step = done
    while done < total:
        scores = out[:done] + add[:done]
        t = float(np.partition(scores, keep - 1)[keep - 1])
        end = min(total, done + step)
        limits = np.ascontiguousarray(t - add[done:end])
        out[done:end] = kernel(rows[done:end], limits)
        done, step = end, step * 2
    return out


def _query_weights(weights: AnyFloats | None, shape: tuple[int, ...]) -> FloatArray:
    if weights is None:
        return _UNWEIGHTED
    w = np.ascontiguousarray(weights, dtype=np.float64)
    if w.shape != shape:
        raise ValueError(f"weights must have the query's shape {shape}, got {w.shape}")
    return w


def band_dtw(
    a: FloatArray,
    b: FloatArray,
    window: int,
    *,
    squared: bool = False,
    weights: AnyFloats | None = None,
) -> float:
    """Banded DTW distance between two sequences.

    Parameters
    ----------
    a : ndarray of shape (n, d)
    b : ndarray of shape (m, d)
    window : int
        Band half-width w in frames around the scaled diagonal (0 = uniform scaling only).
    squared : bool
        Sum squared Euclidean step costs and return √(total / (n + m)) (dtaidistance's cost).
    weights : ndarray of shape (n, d), optional
        Per-frame, per-dimension weights of ``a`` in the step cost.

    Returns
    -------
    float
        Sum of Euclidean step costs along the best path in the band, divided by n + m.
    """
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1]:
        raise ValueError(f"sequences must be (frames, d) with equal d, got {a.shape}, {b.shape}")
    if a.shape[0] == 0 or b.shape[0] == 0:
        raise ValueError("sequences must have at least one frame")
    return float(
        _band_dtw(
            np.ascontiguousarray(a, dtype=np.float64),
            np.ascontiguousarray(b, dtype=np.float64),
            max(0, int(window)),
            squared,
            _query_weights(weights, a.shape),
        )
    )


@dataclass(frozen=True)
class Subsequence:
    """Compare a library sequence much longer than the query by its best stretch.

    A long take holds the query's motion somewhere inside it, among other things (a walk of
    15 s against a walk of 4 s): stretched whole onto the query, its gait would run at several
    times the query's cadence. A sequence longer than ``ratio`` × the query is instead
    compared with every stretch of ``scale`` × the query's length starting ``hop`` frames
    apart (and the last one, ending at its end), and its distance is the best stretch's.

    Attributes
    ----------
    ratio : float
        Sequences up to this many times the query's length are compared whole.
    scale : float
        Stretch length over the query's length.
    hop : int
        Frames between the starts of consecutive stretches.
    reduce : {"min", "mean"}
        The distance is the best stretch's, or the stretches' mean.
    most : int
        At most this many stretches per sequence (the hop widens, evenly); 0: no limit.
    """

    ratio: float = 1.5
    scale: float = 1.0
    hop: int = 8
    reduce: Literal["min", "mean"] = "min"
    most: int = 0

    def frames(self, query_len: int) -> tuple[int, int, int]:
        """(longest sequence compared whole, stretch length, hop) for a query of this length."""
        return (
            math.floor(self.ratio * query_len),
            max(2, round(self.scale * query_len)),
            max(1, self.hop),
        )


class SequenceStore:
    """Variable-length sequences packed in one array, for banded DTW against many at once.

    Parameters
    ----------
    sequences : list of ndarray of shape (n_i, d)
    """

    def __init__(self, sequences: Sequence[AnyFloats]) -> None:
        if not sequences:
            raise ValueError("no sequences")
        self.dims = int(sequences[0].shape[1])
        self.flat = np.ascontiguousarray(
            np.concatenate([np.asarray(s, dtype=np.float64).ravel() for s in sequences])
        )
        sizes = [s.size for s in sequences]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)

    @classmethod
    def from_packed(cls, flat: AnyFloats, offsets: NDArray[np.int64], dims: int) -> SequenceStore:
        """A store over already packed data (float32 or float64, not copied), ``offsets`` in
        elements."""
        store = cls.__new__(cls)
        store.dims, store.flat, store.offsets = dims, np.ascontiguousarray(flat), offsets
        return store

    def __len__(self) -> int:
        return int(self.offsets.shape[0] - 1)

    def distances(
        self,
        query: AnyFloats,
        rows: NDArray[np.int64] | None,
        window: int,
        *,
        squared: bool = False,
        weights: AnyFloats | None = None,
        subsequence: Subsequence | None = None,
        keep: int = 0,
        penalty: AnyFloats | None = None,
    ) -> FloatArray:
        """Banded DTW from ``query`` (n, d) to the sequences ``rows`` (all when None).

        ``weights`` (n, d), optional: the query's step-cost weights (see the module docstring).
        ``subsequence``: compare long sequences by their best stretch (:class:`Subsequence`).
        ``keep`` > 0: only the ``keep`` smallest ``distance + penalty`` need be exact (a
        top-``keep`` search): see :func:`keep_best`. ``penalty`` (one per row, ≥ 0, optional):
        what the caller adds to each distance (a duration gate).
        """
        q = np.ascontiguousarray(query, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != self.dims or q.shape[0] == 0:
            raise ValueError(f"query must be (frames, {self.dims}), got {q.shape}")
        return self._run(
            q, rows, window, squared, weights, np.empty((self.dims, 0)), subsequence, keep, penalty
        )

    def distances_extended(
        self,
        query: AnyFloats,
        rows: NDArray[np.int64] | None,
        window: int,
        *,
        squared: bool,
        weights: AnyFloats,
        basis: AnyFloats,
        subsequence: Subsequence | None = None,
        keep: int = 0,
        penalty: AnyFloats | None = None,
    ) -> FloatArray:
        """Weighted banded DTW against the sequences ``rows``, each extended by ``seq @ basis``.

        ``query`` (n, d + u) is already extended, ``weights`` (n, d + u) weigh its dimensions
        and ``basis`` has shape (d, u): see :mod:`indexer.weighted_steps`. ``keep``,
        ``penalty``: as in :meth:`distances`.
        """
        b = np.ascontiguousarray(basis, dtype=np.float64)
        q = np.ascontiguousarray(query, dtype=np.float64)
        if (
            b.ndim != 2
            or b.shape[0] != self.dims
            or q.shape != (q.shape[0], self.dims + b.shape[1])
        ):
            raise ValueError(
                f"basis must be ({self.dims}, u) and the query (frames, {self.dims} + u), "
                f"got {b.shape} and {q.shape}"
            )
        return self._run(q, rows, window, squared, weights, b, subsequence, keep, penalty)

    def _run(
        self,
        q: FloatArray,
        rows: NDArray[np.int64] | None,
        window: int,
        squared: bool,
        weights: AnyFloats | None,
        basis: FloatArray,
        subsequence: Subsequence | None,
        keep: int = 0,
        penalty: AnyFloats | None = None,
    ) -> FloatArray:
        """The kernel call both public methods share, on a checked query."""
        sub_min, sub_len, sub_hop = (
            subsequence.frames(q.shape[0]) if subsequence is not None else (0, 0, 1)
        )
        sub_mean = int(subsequence is not None and subsequence.reduce == "mean")
        sub_most = subsequence.most if subsequence is not None else 0
        if rows is None:
            rows = np.arange(len(self), dtype=np.int64)
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        w = _query_weights(weights, q.shape)
        window = max(0, int(window))

        def kernel(part: NDArray[np.int64], limits: FloatArray) -> FloatArray:
            out: FloatArray = _band_dtw_many(
                q,
                self.flat,
                self.offsets,
                part,
                window,
                squared,
                w,
                basis,
                sub_min,
                sub_len,
                sub_hop,
                sub_mean,
                sub_most,
                limits,
            )
            return out

        if keep <= 0 or keep >= rows.shape[0]:
            return kernel(rows, _UNLIMITED)
        return keep_best(kernel, rows, keep, penalty)


def warm_up() -> None:
    """Compile the DTW kernels for the store's two element types (cached on disk by numba).

    A cold compile takes seconds (5 s on this 2-core machine, 11 s under load); the server
    runs this at start-up, off the event loop, so that its first query does not pay it.
    """
    query = np.zeros((4, 2))
    for dtype in (np.float32, np.float64):
        store = SequenceStore.from_packed(
            np.zeros(20, dtype=dtype), np.array([0, 4, 20], dtype=np.int64), 2
        )
        store.distances(query, None, 1, squared=True, subsequence=Subsequence(ratio=2.0, most=4))
        store.distances_extended(
            np.zeros((4, 3)),
            None,
            1,
            squared=True,
            weights=np.ones((4, 3)),
            basis=np.zeros((2, 1)),
        )


# --------------------------------------------------------------- stretches of long clips (issue 19)


@numba.njit(cache=True, parallel=True)
def _stretch_tasks(
    query: FloatArray,
    flat: AnyFloats,
    offsets: NDArray[np.int64],
    tasks: NDArray[np.int64],
    out_offsets: NDArray[np.int64],
    window: int,
    squared: bool,
    weights: FloatArray,
    basis: FloatArray,
) -> FloatArray:  # pragma: no cover - jitted
    """Banded DTW against stretches: task t = (row, length, first start, last start, hop).

    The distances of task t are ``out[out_offsets[t]:out_offsets[t + 1]]``, one per start
    ``first, first + hop, …`` up to and including ``last``. ``basis`` with columns: each
    sequence is extended by ``seq @ basis`` (weighted steps, :mod:`indexer.weighted_steps`).
    """
    out = np.empty(out_offsets[-1])
    dims = basis.shape[0]
    extend = basis.shape[1] > 0
    for t in numba.prange(tasks.shape[0]):
        c, length, first = tasks[t, 0], tasks[t, 1], tasks[t, 2]
        last, hop = tasks[t, 3], tasks[t, 4]
        start, end = offsets[c], offsets[c + 1]
        seq = flat[start:end].reshape(((end - start) // dims, dims))
        o = out_offsets[t]
        if extend:
            part = _extend(seq[first : last + length], basis)
            s = 0
            while first + s <= last:
                out[o] = _band_dtw(query, part[s : s + length], window, squared, weights)
                o += 1
                s += hop
        else:
            s = first
            while s <= last:
                out[o] = _band_dtw(query, seq[s : s + length], window, squared, weights)
                o += 1
                s += hop
    return out


def stretch_distances(
    store: SequenceStore,
    query: AnyFloats,
    tasks: NDArray[np.int64],
    window: int,
    *,
    squared: bool = True,
    weights: AnyFloats | None = None,
    basis: AnyFloats | None = None,
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Banded DTW from ``query`` to stretches of the sequences of ``store``.

    Parameters
    ----------
    store : SequenceStore
    query : ndarray of shape (n, d), or (n, d + u) already extended when ``basis`` is given
    tasks : int64 array of shape (t, 5)
        Rows ``(sequence row, stretch length, first start, last start, hop)`` in frames; every
        stretch must lie inside its sequence.
    window : int
        Band half-width in frames.
    weights : ndarray shaped like ``query``, optional
    basis : ndarray of shape (d, u), optional
        Extend the library side by ``seq @ basis`` (see :meth:`SequenceStore.distances_extended`).

    Returns
    -------
    distances : ndarray
        All the stretches' distances, task after task.
    offsets : int64 array of shape (t + 1,)
        Task t's distances are ``distances[offsets[t]:offsets[t + 1]]``.
    """
    q = np.ascontiguousarray(query, dtype=np.float64)
    b = (
        np.empty((store.dims, 0))
        if basis is None
        else np.ascontiguousarray(basis, dtype=np.float64)
    )
    if q.ndim != 2 or q.shape[0] == 0 or q.shape[1] != store.dims + b.shape[1]:
        raise ValueError(f"query must be (frames, {store.dims + b.shape[1]}), got {q.shape}")
    t = np.ascontiguousarray(tasks, dtype=np.int64).reshape(-1, 5)
    lengths = np.diff(store.offsets) // max(store.dims, 1)
    if t.size and (
        (t[:, 0] < 0).any()
        or (t[:, 0] >= len(store)).any()
        or (t[:, 1] < 1).any()
        or (t[:, 2] < 0).any()
        or (t[:, 3] < t[:, 2]).any()
        or (t[:, 4] < 1).any()
        or (t[:, 3] + t[:, 1] > lengths[t[:, 0]]).any()
    ):
        raise ValueError("a stretch task lies outside its sequence")
    counts = (t[:, 3] - t[:, 2]) // t[:, 4] + 1 if t.size else np.zeros(0, dtype=np.int64)
    out_offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    out: FloatArray = _stretch_tasks(
        q,
        store.flat,
        store.offsets,
        t,
        out_offsets,
        max(0, int(window)),
        squared,
        _query_weights(weights, q.shape),
        b,
    )
    return out, out_offsets


@numba.njit(cache=True, nogil=True, fastmath=True)
def _open_end_dtw(
    a: FloatArray, b: FloatArray
) -> tuple[FloatArray, NDArray[np.int64]]:  # pragma: no cover - jitted
    """Subsequence DTW, open begin and end, steps (1, 1), (2, 1), (1, 2), Euclidean step cost.

    Returns, for every end frame j of ``b``, the cheapest path's total cost divided by the
    query's length n (inf where no path ends) and the start frame of that path.
    """
    n, m = a.shape[0], b.shape[0]
    cost = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            d = 0.0
            for k in range(a.shape[1]):
                t = a[i, k] - b[j, k]
                d += t * t
            cost[i, j] = np.sqrt(d)
    acc = np.full((n, m), np.inf)
    start = np.zeros((n, m), dtype=np.int64)
    for j in range(m):
        acc[0, j] = cost[0, j]
        start[0, j] = j
    for i in range(1, n):
        for j in range(1, m):
            best = acc[i - 1, j - 1]
            s = start[i - 1, j - 1]
            if i >= 2 and acc[i - 2, j - 1] < best:
                best = acc[i - 2, j - 1]
                s = start[i - 2, j - 1]
            if j >= 2 and acc[i - 1, j - 2] < best:
                best = acc[i - 1, j - 2]
                s = start[i - 1, j - 2]
            acc[i, j] = best + cost[i, j]
            start[i, j] = s
    return acc[n - 1] / n, start[n - 1]


def open_end_dtw(a: AnyFloats, b: AnyFloats) -> tuple[FloatArray, NDArray[np.int64]]:
    """Plain subsequence DTW of ``a`` (n, d) inside ``b`` (m, d): open begin and end.

    The textbook method (Müller, *Fundamentals of Music Processing*, §7.2), as a baseline for
    subsequence search: steps (1, 1), (2, 1) and (1, 2), so a path's slope is between ½ and 2,
    Euclidean step cost, no band. Returns per end frame j of ``b`` the best cost divided by n
    (inf where no path can end) and the start frame of that path.
    """
    qa = np.ascontiguousarray(a, dtype=np.float64)
    qb = np.ascontiguousarray(b, dtype=np.float64)
    if qa.ndim != 2 or qb.ndim != 2 or qa.shape[1] != qb.shape[1]:
        raise ValueError(f"sequences must be (frames, d) with equal d, got {qa.shape}, {qb.shape}")
    if qa.shape[0] == 0 or qb.shape[0] == 0:
        raise ValueError("sequences must have at least one frame")
    costs, starts = _open_end_dtw(qa, qb)
    return costs, starts
