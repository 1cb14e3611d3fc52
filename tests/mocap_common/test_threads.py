"""Thread settings: one BLAS thread inside the block; FAISS on one thread once an index opens."""

from __future__ import annotations

import subprocess
import sys

from threadpoolctl import threadpool_info

from mocap_common.threads import one_blas_thread


def test_one_blas_thread_limits_the_block_only() -> None:
    before = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
    with one_blas_thread():
        assert all(p["num_threads"] == 1 for p in threadpool_info() if p["user_api"] == "blas")
    assert [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"] == before


def test_importing_the_indexer_leaves_faiss_alone_until_an_index_is_built() -> None:
    script = (
        "import faiss, numpy as np\n"
        "n = faiss.omp_get_max_threads()\n"
        "import indexer, indexer.bundle, indexer.engine\n"
        "assert faiss.omp_get_max_threads() == n, 'an import changed the thread count'\n"
        "from mocap_common.threads import single_thread_faiss\n"
        "single_thread_faiss()\n"
        "assert faiss.omp_get_max_threads() == 1\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
