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
The cost is the same banded DTW as :func:`indexer.band_dtw.band_dtw`, the same kernel
(:func:`indexer.band_dtw.shifted_band_dtw`; squared step cost, √(total / (n + m))).

The first stage of a large library (:meth:`indexer.subsequence.StretchSearch.candidates`)
ranks stretches by a segment cost instead (:class:`SegmentStage`): the stretch cut into a
few near-equal segments, Σ_k ‖b̄_k − δ − ā_k‖² · max(n, m) / (n + m), b̄_k the stretch's
segment means (two reads of the running sums each), ā_k the query's, turned to the stretch's
facing bin; the same offset δ as above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from indexer.band_dtw import shifted_band_dtw

FloatArray = NDArray[np.float64]
AnyFloats = NDArray[np.floating[Any]]
_INF = 1e300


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
    limits: FloatArray,
) -> FloatArray:  # pragma: no cover - jitted
    """Distances of stretch i = (rows[i], starts[i], lengths[i]) to ``queries[which[i]]``
    (above ``limits[i]``, when given, a lower bound above it).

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
            limit = limits[i] if limits.shape[0] > 0 else _INF
            out[i] = shifted_band_dtw(
                queries[which[i]], shift, part[:length], window, squared, weights, limit, prev, cur
            )
    return out


@numba.njit(cache=True, nogil=True, fastmath=True)
def _segment_edges(
    length: int, edges: NDArray[np.int64], inv: FloatArray
) -> None:  # pragma: no cover - jitted
    """Where the segments of a stretch of ``length`` frames begin (``edges``, one more than
    segments) and 1 / each segment's length (``inv``)."""
    segments = inv.shape[0]
    for k in range(segments + 1):
        edges[k] = (k * length + segments // 2) // segments
    for k in range(segments):
        inv[k] = 1.0 / max(edges[k + 1] - edges[k], 1)


@numba.njit(cache=True, nogil=True, fastmath=True)
def _segment_cost(
    sums: AnyFloats,
    at: int,
    edges: NDArray[np.int64],
    inv: FloatArray,
    dims: int,
    delta: FloatArray,
    query: FloatArray,
) -> float:  # pragma: no cover - jitted
    """Σ_k ‖mean of the stretch's segment k − δ − query[k]‖² over the first ``dims`` codes;
    the stretch starts at line ``at`` of the running ``sums``, split at ``edges``."""
    total = 0.0
    for k in range(inv.shape[0]):
        a0 = at + edges[k]
        a1 = at + edges[k + 1]
        w = inv[k]
        for j in range(dims):
            v = (sums[a1, j] - sums[a0, j]) * w - delta[j] - query[k, j]
            total += v * v
    return total


@numba.njit(cache=True, nogil=True, fastmath=True)
def _facing_bin(
    cos_sums: AnyFloats,
    sin_sums: AnyFloats,
    at: int,
    length: int,
    cos_yaw: float,
    sin_yaw: float,
    bin_rad: float,
    half: int,
) -> int:  # pragma: no cover - jitted
    """The stretch's mean facing relative to the query's, as an index of the turned queries
    (0 … 2·half: bin −half … half)."""
    c = cos_sums[at + length] - cos_sums[at]
    s = sin_sums[at + length] - sin_sums[at]
    # the stretch's facing turned by −yaw: an angle in (−π, π] without wrapping
    b = int(np.round(math.atan2(s * cos_yaw - c * sin_yaw, c * cos_yaw + s * sin_yaw) / bin_rad))
    return min(max(b, -half), half) + half


@numba.njit(cache=True, parallel=True, fastmath=True)
def _segment_scores(
    rows: NDArray[np.int64],
    starts: NDArray[np.int64],
    lengths: NDArray[np.int64],
    sums: AnyFloats,
    sum_offsets: NDArray[np.int64],
    centred_sums: AnyFloats,
    centred_means: FloatArray,
    cos_sums: AnyFloats,
    sin_sums: AnyFloats,
    queries: FloatArray,
    yaw: float,
    bin_rad: float,
    dims: int,
    n: int,
) -> NDArray[np.float32]:  # pragma: no cover - jitted
    """Segment cost of stretch i = (rows[i], starts[i], lengths[i]) against the segment means
    ``queries[bin]`` (bins, segments, ≥ dims) of the query turned to the stretch's facing bin,
    scaled by max(n, m) / (n + m) as the DTW's path over its normalisation."""
    count = rows.shape[0]
    segments = queries.shape[1]
    half = (queries.shape[0] - 1) // 2
    centring = centred_sums.shape[0] > 0
    out = np.empty(count, dtype=np.float32)
    cy, sy = math.cos(yaw), math.sin(yaw)
    chunk = 1024
    for c in numba.prange((count + chunk - 1) // chunk):
        delta = np.zeros(dims)
        edges = np.zeros(segments + 1, dtype=np.int64)
        inv = np.zeros(segments)
        split = -1
        for i in range(c * chunk, min(count, (c + 1) * chunk)):
            r, s, m = rows[i], starts[i], lengths[i]
            if m != split:
                _segment_edges(m, edges, inv)
                split = m
            at = sum_offsets[r] + s
            if centring:
                for j in range(dims):
                    delta[j] = (centred_sums[at + m, j] - centred_sums[at, j]) / m - (
                        centred_means[r, j]
                    )
            b = _facing_bin(cos_sums, sin_sums, at, m, cy, sy, bin_rad, half) if half > 0 else 0
            cost = _segment_cost(sums, at, edges, inv, dims, delta, queries[b])
            out[i] = cost * max(n, m) / (n + m)
    return out


COARSE_SEGMENTS = 4
"""Segment means of the coarse cost (:func:`_coarse_scores`, written out for them)."""
COARSE_DIMS = 8
"""Leading codes (PCA order) of the coarse cost."""


@numba.njit(cache=True, nogil=True, fastmath=True)
def _fast_atan2(y: float, x: float) -> float:  # pragma: no cover - jitted
    """atan2 within 3e-4 rad (a polynomial on [0, 1], then the octant): a facing bin of the
    coarse stage, several times cheaper than ``math.atan2``."""
    ax, ay = abs(x), abs(y)
    big = max(ax, ay)
    if big == 0.0:
        return 0.0
    a = min(ax, ay) / big
    q = a * a
    r = ((-0.0464964749 * q + 0.15931422) * q - 0.327622764) * q * a + a
    if ay > ax:
        r = 1.5707963267948966 - r
    if x < 0.0:
        r = 3.141592653589793 - r
    return -r if y < 0.0 else r


@numba.njit(cache=True, parallel=True, fastmath=True)
def _coarse_scores(
    tasks: NDArray[np.int64],
    task_offsets: NDArray[np.int64],
    sums: AnyFloats,
    sum_offsets: NDArray[np.int64],
    centred_sums: AnyFloats,
    centred_means: FloatArray,
    cos_sums: AnyFloats,
    sin_sums: AnyFloats,
    queries: FloatArray,
    yaw: float,
    bin_rad: float,
    n: int,
) -> NDArray[np.float32]:  # pragma: no cover - jitted
    """:func:`_segment_scores` with 4 segments and the first 8 codes, of every stretch of the
    tasks ``(row, length, first, last, hop)``, task t's at ``task_offsets[t]`` onwards.

    Written out with constant sizes (the coarse stage scores every stretch of the library:
    a generic loop runs ≈ 4× slower and does not scale over threads).
    """
    half = (queries.shape[0] - 1) // 2
    centring = centred_sums.shape[0] > 0
    out = np.empty(task_offsets[-1], dtype=np.float32)
    cy, sy = math.cos(yaw), math.sin(yaw)
    for t in numba.prange(tasks.shape[0]):
        r, m, first, last, hop = tasks[t, 0], tasks[t, 1], tasks[t, 2], tasks[t, 3], tasks[t, 4]
        scale = max(n, m) / (n + m)
        e1, e2, e3 = (m + 2) // 4, (2 * m + 2) // 4, (3 * m + 2) // 4
        w0, w1 = 1.0 / max(e1, 1), 1.0 / max(e2 - e1, 1)
        w2, w3 = 1.0 / max(e3 - e2, 1), 1.0 / max(m - e3, 1)
        base = sum_offsets[r]
        inv_m = 1.0 / m
        i = task_offsets[t]
        for s in range(first, last + 1, hop):
            at = base + s
            b = 0
            if half > 0:
                c = cos_sums[at + m] - cos_sums[at]
                si = sin_sums[at + m] - sin_sums[at]
                b = int(np.round(_fast_atan2(si * cy - c * sy, c * cy + si * sy) / bin_rad))
                b = min(max(b, -half), half) + half
            total = 0.0
            for j in range(8):
                delta = 0.0
                if centring:
                    delta = (centred_sums[at + m, j] - centred_sums[at, j]) * inv_m - (
                        centred_means[r, j]
                    )
                p0, p1, p2 = sums[at, j], sums[at + e1, j], sums[at + e2, j]
                p3, p4 = sums[at + e3, j], sums[at + m, j]
                v0 = (p1 - p0) * w0 - delta - queries[b, 0, j]
                v1 = (p2 - p1) * w1 - delta - queries[b, 1, j]
                v2 = (p3 - p2) * w2 - delta - queries[b, 2, j]
                v3 = (p4 - p3) * w3 - delta - queries[b, 3, j]
                total += v0 * v0 + v1 * v1 + v2 * v2 + v3 * v3
            out[i] = total * scale
            i += 1
    return out


def segment_means(sequence: AnyFloats, segments: int) -> FloatArray:
    """The means of ``segments`` consecutive near-equal parts of a sequence (segments, d),
    split as the kernels split a stretch."""
    seq = np.asarray(sequence, dtype=np.float64)
    n = seq.shape[0]
    edges = [(k * n + segments // 2) // segments for k in range(segments + 1)]
    return np.stack(
        [seq[edges[k] : max(edges[k + 1], edges[k] + 1)].mean(axis=0) for k in range(segments)]
    )


@dataclass
class SegmentStage:
    """What a segment-means stage reads: the store's running sums (:func:`running_sums`, or
    their first codes in float32 for a coarse stage: a tenth of the memory traffic), the same
    projected by the stance centring (``sums @ centre``) and the running sums of each frame's
    facing (cos, sin), all packed like ``sums``."""

    sums: NDArray[np.floating[Any]]
    sum_offsets: NDArray[np.int64]
    centred_sums: NDArray[np.floating[Any]]
    centred_means: FloatArray
    cos_sums: NDArray[np.floating[Any]]
    sin_sums: NDArray[np.floating[Any]]

    def leading(self, dims: int) -> SegmentStage:
        """The stage on the first ``dims`` codes, in float32 (running sums of a take stay
        within float32's 7 digits of the segment means' differences)."""

        def cut(a: NDArray[np.floating[Any]]) -> NDArray[np.float32]:
            return np.ascontiguousarray(a[:, :dims] if a.shape[0] else a, dtype=np.float32)

        return SegmentStage(
            cut(self.sums),
            self.sum_offsets,
            cut(self.centred_sums),
            np.ascontiguousarray(self.centred_means[:, :dims] if self.centred_means.size else
                                 self.centred_means),
            np.ascontiguousarray(self.cos_sums, dtype=np.float32),
            np.ascontiguousarray(self.sin_sums, dtype=np.float32),
        )  # fmt: skip

    def scores(
        self,
        queries: FloatArray,
        yaw: float,
        bin_rad: float,
        n: int,
        dims: int,
        *,
        tasks: NDArray[np.int64] | None = None,
        task_offsets: NDArray[np.int64] | None = None,
        stretches: tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]] | None = None,
    ) -> NDArray[np.float32]:
        """Segment costs of the stretches of ``tasks`` or of explicit ``stretches`` (rows,
        starts, lengths) against ``queries`` (2·h + 1, segments, d): the segment means of the
        query turned to facing bins −h … h (h = 0: unturned)."""
        q = np.ascontiguousarray(queries, dtype=np.float64)
        dims = max(1, min(int(dims), self.sums.shape[1], q.shape[2]))
        arrays = (
            self.sums, self.sum_offsets, self.centred_sums, self.centred_means,
            self.cos_sums, self.sin_sums, q,
        )  # fmt: skip
        if stretches is not None:
            r, s, m = (np.ascontiguousarray(a, dtype=np.int64) for a in stretches)
            out: NDArray[np.float32] = _segment_scores(
                r, s, m, *arrays, float(yaw), float(bin_rad), dims, int(n)
            )
            return out
        if tasks is None or task_offsets is None:
            raise ValueError("give tasks and their offsets, or stretches")
        if q.shape[1] != COARSE_SEGMENTS or dims != COARSE_DIMS:
            raise ValueError(f"the tasks' scores are coarse: {COARSE_SEGMENTS} segments, "
                             f"{COARSE_DIMS} codes, got {q.shape[1]}, {dims}")  # fmt: skip
        t = np.ascontiguousarray(tasks, dtype=np.int64)
        o = np.ascontiguousarray(task_offsets, dtype=np.int64)
        out = _coarse_scores(t, o, *arrays, float(yaw), float(bin_rad), int(n))
        return out


_EMPTY = np.empty((0, 0))


@numba.njit(cache=True, parallel=True, fastmath=True)
def _spreads(
    sums: FloatArray,
    square_sums: FloatArray,
    first: NDArray[np.int64],
    lengths: NDArray[np.int64],
    out: FloatArray,
) -> None:  # pragma: no cover - jitted
    """``out[i]``: the total variance of the codes of frames ``first[i] … first[i] +
    lengths[i] − 1`` of the running sums (their mean squared norm less their mean's)."""
    dims = sums.shape[1]
    for i in numba.prange(first.shape[0]):
        a, b, n = first[i], first[i] + lengths[i], float(lengths[i])
        mean_sq = 0.0
        for d in range(dims):
            mean = (sums[b, d] - sums[a, d]) / n
            mean_sq += mean * mean
        out[i] = max((square_sums[b] - square_sums[a]) / n - mean_sq, 0.0)


def stretch_spreads(
    sums: FloatArray, square_sums: FloatArray, first: NDArray[np.int64], lengths: NDArray[np.int64]
) -> FloatArray:
    """σ² of every stretch from the running sums of its codes (``sums``, as
    :func:`running_sums` lays them out) and of their squared norms (``square_sums``, the same
    layout): ``first`` is each stretch's first line in them (its row's offset plus its start).
    """
    out = np.empty(first.shape[0])
    if first.shape[0]:
        _spreads(
            sums,
            np.ascontiguousarray(square_sums, dtype=np.float64),
            np.ascontiguousarray(first, dtype=np.int64),
            np.ascontiguousarray(lengths, dtype=np.int64),
            out,
        )
    return out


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
    limits: AnyFloats | None = None,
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
    limits : ndarray of shape (s,), optional
        Early abandoning: a stretch whose distance exceeds its limit may get a lower bound of
        it that exceeds the limit instead (exact at or below it).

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
    lim = np.zeros(0) if limits is None else np.ascontiguousarray(limits, dtype=np.float64)
    if limits is not None and lim.shape != r.shape:
        raise ValueError(f"limits must be ({r.shape[0]},), got {lim.shape}")
    out: FloatArray = _stretches(
        q, idx, flat, offsets, dims, r, s, n, max(0, int(window)), squared, w, b,
        sums, sum_offsets, means, np.ascontiguousarray(centre, dtype=np.float64),
        np.minimum(lim, _INF),
    )  # fmt: skip
    return out
