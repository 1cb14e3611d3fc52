"""Thread settings for numeric work on a small shared machine (BLAS, FAISS)."""

from __future__ import annotations

from contextlib import AbstractContextManager
from typing import Any, cast

from threadpoolctl import threadpool_limits


def one_blas_thread() -> AbstractContextManager[Any]:
    """Run the block with one BLAS thread.

    The learned models solve many small dense problems (a few hundred rows): one thread is
    fastest, and several on a shared 2-core machine oversubscribe it (measured: synthesis
    training 859 s with OpenBLAS's 2 threads at load 7, against ~40 s with one).
    """
    return cast(AbstractContextManager[Any], threadpool_limits(limits=1))


def single_thread_faiss() -> None:
    """Make FAISS search on one thread; called where an index is built or opened.

    FAISS's OpenMP threads spin for a while after each search and starve the numba DTW threads
    that re-rank next (200 candidates at 3,000 clips: 5.2 ms → 2.9 ms with a one-thread FAISS);
    a flat scan of 10⁵ embeddings takes ~10 ms on one thread anyway.
    """
    import faiss

    if faiss.omp_get_max_threads() != 1:
        faiss.omp_set_num_threads(1)
