"""The bundle's first stage at scale: exact (flat) for small libraries, IVF above a size.

A bundle's vector index (``vectors.faiss``) is one of two kinds:

* ``flat`` — ``IndexIDMap2`` over ``IndexFlat``: every vector is compared, the answer is exact.
  Every bundle written before this module existed is of this kind (its manifest has no
  ``index.first_stage`` entry) and keeps searching this way.
* ``ivf-flat`` — ``IndexIVFFlat`` (clip ids stored in the inverted lists, a hash-table direct
  map for reconstruction and removal): a coarse k-means quantizer of ``nlist`` centroids, and a
  query scans the vectors of its ``nprobe`` nearest lists only. The lists hold the full
  float32 vectors, so nothing is quantized: ``nprobe = nlist`` returns the exact answer.

:class:`AnnPolicy` decides which kind a bundle of ``n`` clips gets when a writer commits
(``flat_up_to``, measured: docs/BENCHMARKS.md "Query latency at 10⁶ clips"), and with what
``nlist``/``nprobe``; the chosen :class:`IvfSetting` is recorded in the manifest
(``index.first_stage``), so a bundle searches with the setting it was built with, whatever the
policy of the software that opens it. An IVF bundle that grows is added to (no retraining)
until it holds ``retrain_growth`` times the clips its quantizer was trained on, then the
quantizer is learned again on a sample of all its vectors.

Filters (``allowed_ids``) stay exact when few clips are allowed (their vectors are compared
directly, ``exact_below``); for larger allowed sets the IVF scan takes an ``IDSelectorBatch``
and ``nprobe`` grows with the fraction filtered out, so about as many allowed vectors are
scanned as an unfiltered query scans.

Why IVF and not HNSW: the IVF index supports removal (``mocap index remove``), trains in
seconds on a sample, has an exact mode with the same index and keeps its recall under
filters; HNSW (faiss ``IndexHNSWFlat``) supports none of removal and exact mode, and its
graph links add ``2 M`` int32 per vector on top of the vectors.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, Literal

import faiss
import numpy as np
from numpy.typing import NDArray

from mocap_common.threads import single_thread_faiss

IdArray = NDArray[np.int64]
Float32Array = NDArray[np.float32]
Kind = Literal["flat", "ivf-flat"]
_FAISS: Any = faiss  # the stubs lack DirectMap

HASHTABLE: int = int(_FAISS.DirectMap.Hashtable)
"""The direct-map type of an IVF first stage (reconstruction and removal by clip id)."""

KMEANS_ITERATIONS = 10
"""k-means iterations of the coarse quantizer (FAISS's default is 25; 10 are enough here)."""

MAX_NLIST = 65_536
"""Upper bound on the coarse centroids (bounds training time and the manifest's values)."""


class FirstStageError(ValueError):
    """A manifest's ``index.first_stage`` entry is malformed (the bundle is then corrupt)."""


@dataclass(frozen=True)
class IvfSetting:
    """The parameters an IVF first stage was built with (the manifest's ``index.first_stage``).

    Attributes
    ----------
    nlist : int
        Coarse centroids (inverted lists).
    nprobe : int
        Lists scanned per query.
    trained_on : int
        Clips in the bundle when the quantizer was learned (a sample of at most
        ``train_size`` of them was used).
    train_size : int
        Training sample size.
    seed : int
        Seed of the training sample and of k-means.
    """

    nlist: int
    nprobe: int
    trained_on: int
    train_size: int
    seed: int = 0

    kind: Literal["ivf-flat"] = "ivf-flat"

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: Any) -> IvfSetting:
        if not isinstance(data, Mapping) or data.get("kind") != "ivf-flat":
            found = data.get("kind") if isinstance(data, Mapping) else type(data).__name__
            raise FirstStageError(f"unknown first stage {found!r} (known: flat, ivf-flat)")
        try:
            values = {k: data[k] for k in ("nlist", "nprobe", "trained_on", "train_size", "seed")}
        except KeyError as exc:
            raise FirstStageError(f"first_stage lacks {exc.args[0]!r}") from None
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in values.values()):
            raise FirstStageError(f"first_stage values must be integers: {values}")
        setting = cls(**values)
        if not (1 <= setting.nlist <= MAX_NLIST and 1 <= setting.nprobe <= setting.nlist):
            raise FirstStageError(f"first_stage needs 1 ≤ nprobe ≤ nlist ≤ {MAX_NLIST}: {values}")
        if setting.trained_on < 0 or setting.train_size < 1:
            raise FirstStageError(f"first_stage counts must be positive: {values}")
        return setting


def setting_of(index_entry: Mapping[str, Any]) -> IvfSetting | None:
    """The IVF setting of a manifest's ``index`` entry; None for a flat bundle (or an old one)."""
    raw = index_entry.get("first_stage")
    if raw is None or (isinstance(raw, Mapping) and raw.get("kind") == "flat"):
        return None
    return IvfSetting.from_json(raw)


@dataclass(frozen=True)
class AnnPolicy:
    """Which first stage a bundle of ``n`` clips gets, and its parameters.

    Attributes
    ----------
    flat_up_to : int
        Bundles of at most this many clips keep the exact flat index; 0 makes every non-empty
        bundle IVF, and a very large value keeps every bundle flat.
    lists_per_sqrt : float
        ``nlist = lists_per_sqrt * sqrt(n)`` (rounded, within ``[min_nlist, MAX_NLIST]``).
    min_nlist : int
    probe_fraction : float
        ``nprobe = ceil(probe_fraction * nlist)``, at least ``min_nprobe``.
    min_nprobe : int
    train_size : int
        Vectors sampled to learn the quantizer (at least 39 per list are taken when that is
        more, FAISS's own lower bound for k-means).
    retrain_growth : float
        An IVF bundle is retrained when it holds this many times the clips it was trained on
        (or fewer than ``1 / retrain_growth`` of them).
    exact_below : int
        A filtered search that allows at most this many clips compares their vectors exactly.
    seed : int
    nlist, nprobe : int, optional
        Fixed values instead of the rules above (a benchmark's choice).
    """

    flat_up_to: int = 50_000
    lists_per_sqrt: float = 1.0
    min_nlist: int = 64
    probe_fraction: float = 1 / 32
    min_nprobe: int = 16
    train_size: int = 100_000
    retrain_growth: float = 4.0
    exact_below: int = 20_000
    seed: int = 0
    nlist: int | None = None
    nprobe: int | None = None

    def __post_init__(self) -> None:
        if self.flat_up_to < 0 or self.min_nlist < 1 or self.min_nprobe < 1:
            raise ValueError("flat_up_to ≥ 0, min_nlist ≥ 1 and min_nprobe ≥ 1 are required")
        if not (self.lists_per_sqrt > 0 and 0 < self.probe_fraction <= 1):
            raise ValueError("lists_per_sqrt > 0 and 0 < probe_fraction ≤ 1 are required")
        if self.train_size < 1 or self.retrain_growth <= 1 or self.exact_below < 0:
            raise ValueError("train_size ≥ 1, retrain_growth > 1, exact_below ≥ 0 required")

    def setting(self, n: int) -> IvfSetting | None:
        """The first stage for ``n`` clips: None (flat) or a fresh IVF setting."""
        if n <= self.flat_up_to or n == 0:
            return None
        nlist = round(self.lists_per_sqrt * math.sqrt(n)) if self.nlist is None else self.nlist
        nlist = max(1, min(MAX_NLIST, max(self.min_nlist if self.nlist is None else 1, nlist), n))
        nprobe = max(self.min_nprobe, math.ceil(self.probe_fraction * nlist))
        nprobe = min(nlist, nprobe if self.nprobe is None else max(1, self.nprobe))
        return IvfSetting(
            nlist=nlist, nprobe=nprobe, trained_on=n, train_size=self.train_size, seed=self.seed
        )

    def keeps(self, current: IvfSetting | None, n: int) -> bool:
        """Whether an index built with ``current`` can take ``n`` clips without a rebuild."""
        wanted = self.setting(n)
        if current is None or wanted is None:
            return current is None and wanted is None
        grown = n / max(current.trained_on, 1)
        return 1 / self.retrain_growth <= grown <= self.retrain_growth


DEFAULT_POLICY = AnnPolicy()


# ------------------------------------------------------------------------------ building


def flat_index(dim: int, metric: int) -> Any:
    """An empty exact index: ``IndexIDMap2`` over ``IndexFlat``."""
    single_thread_faiss()
    return faiss.IndexIDMap2(faiss.IndexFlat(dim, metric))


def is_ivf(index: Any) -> bool:
    return isinstance(index, faiss.IndexIVFFlat)


def build_ivf(
    vectors: Float32Array, ids: IdArray, metric: int, setting: IvfSetting
) -> faiss.IndexIVFFlat:
    """Train an IVF-flat index on a sample of ``vectors`` and add all of them under ``ids``."""
    single_thread_faiss()
    vectors = np.ascontiguousarray(vectors, dtype=np.float32)
    n, dim = vectors.shape
    if n < setting.nlist:
        raise ValueError(f"{n} vectors cannot train {setting.nlist} lists")
    quantizer = faiss.IndexFlat(dim, metric)
    index = faiss.IndexIVFFlat(quantizer, dim, setting.nlist, metric)
    rng = np.random.default_rng(setting.seed)
    size = min(n, max(setting.train_size, 39 * setting.nlist))
    sample = vectors if size >= n else vectors[np.sort(rng.choice(n, size, replace=False))]
    index.cp.seed = setting.seed
    index.cp.niter = KMEANS_ITERATIONS
    index.cp.max_points_per_centroid = max(256, math.ceil(size / setting.nlist))
    index.train(sample)
    index.set_direct_map_type(HASHTABLE)
    index.nprobe = setting.nprobe
    add_vectors(index, vectors, ids)
    return index


def add_vectors(index: Any, vectors: Float32Array, ids: IdArray) -> None:
    """Add vectors under ``ids`` (either kind), in chunks that bound temporary memory."""
    step = 65_536
    for start in range(0, len(ids), step):
        index.add_with_ids(
            np.ascontiguousarray(vectors[start : start + step], dtype=np.float32),
            np.ascontiguousarray(ids[start : start + step], dtype=np.int64),
        )


def stored_ids(index: Any) -> IdArray:
    """The ids an index holds, ascending."""
    if is_ivf(index):
        lists = index.invlists
        parts = [
            faiss.rev_swig_ptr(lists.get_ids(j), lists.list_size(j)).copy()
            for j in range(index.nlist)
            if lists.list_size(j)
        ]
        out: IdArray = np.sort(np.concatenate(parts)) if parts else np.empty(0, np.int64)
        return out
    found: IdArray = np.sort(faiss.vector_to_array(index.id_map).astype(np.int64))
    return found


def reconstruct(index: Any, ids: IdArray) -> Float32Array:
    """The stored vectors of ``ids`` (all present), shape ``(len(ids), d)``."""
    if len(ids) == 0:
        return np.empty((0, index.d), np.float32)
    out: Float32Array = index.reconstruct_batch(np.ascontiguousarray(ids, dtype=np.int64))
    return out


# ------------------------------------------------------------------------------ searching


def search(
    index: Any,
    setting: IvfSetting | None,
    queries: Float32Array,
    k: int,
    *,
    allowed: IdArray | None = None,
    exact: bool = False,
    policy: AnnPolicy = DEFAULT_POLICY,
) -> tuple[Float32Array, IdArray]:
    """``(distances, ids)`` of shape ``(n_queries, k)``, FAISS's padding (-1) for missing hits.

    ``allowed``: sorted unique ids to search among, all held by the index (None: all);
    ``exact``: scan every list of
    an IVF index (the flat answer, for reference runs).
    """
    if not is_ivf(index):
        params = None
        if allowed is not None:
            params = faiss.SearchParameters()
            params.sel = faiss.IDSelectorBatch(allowed)
        dist, ids = index.search(queries, k, params=params)
        return dist, ids
    if setting is None:
        raise ValueError("an IVF index needs its setting")
    if allowed is not None and len(allowed) <= policy.exact_below:
        return _exact_among(index, queries, k, allowed)
    nprobe = index.nlist if exact else setting.nprobe
    params = faiss.SearchParametersIVF()
    selector = None
    if allowed is not None:
        selector = faiss.IDSelectorBatch(allowed)  # referenced until the search returns
        params.sel = selector
        share = len(allowed) / max(index.ntotal, 1)
        nprobe = max(nprobe, math.ceil(nprobe / max(share, 1e-9)))
    params.nprobe = min(index.nlist, nprobe)
    params.max_codes = 0
    dist, ids = index.search(queries, k, params=params)
    del selector
    return dist, ids


def _exact_among(
    index: Any, queries: Float32Array, k: int, allowed: IdArray
) -> tuple[Float32Array, IdArray]:
    present = allowed
    flat = faiss.IndexFlat(index.d, index.metric_type)
    flat.add(reconstruct(index, present))
    dist, rows = flat.search(queries, min(k, len(present)))
    ids = np.where(rows >= 0, present[np.maximum(rows, 0)], -1)
    if dist.shape[1] < k:
        pad = k - dist.shape[1]
        dist = np.pad(dist, ((0, 0), (0, pad)), constant_values=np.inf)
        ids = np.pad(ids, ((0, 0), (0, pad)), constant_values=-1)
    return dist.astype(np.float32), ids.astype(np.int64)
