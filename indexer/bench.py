"""Encoding benchmark: :func:`indexer.omp.batch_omp` against scikit-learn, same frames, one run.

Frames come from the project's generated sample library (clip-normalised frame vectors, 63
dimensions with the root velocity); unless a dictionary is given, its atoms are other frames of the
same library, mean-removed and normalised. Both implementations code the same frames with the same
dictionary in the same process; numba is warmed up first, so compile time is reported separately
and excluded from the rates, which are medians over ``repeats`` runs.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import Any, TypedDict

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from indexer.omp import batch_omp, jit_cache_misses, sklearn_omp
from motion.pipeline import read_normalised
from motion.sample_data import generate_library

FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.int32]
Encoder = Callable[[FloatArray, FloatArray, int], tuple[IndexArray, FloatArray]]

SETTINGS: tuple[tuple[int, int], ...] = ((700, 35), (128, 5))
"""(n_atoms, n_nonzero): the thesis's q = 700, m = 35, and the tuned q = 128, m = 5."""
_WARMUP_FRAMES = 256


@lru_cache(maxsize=4)
def _library_frames(clips_per_class: int, seed: int) -> FloatArray:
    """All clip-normalised frame vectors of a generated library, shape (n_frames, 63)."""
    with tempfile.TemporaryDirectory(prefix="mocap-bench-") as tmp:
        samples = generate_library(Path(tmp), clips_per_class=clips_per_class, seed=seed)
        vectors = [read_normalised(s.path, mode="clip").frame_vectors() for s in samples]
    frames = np.ascontiguousarray(np.concatenate(vectors, axis=0), dtype=np.float64)
    frames.setflags(write=False)
    return frames


def _centred(center: bool | None, dictionary: ArrayLike | None) -> bool:
    """Whether frames are mean-removed: by default only when the atoms are built here."""
    return dictionary is None if center is None else center


def bench_data(
    *,
    n_frames: int = 20000,
    n_atoms: int = 700,
    seed: int = 0,
    clips_per_class: int = 6,
    dictionary: ArrayLike | None = None,
    center: bool | None = None,
) -> tuple[FloatArray, FloatArray, int]:
    """The dictionary and frames of one benchmark run.

    Library frames are shuffled; unless ``dictionary`` is given, the first ``n_atoms`` distinct
    ones, mean-removed (library mean) and normalised, become the atoms, and the frames to code
    are drawn from the rest: a random subset, or all of them tiled and shuffled when fewer than
    ``n_frames`` remain.

    Parameters
    ----------
    n_frames, n_atoms, seed, clips_per_class
        See :func:`bench_encode`.
    dictionary : array_like of shape (63, n_atoms), optional
        Use these atoms; the frames are then drawn from the whole library.
    center : bool, optional
        Remove the library mean from the frames to code; by default only when the atoms are
        built here (they are mean-removed too).

    Returns
    -------
    dictionary : ndarray of shape (n_features, n_atoms)
    frames : ndarray of shape (n_frames, n_features)
    library_frames : int
        Frames in the generated library.
    """
    library = _library_frames(clips_per_class, seed)
    rng = np.random.default_rng(seed)
    mean = library.mean(axis=0)
    order = rng.permutation(library.shape[0])
    if dictionary is None:
        centred = library[order] - mean
        norms = np.linalg.norm(centred, axis=1)
        # Distinct poses only: identical atoms tie on |α| and make the two codes differ arbitrarily.
        _, first = np.unique(np.round(library[order], 6), axis=0, return_index=True)
        usable = np.sort(first[norms[first] > 1e-9])
        if usable.size < n_atoms:
            raise ValueError(f"the library has only {usable.size} distinct frames")
        chosen = usable[:n_atoms]
        D = np.ascontiguousarray((centred[chosen] / norms[chosen, None]).T)
        pool = np.delete(order, chosen)
    else:
        D = np.ascontiguousarray(dictionary, dtype=np.float64)
        if D.ndim != 2 or D.shape[0] != library.shape[1]:
            raise ValueError(
                f"dictionary must have shape ({library.shape[1]}, n_atoms), got {D.shape}"
            )
        pool = order
    if pool.size >= n_frames:
        picked = rng.choice(pool, size=n_frames, replace=False)
    else:
        picked = rng.permutation(np.resize(pool, n_frames))
    frames = library[picked]
    if _centred(center, dictionary):
        frames = frames - mean
    return D, np.ascontiguousarray(frames), int(library.shape[0])


def _timed(
    encode: Encoder, D: FloatArray, X: FloatArray, m: int, repeats: int
) -> tuple[float, float, tuple[IndexArray, FloatArray]]:
    """Median wall time and median process CPU time over ``repeats`` runs, and the last result."""
    wall: list[float] = []
    cpu: list[float] = []
    result: tuple[IndexArray, FloatArray] | None = None
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        result = encode(D, X, m)
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    assert result is not None
    return statistics.median(wall), statistics.median(cpu), result


def _canonical(
    indices: IndexArray, coefs: FloatArray, n_atoms: int
) -> tuple[IndexArray, FloatArray]:
    """Codes sorted by atom index within each row, padding (as ``n_atoms``) last."""
    keyed = np.where(indices < 0, n_atoms, indices)
    order = np.argsort(keyed, axis=1, kind="stable")
    return np.take_along_axis(keyed, order, axis=1), np.take_along_axis(coefs, order, axis=1)


class CodeAgreement(TypedDict):
    """See :func:`compare_codes`."""

    support_agreement: float
    coef_max_abs_diff: float | None
    coef_max_rel_diff: float | None


def compare_codes(
    ours: tuple[IndexArray, FloatArray], reference: tuple[IndexArray, FloatArray], n_atoms: int
) -> CodeAgreement:
    """How far two padded codings of the same frames agree.

    Returns
    -------
    dict
        ``support_agreement`` (fraction of frames with equal support sets),
        ``coef_max_abs_diff`` and ``coef_max_rel_diff`` (largest coefficient difference over the
        agreeing frames, absolute and relative to that frame's largest coefficient; None when no
        frame agrees, so that the result stays strict JSON).
    """
    idx_a, val_a = _canonical(*ours, n_atoms)
    idx_b, val_b = _canonical(*reference, n_atoms)
    if idx_a.shape != idx_b.shape:
        raise ValueError(f"code shapes differ: {idx_a.shape} and {idx_b.shape}")
    same = np.all(idx_a == idx_b, axis=1)
    if not same.any():
        return {"support_agreement": 0.0, "coef_max_abs_diff": None, "coef_max_rel_diff": None}
    diff = np.abs(val_a[same] - val_b[same]).max(axis=1)
    scale = np.maximum(np.abs(val_b[same]).max(axis=1), np.finfo(np.float64).tiny)
    return {
        "support_agreement": float(same.mean()),
        "coef_max_abs_diff": float(diff.max()),
        "coef_max_rel_diff": float((diff / scale).max()),
    }


def _blas_threads() -> int | None:
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return None
    counts = [int(p["num_threads"]) for p in threadpool_info() if p.get("user_api") == "blas"]
    return max(counts) if counts else None


def bench_encode(
    *,
    n_frames: int = 20000,
    n_atoms: int = 700,
    n_nonzero: int = 35,
    seed: int = 0,
    repeats: int = 3,
    dictionary: ArrayLike | None = None,
    clips_per_class: int = 6,
    center: bool | None = None,
    single_thread_reference: bool = True,
) -> dict[str, Any]:
    """Time Batch-OMP against scikit-learn's ``orthogonal_mp_gram`` on the same frames.

    Parameters
    ----------
    n_frames : int
        Frames to code.
    n_atoms : int
        Atoms of the generated dictionary (ignored when ``dictionary`` is given).
    n_nonzero : int
        Non-zeros per code, m.
    seed : int
        Library, atom choice and frame choice.
    repeats : int
        Timed runs per implementation; rates are from the median time.
    dictionary : array_like of shape (63, n_atoms), optional
        A learned dictionary (e.g. from K-SVD) to use instead of library frames.
    clips_per_class : int
        Size of the generated library.
    center : bool, optional
        Remove the library mean from the frames; by default only with the generated dictionary,
        whose atoms are mean-removed.
    single_thread_reference : bool
        Also time scikit-learn under ``threadpoolctl.threadpool_limits(1)`` when available.

    Returns
    -------
    dict
        JSON-able: ``frames``, ``n_atoms``, ``n_nonzero``, ``frames_per_s``,
        ``sklearn_frames_per_s``, ``ratio`` (wall-clock rates from the median times),
        ``support_agreement``, ``coef_max_abs_diff``, ``coef_max_rel_diff``,
        ``frames_per_cpu_s`` and ``sklearn_frames_per_cpu_s`` (per second of process CPU time,
        all threads), ``cores``, ``repeats``, ``jit_compile_s`` (the first call, which compiles
        or loads the numba cache), ``jit_cache_hit``, thread counts, the 1-minute load average
        at the end (other processes on the machine skew the rates), and, with the single-thread
        reference, ``sklearn_1thread_frames_per_s``, ``ratio_vs_1thread`` and
        ``sklearn_1thread_frames_per_cpu_s``.
    """
    if repeats < 1:
        raise ValueError(f"repeats must be at least 1, got {repeats}")
    D, X, library_frames = bench_data(
        n_frames=n_frames,
        n_atoms=n_atoms,
        seed=seed,
        clips_per_class=clips_per_class,
        dictionary=dictionary,
        center=center,
    )
    q = int(D.shape[1])
    start = time.perf_counter()
    batch_omp(D, X[:_WARMUP_FRAMES], n_nonzero)
    jit_s = time.perf_counter() - start
    misses = jit_cache_misses()
    sklearn_omp(D, X[:_WARMUP_FRAMES], n_nonzero)  # its first call pays lazy set-up too
    t_ours, cpu_ours, ours = _timed(batch_omp, D, X, n_nonzero, repeats)
    t_ref, cpu_ref, ref = _timed(sklearn_omp, D, X, n_nonzero, repeats)
    n = int(X.shape[0])
    result: dict[str, Any] = {
        "frames": n,
        "n_features": int(D.shape[0]),
        "n_atoms": q,
        "n_nonzero": n_nonzero,
        "frames_per_s": n / t_ours,
        "sklearn_frames_per_s": n / t_ref,
        "ratio": t_ref / t_ours,
        "frames_per_cpu_s": n / cpu_ours,
        "sklearn_frames_per_cpu_s": n / cpu_ref,
        **compare_codes(ours, ref, q),
        "cores": os.cpu_count(),
        "load_avg_1min": os.getloadavg()[0],
        "numba_threads": numba.get_num_threads(),
        "blas_threads": _blas_threads(),
        "repeats": repeats,
        "jit_compile_s": jit_s,
        "jit_cache_hit": misses == 0,
        "library_frames": library_frames,
        "dictionary": "given" if dictionary is not None else "library frames",
        "centered": _centred(center, dictionary),
    }
    if single_thread_reference:
        try:
            from threadpoolctl import threadpool_limits
        except ImportError:
            pass
        else:
            with threadpool_limits(1):
                t_ref1, cpu_ref1, _ = _timed(sklearn_omp, D, X, n_nonzero, repeats)
            result["sklearn_1thread_frames_per_s"] = n / t_ref1
            result["ratio_vs_1thread"] = t_ref1 / t_ours
            result["sklearn_1thread_frames_per_cpu_s"] = n / cpu_ref1
    return result


def bench_encode_suite(**options: Any) -> list[dict[str, Any]]:
    """:func:`bench_encode` at each of :data:`SETTINGS` (q = 700, m = 35, then q = 128, m = 5).

    ``options`` are passed through (not ``n_atoms``, ``n_nonzero`` or ``dictionary``).
    """
    return [bench_encode(n_atoms=q, n_nonzero=m, **options) for q, m in SETTINGS]
