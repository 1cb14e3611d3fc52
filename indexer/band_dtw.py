"""Banded DTW: dynamic time warping restricted to a band around the time-scaled diagonal.

The step cost is the Euclidean distance between two frames (not its square) and the total is
normalised by n + m. Row i admits only the columns that the diagonal (0, 0)–(n, m) crosses,
widened by w on each side: the two clips are stretched onto each other, then warped by at most
w frames. On Bandai-Namco dataset-2 this lifted mAP from 0.78 (unconstrained) to 0.84 at
w = 4 frames at 15 fps, and each comparison costs O((n + m)·w) instead of O(n·m)
(docs/retrieval.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
AnyFloats = NDArray[np.floating[Any]]
_INF = 1e300


@numba.njit(cache=True, nogil=True, fastmath=True)
def _band_dtw(
    a: FloatArray, b: FloatArray, window: int, squared: bool
) -> float:  # pragma: no cover - jitted
    n, m = a.shape[0], b.shape[0]
    prev = np.empty(m + 1)
    cur = np.empty(m + 1)
    prev[0] = 0.0
    prev_lo, prev_hi = 0, 0
    for i in range(1, n + 1):
        # Row i holds the columns the diagonal (0, 0)–(n, m) crosses, widened by w each side:
        # connected, and nested in w, even when one clip is many times longer than the other.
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
            for k in range(a.shape[1]):
                t = a[i - 1, k] - b[j - 1, k]
                d += t * t
            cur[j] = (d if squared else np.sqrt(d)) + best
            left = cur[j]
        prev, cur = cur, prev
        prev_lo, prev_hi = lo, hi
    if squared:
        return float(np.sqrt(prev[m] / (n + m)))
    return float(prev[m] / (n + m))


@numba.njit(cache=True, parallel=True)
def _band_dtw_many(
    query: FloatArray,
    flat: AnyFloats,
    offsets: NDArray[np.int64],
    rows: NDArray[np.int64],
    window: int,
    squared: bool,
) -> FloatArray:  # pragma: no cover - jitted
    out = np.empty(rows.shape[0])
    dims = query.shape[1]
    for r in numba.prange(rows.shape[0]):
        c = rows[r]
        start, end = offsets[c], offsets[c + 1]
        seq = flat[start:end].reshape(((end - start) // dims, dims))
        out[r] = _band_dtw(query, seq, window, squared)
    return out


def band_dtw(a: FloatArray, b: FloatArray, window: int, *, squared: bool = False) -> float:
    """Banded DTW distance between two sequences.

    Parameters
    ----------
    a : ndarray of shape (n, d)
    b : ndarray of shape (m, d)
    window : int
        Band half-width w in frames around the scaled diagonal (0 = uniform scaling only).
    squared : bool
        Sum squared Euclidean step costs and return √(total / (n + m)) (dtaidistance's cost).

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
        )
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
    ) -> FloatArray:
        """Banded DTW from ``query`` (n, d) to the sequences ``rows`` (all when None)."""
        if rows is None:
            rows = np.arange(len(self), dtype=np.int64)
        q = np.ascontiguousarray(query, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != self.dims or q.shape[0] == 0:
            raise ValueError(f"query must be (frames, {self.dims}), got {q.shape}")
        out: FloatArray = _band_dtw_many(
            q,
            self.flat,
            self.offsets,
            np.ascontiguousarray(rows, dtype=np.int64),
            max(0, int(window)),
            squared,
        )
        return out
