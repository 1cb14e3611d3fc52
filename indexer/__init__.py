"""Offline indexer: sparse coding, temporal pyramid descriptors, index bundles."""

import faiss

# FAISS's OpenMP threads spin for a while after each search and starve the numba DTW threads
# that re-rank next (200 candidates at 3,000 clips: 5.2 ms → 2.9 ms with a one-thread FAISS);
# a flat scan of 10⁵ embeddings takes ~10 ms on one thread anyway.
faiss.omp_set_num_threads(1)
