"""Length-normalised multivariate DTW, the retrieval baseline of SPEC §4 (dtaidistance's C code).

Distance (``step_cost="squared"``, the default)
    dtaidistance's ``dtw_ndim`` sums the squared Euclidean distance between matched frames along
    the cheapest warping path and returns the **square root** of that sum. :func:`dtw_distance`
    divides it by ``sqrt(n + m)``: the result is a root-mean-square cost per step (a path has
    between ``max(n, m)`` and ``n + m - 1`` steps), in the unit of the features (cm), and long
    clips are not penalised for their length.

Distance (``step_cost="euclidean"``)
    The path minimises the sum of the (not squared) Euclidean distances of its steps, and that
    sum is divided by ``n + m``: a mean cost per step. Large frame differences weigh less than
    with squares. Leave-one-out on Bandai-Namco dataset-2 (per-clip normalisation, 15 fps) it
    gave mAP 0.780 / P@10 0.801 against 0.749 / 0.763 for the default; on MSR Action3D
    cross-subject 0.467 against 0.496.

Window
    ``window=w`` is dtaidistance's band: for sequences of lengths n and m, cell (i, j) may be on
    the path when ``i - max(0, n - m) - w < j < i + max(0, m - n) + w``. For equal lengths that is
    ``|i - j| < w``: ``w = 1`` allows the diagonal only (the Euclidean distance), ``w = 2`` one
    frame of shift, and so on. ``None`` means no constraint.

Sequences of different frame rates should be brought to one rate first (:func:`resample`), or
the warping has to absorb the rate difference and the length normalisation counts the frames of
the faster clip more.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from dtaidistance import dtw_ndim
from numpy.typing import ArrayLike
from scipy.ndimage import maximum_filter1d, minimum_filter1d

from motion.clip import FloatArray
from motion.normalise import NormalisedMotion

StepCost = Literal["squared", "euclidean"]
STEP_COSTS: tuple[StepCost, ...] = ("squared", "euclidean")
_INNER_DIST: dict[str, str] = {"squared": "squared euclidean", "euclidean": "euclidean"}


def _sequence(values: ArrayLike, name: str) -> FloatArray:
    """A C-contiguous float64 array of shape (n, d), n ≥ 1, finite (what the C code needs)."""
    array = np.ascontiguousarray(values, dtype=np.float64)
    if array.ndim != 2 or array.shape[0] == 0 or array.shape[1] == 0:
        raise ValueError(
            f"{name} must have shape (n_frames, n_dims) with both > 0, got {array.shape}"
        )
    if not np.isfinite(array).all():
        raise ValueError(f"{name} has NaN or infinite values")
    return array


def _sequences(values: Sequence[ArrayLike], name: str) -> list[FloatArray]:
    arrays = [_sequence(v, f"{name}[{k}]") for k, v in enumerate(values)]
    dims = {a.shape[1] for a in arrays}
    if len(dims) > 1:
        raise ValueError(f"{name} mix feature dimensions {sorted(dims)}")
    return arrays


def _window(window: int | None) -> int | None:
    # dtaidistance reads window=0 as "no window" in C but as "nothing allowed" in Python: refuse it.
    if window is not None and (isinstance(window, bool) or int(window) != window or window < 1):
        raise ValueError(f"window must be a positive integer or None, got {window!r}")
    return None if window is None else int(window)


def _inner(step_cost: StepCost) -> str:
    if step_cost not in _INNER_DIST:
        raise ValueError(f"step_cost must be one of {', '.join(STEP_COSTS)}, got {step_cost!r}")
    return _INNER_DIST[step_cost]


def _normalise(raw: FloatArray, steps: FloatArray, step_cost: StepCost) -> FloatArray:
    """Raw dtaidistance distances divided by ``sqrt(n + m)`` (squared) or ``n + m``."""
    scale = np.sqrt(steps) if step_cost == "squared" else steps
    out: FloatArray = np.asarray(raw, dtype=np.float64) / scale
    return out


def _check_dims(query: FloatArray, candidates: list[FloatArray]) -> None:
    if candidates and candidates[0].shape[1] != query.shape[1]:
        raise ValueError(
            f"query has {query.shape[1]} dims, candidates have {candidates[0].shape[1]}"
        )


def raw_dtw(
    a: ArrayLike, b: ArrayLike, *, window: int | None = None, step_cost: StepCost = "squared"
) -> float:
    """dtaidistance's own DTW distance, not length-normalised.

    Parameters
    ----------
    a : array_like of shape (n, d)
    b : array_like of shape (m, d)
    window : int, optional
        dtaidistance's band (see the module docstring); ``None``: unconstrained.
    step_cost : {"squared", "euclidean"}

    Returns
    -------
    float
        ``sqrt(Σ ‖a_i − b_j‖²)`` over the best path (squared), or ``Σ ‖a_i − b_j‖`` (euclidean).
    """
    first, second = _sequence(a, "a"), _sequence(b, "b")
    _check_dims(first, [second])
    inner = _inner(step_cost)
    return float(dtw_ndim.distance_fast(first, second, window=_window(window), inner_dist=inner))


def dtw_distance(
    a: ArrayLike, b: ArrayLike, *, window: int | None = None, step_cost: StepCost = "squared"
) -> float:
    """Length-normalised DTW distance between two multivariate sequences.

    Parameters
    ----------
    a : array_like of shape (n, d)
    b : array_like of shape (m, d)
    window : int, optional
        dtaidistance's band (see the module docstring); ``None``: unconstrained.
    step_cost : {"squared", "euclidean"}

    Returns
    -------
    float
        Squared: ``dtaidistance.dtw_ndim.distance_fast(a, b) / sqrt(n + m)``, the square root of
        the summed squared Euclidean steps of the best path over ``sqrt(n + m)`` (an RMS per
        step). Euclidean: the summed Euclidean steps over ``n + m``.
    """
    raw = raw_dtw(a, b, window=window, step_cost=step_cost)
    steps = np.array([np.shape(a)[0] + np.shape(b)[0]], dtype=np.float64)
    return float(_normalise(np.array([raw]), steps, step_cost)[0])


def _lengths(sequences: list[FloatArray]) -> FloatArray:
    return np.array([s.shape[0] for s in sequences], dtype=np.float64)


def dtw_distances(
    query: ArrayLike,
    candidates: Sequence[ArrayLike],
    *,
    window: int | None = None,
    step_cost: StepCost = "squared",
    parallel: bool = True,
) -> FloatArray:
    """Length-normalised DTW distance from one query to each of many candidates.

    Parameters
    ----------
    query : array_like of shape (n, d)
    candidates : sequence of array_like of shape (m_k, d)
    window : int, optional
        As in :func:`dtw_distance`.
    step_cost : {"squared", "euclidean"}
    parallel : bool
        Spread the candidates over the cores (OpenMP in dtaidistance).

    Returns
    -------
    ndarray of shape (len(candidates),)
        Equal to ``[dtw_distance(query, c, ...) for c in candidates]``.
    """
    q = _sequence(query, "query")
    cands = _sequences(list(candidates), "candidates")
    _check_dims(q, cands)
    if not cands:
        return np.zeros(0)
    k = len(cands)
    # dtaidistance parallelises over the rows of a block: with the query as the only column,
    # every candidate is a row, so the cores share the candidates.
    raw = dtw_ndim.distance_matrix_fast(
        [*cands, q],
        block=((0, k), (k, k + 1)),
        window=_window(window),
        inner_dist=_inner(step_cost),
        compact=True,
        parallel=parallel,
    )
    return _normalise(np.asarray(raw), _lengths(cands) + float(q.shape[0]), step_cost)


def dtw_matrix(
    sequences: Sequence[ArrayLike],
    *,
    window: int | None = None,
    step_cost: StepCost = "squared",
    parallel: bool = True,
) -> FloatArray:
    """All pairwise length-normalised DTW distances (each pair computed once).

    Parameters
    ----------
    sequences : sequence of array_like of shape (n_k, d)
    window : int, optional
        As in :func:`dtw_distance`.
    step_cost : {"squared", "euclidean"}
    parallel : bool
        Use every core (OpenMP in dtaidistance).

    Returns
    -------
    ndarray of shape (len(sequences), len(sequences))
        Symmetric, zero on the diagonal.
    """
    seqs = _sequences(list(sequences), "sequences")
    n = len(seqs)
    out = np.zeros((n, n))
    if n < 2:
        return out
    raw = dtw_ndim.distance_matrix_fast(
        seqs,
        window=_window(window),
        inner_dist=_inner(step_cost),
        compact=True,
        parallel=parallel,
    )
    rows, cols = np.triu_indices(n, k=1)  # dtaidistance's compact order: upper triangle by rows
    lengths = _lengths(seqs)
    out[rows, cols] = _normalise(np.asarray(raw), lengths[rows] + lengths[cols], step_cost)
    out[cols, rows] = out[rows, cols]
    return out


def resample(seq: ArrayLike, fps: float, target_fps: float) -> FloatArray:
    """Resample a sequence in time by linear interpolation.

    The output has ``round(duration * target_fps) + 1`` frames evenly spread from the first input
    frame to the last (``duration = (n - 1) / fps``), so both ends are kept and the effective rate
    differs from ``target_fps`` by at most half a frame over the clip (30 → 15 fps on an odd
    number of frames takes every other frame exactly).

    Parameters
    ----------
    seq : array_like of shape (n, d)
    fps : float
        Frame rate of ``seq``.
    target_fps : float
        Wanted frame rate.

    Returns
    -------
    ndarray of shape (m, d)
    """
    values = _sequence(seq, "seq")
    for name, rate in (("fps", fps), ("target_fps", target_fps)):
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"{name} must be positive and finite, got {rate}")
    n = values.shape[0]
    m = round((n - 1) * target_fps / fps) + 1
    if m == n:
        return values.copy()
    position = np.linspace(0.0, n - 1.0, m)
    low = np.minimum(np.floor(position).astype(np.intp), n - 1)
    high = np.minimum(low + 1, n - 1)
    frac = (position - low)[:, None]
    return np.asarray(values[low] * (1.0 - frac) + values[high] * frac, dtype=np.float64)


def motion_sequence(
    motion: NormalisedMotion,
    *,
    target_fps: float | None = None,
    root_velocity: bool | None = None,
) -> FloatArray:
    """The DTW input of a normalised motion: its frame vectors, optionally resampled.

    Parameters
    ----------
    motion : NormalisedMotion
    target_fps : float, optional
        Resample to this rate; ``None`` keeps the motion's own.
    root_velocity : bool, optional
        Passed to :meth:`NormalisedMotion.frame_vectors` (default: only in clip mode).

    Returns
    -------
    ndarray of shape (n_frames, 60) or (n_frames, 63)
    """
    vectors = motion.frame_vectors(root_velocity=root_velocity)
    if target_fps is None:
        return np.ascontiguousarray(vectors, dtype=np.float64)
    return resample(vectors, motion.fps, target_fps)


def envelope(seq: ArrayLike, window: int | None) -> tuple[FloatArray, FloatArray]:
    """Running lower and upper envelopes of a sequence over the DTW band, per dimension.

    Parameters
    ----------
    seq : array_like of shape (n, d)
    window : int, optional
        dtaidistance's band: frame i sees frames j with ``|i - j| < window``; ``None``: all.

    Returns
    -------
    lower, upper : ndarray of shape (n, d)
    """
    values = _sequence(seq, "seq")
    w = _window(window)
    n = values.shape[0]
    radius = n - 1 if w is None else min(w - 1, n - 1)
    size = 2 * radius + 1
    # 'nearest' pads with the edge frames, which are inside every window that reaches the edge.
    lower = minimum_filter1d(values, size=size, axis=0, mode="nearest")
    upper = maximum_filter1d(values, size=size, axis=0, mode="nearest")
    return np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)


def lb_keogh(
    query: ArrayLike,
    candidate: ArrayLike,
    window: int | None,
    *,
    step_cost: StepCost = "squared",
) -> float:
    """LB_Keogh lower bound of the (un-normalised) multivariate DTW distance :func:`raw_dtw`.

    Every query frame i is matched to at least one candidate frame j with ``|i - j| < window``,
    and that step costs at least the distance e_i from ``q_i`` to the box spanned by the
    candidate's envelopes at i. The bound is ``sqrt(Σ_i e_i²)`` (squared) or ``Σ_i e_i``
    (euclidean).

    Parameters
    ----------
    query : array_like of shape (n, d)
    candidate : array_like of shape (n, d)
        The same length as the query (resample both to a common length first).
    window : int, optional
        As in :func:`dtw_distance`.
    step_cost : {"squared", "euclidean"}

    Returns
    -------
    float
        ``≤ raw_dtw(query, candidate, window=window, step_cost=step_cost)``; divide by
        ``sqrt(2 n)`` (squared) or ``2 n`` (euclidean) to bound :func:`dtw_distance` instead.
    """
    q = _sequence(query, "query")
    c = _sequence(candidate, "candidate")
    if q.shape != c.shape:
        raise ValueError(f"LB_Keogh needs sequences of one shape, got {q.shape} and {c.shape}")
    _inner(step_cost)
    lower, upper = envelope(c, window)
    excess = np.maximum(q - upper, 0.0) + np.maximum(lower - q, 0.0)
    per_frame = np.sum(excess * excess, axis=1)
    if step_cost == "squared":
        return math.sqrt(float(np.sum(per_frame)))
    return float(np.sum(np.sqrt(per_frame)))
