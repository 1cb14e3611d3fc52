"""Ranking a library against a query: the default pipeline and every alternative (``--method``).

Methods (all rank by a distance, lower first):

``embed+band-dtw`` (default)
    FAISS over the fixed-length embeddings proposes candidates; banded DTW re-ranks them; the
    rest follow in embedding order.
``band-dtw``
    Banded DTW against every clip: the exact ranking the default approximates.
``stpm``
    The thesis's Spatial Temporal Pyramid Matching, exact, distance = 1 − normalised kernel.
``stpm+band-dtw``
    STPM proposes the candidates, banded DTW re-ranks them.
``bag-of-codes``
    Baseline: max-pooled sparse codes without temporal order, 1 − histogram intersection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import faiss
import numpy as np
from numpy.typing import NDArray

from indexer.band_dtw import SequenceStore, Subsequence
from indexer.body import Body, BodyMethodError
from indexer.encoder import PyramidEncoder
from indexer.methods import DEFAULT_METHOD, METHODS, Method
from indexer.pyramid import Descriptor, DescriptorMatrix
from indexer.sequences import SequenceEncoder
from indexer.weighted_steps import BodySteps, QueryReliability, body_embeddings
from mocap_common.threads import single_thread_faiss
from motion.normalise import NormalisedMotion

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
_GATED = 1e6  # added to distances of clips whose durations differ by more than the gate


def gate_penalty(
    query_len: int, lengths: NDArray[Any], ratio: float | None, *, longer_ok: bool = False
) -> FloatArray:
    """``_GATED`` for candidates whose length differs from the query's by more than ``ratio``
    (with ``longer_ok``, only for those shorter: longer ones are matched by a stretch)."""
    if ratio is None:
        return np.zeros(len(lengths))
    lengths = np.asarray(lengths, dtype=np.float64)
    r = np.maximum(lengths, query_len) / np.maximum(np.minimum(lengths, query_len), 1.0)
    gated = r > ratio
    if longer_ok:
        gated &= lengths < query_len
    out: FloatArray = np.where(gated, _GATED, 0.0)
    return out


@dataclass
class ClipCode:
    """Everything the methods need of one clip."""

    sequence: NDArray[np.float32]
    embedding: NDArray[np.float32]
    reliability: QueryReliability | None = None
    """A query's unreliable features (:mod:`indexer.weighted_steps`); None: all measured."""
    descriptor: Descriptor | None = None
    bag: NDArray[np.float64] | None = None


@dataclass(frozen=True)
class RankingParams:
    """Settings of the re-ranking stage.

    Attributes
    ----------
    window_s : float
        Half-width of the DTW band around the time-scaled diagonal, in seconds.
    max_duration_ratio : float or None
        Clips more than this many times longer or shorter than the query rank after all others
        (still in DTW order among themselves); None disables the gate.
    candidates : int
        First-stage candidates re-ranked by DTW, at least.
    candidate_fraction : float
        ... or this fraction of the library, when more (recall@20 against the exact ranking
        fell to 0.84 at 100,000 clips with 200 candidates and was 0.965 with 1,000).
    candidate_cap : int or None
        ... but the fraction's count at most this many (``candidates`` is always honoured),
        so that the re-ranking's cost stops growing with the library: 1 % of 10⁶ clips would
        be 10,000 DTW comparisons a query (docs/BENCHMARKS.md, "Query latency at 10⁶
        clips"). None: no cap.
    exact_up_to : int
        Libraries of at most this many clips are re-ranked in full, so the default pipeline
        returns the exact ranking there (566 short Kinect clips: ≈ 12 ms a query).
    squared : bool
        Squared Euclidean step costs in the DTW (see :func:`indexer.band_dtw.band_dtw`).
    subsequence_ratio : float or None
        Clips more than this many times longer than the query are compared by their best
        stretch of the query's length (:class:`indexer.band_dtw.Subsequence`) and not gated
        for their length; None compares every clip whole (bundles written before this
        parameter existed load with None).
    subsequence_hop_s : float
        Seconds between the starts of the stretches.
    subsequence_reduce : {"min", "mean"}
        A long clip's distance: its stretches' mean, or the best stretch's.
    subsequence_most : int
        At most this many stretches per clip (the hop widens for longer clips): the mean
        needs no more, and the re-ranking's cost stays within a few whole comparisons.
    """

    window_s: float = 0.8
    max_duration_ratio: float | None = 3.0
    candidates: int = 200
    candidate_fraction: float = 0.01
    candidate_cap: int | None = 1000
    exact_up_to: int = 1000
    squared: bool = True
    subsequence_ratio: float | None = 2.0
    subsequence_hop_s: float = 0.5
    subsequence_reduce: Literal["min", "mean"] = "mean"
    subsequence_most: int = 4

    def subsequence(self, fps: float) -> Subsequence | None:
        """The stretch matching of sequences at ``fps``, or None when it is off."""
        if self.subsequence_ratio is None:
            return None
        if self.subsequence_reduce not in ("min", "mean") or not self.subsequence_ratio >= 1.0:
            raise ValueError(
                f"subsequence_ratio {self.subsequence_ratio!r} (≥ 1, or null) and "
                f"subsequence_reduce {self.subsequence_reduce!r} ('min' or 'mean')"
            )
        return Subsequence(
            ratio=self.subsequence_ratio,
            hop=max(1, round(self.subsequence_hop_s * fps)),
            reduce=self.subsequence_reduce,
            most=self.subsequence_most,
        )

    def window_frames(self, fps: float) -> int:
        """The band half-width in frames of sequences at ``fps``."""
        return max(0, round(self.window_s * fps))

    def rerank(
        self,
        store: SequenceStore,
        query: NDArray[Any],
        rows: IntArray | None,
        fps: float,
        *,
        reliability: QueryReliability | None = None,
        part: BodySteps | None = None,
        keep: int = 0,
    ) -> FloatArray:
        """Banded DTW from ``query`` to ``rows`` of ``store`` (all when None), duration-gated.

        With ``reliability``, the step cost counts the query's unreliable features less
        (:mod:`indexer.weighted_steps`); with ``part``, only a part of the body counts (its
        weights already include the query's reliability). ``keep`` > 0: only the ``keep``
        smallest values are exact, the others are lower bounds above them (early abandoning,
        :func:`indexer.band_dtw.keep_best`): for a top-``keep`` search, whose result is the same.
        """
        lengths = np.diff(store.offsets) // store.dims
        window = self.window_frames(fps)
        sub = self.subsequence(fps)
        gate = gate_penalty(
            query.shape[0],
            lengths if rows is None else lengths[rows],
            self.max_duration_ratio,
            longer_ok=sub is not None,
        )
        steps = part if part is not None else reliability
        if steps is None:
            d = store.distances(
                query, rows, window, squared=self.squared, subsequence=sub, keep=keep, penalty=gate
            )
        else:
            d = steps.distances(
                store,
                query,
                rows,
                window,
                squared=self.squared,
                subsequence=sub,
                keep=keep,
                penalty=gate,
            )
        return d + gate

    def candidate_count(self, library_size: int) -> int:
        """How many first-stage candidates to re-rank in a library of this size."""
        if library_size <= self.exact_up_to:
            return library_size
        share = math.ceil(self.candidate_fraction * library_size)
        if self.candidate_cap is not None:
            share = min(share, self.candidate_cap)
        return min(library_size, max(self.candidates, share))


@dataclass
class Ranking:
    """A ranked result: library rows in order, their distances, and per-stage timings."""

    rows: IntArray
    distances: FloatArray
    timings_ms: dict[str, float] = field(default_factory=dict)


class RetrievalModel:
    """The learned parts: a sequence encoder (PCA) and, optionally, a pyramid encoder (STPM)."""

    def __init__(self, sequences: SequenceEncoder, pyramid: PyramidEncoder | None) -> None:
        self.sequences = sequences
        self.pyramid = pyramid

    @classmethod
    def fit(
        cls,
        motions: list[NormalisedMotion],
        *,
        sequences: SequenceEncoder | None = None,
        pyramid: PyramidEncoder | None = None,
    ) -> RetrievalModel:
        seq = (sequences or SequenceEncoder()).fit(motions)
        pyr = pyramid.fit(motions) if pyramid is not None else None
        return cls(seq, pyr)

    def encode(self, motion: NormalisedMotion) -> ClipCode:
        sequence = self.sequences.sequence(motion)
        code = ClipCode(
            sequence=sequence,
            embedding=self.sequences.embed(sequence),
            reliability=self.sequences.reliability(motion),
        )
        if self.pyramid is not None:
            code.descriptor = self.pyramid.transform_one(motion)
            code.bag = self.pyramid.bag_of_codes(motion)
        return code


class Ranker:
    """Rank clips of an in-memory library against query codes.

    Parameters
    ----------
    codes : list of ClipCode
    target_fps : float
        Rate of the sequences (to turn ``window_s`` into frames).
    params : RankingParams
    """

    def __init__(
        self,
        codes: list[ClipCode],
        *,
        target_fps: float,
        params: RankingParams | None = None,
        n_columns: int | None = None,
    ) -> None:
        self.params = params or RankingParams()
        self.target_fps = target_fps
        self.store = SequenceStore([c.sequence for c in codes])
        embeddings = np.stack([c.embedding for c in codes]).astype(np.float32)
        single_thread_faiss()
        self.faiss = faiss.IndexFlatL2(embeddings.shape[1])
        self.faiss.add(embeddings)
        self.embeddings = embeddings
        self.stpm: DescriptorMatrix | None = None
        self.bags: FloatArray | None = None
        if codes and codes[0].descriptor is not None and n_columns is not None:
            self.stpm = DescriptorMatrix([c.descriptor for c in codes if c.descriptor], n_columns)
        if codes and codes[0].bag is not None:
            self.bags = np.stack([c.bag for c in codes if c.bag is not None])

    def __len__(self) -> int:
        return len(self.store)

    @property
    def window(self) -> int:
        return self.params.window_frames(self.target_fps)

    def _dtw(self, query: ClipCode, rows: IntArray, part: BodyQuery | None = None) -> FloatArray:
        return self.params.rerank(
            self.store,
            query.sequence,
            rows,
            self.target_fps,
            reliability=query.reliability,
            part=part.steps if part is not None else None,
        )

    def _part_distances(self, query: ClipCode, part: BodyQuery) -> FloatArray:
        """A body-part query: banded DTW on the part over the first stage's candidates.

        The candidates are the nearest embeddings with every keyframe's codes seen through the
        part (:func:`indexer.weighted_steps.body_metric`); a library re-ranked in full skips
        the first stage.
        """
        n = len(self)
        k = self.params.candidate_count(n)
        if k >= n:
            return self._dtw(query, np.arange(n, dtype=np.int64), part)
        library = body_embeddings(self.embeddings, part.root).astype(np.float64)
        q = body_embeddings(query.embedding, part.root).astype(np.float64)
        first: FloatArray = ((library - q[None, :]) ** 2).sum(axis=1)
        top = np.argsort(first, kind="stable")[:k].astype(np.int64)
        return _merge(first, top, self._dtw(query, top, part))

    def _first_stage(self, query: ClipCode, method: Method) -> FloatArray:
        """Distances of every row under the first stage of ``method``."""
        if method in ("stpm", "stpm+band-dtw"):
            if self.stpm is None or query.descriptor is None:
                raise ValueError("this library has no STPM descriptors")
            return 1.0 - self.stpm.normalised_kernel(query.descriptor)
        if method == "bag-of-codes":
            if self.bags is None or query.bag is None:
                raise ValueError("this library has no bag-of-codes vectors")
            overlap: FloatArray = np.minimum(self.bags, query.bag[None, :]).sum(axis=1)
            return 1.0 - overlap
        dist, rows = self.faiss.search(query.embedding[None, :].astype(np.float32), len(self))
        out: FloatArray = np.empty(len(self))
        out[rows[0]] = dist[0]
        return out

    def distances(
        self, query: ClipCode, method: Method = DEFAULT_METHOD, *, part: BodyQuery | None = None
    ) -> FloatArray:
        """A distance for every library row, consistent with the method's final order.

        Re-ranked candidates get their DTW distance; the others get a value above every
        candidate's, in first-stage order. ``part``: match a part of the body only
        (:mod:`indexer.body`; the two DTW methods), None for the whole body.
        """
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r} (known: {', '.join(METHODS)})")
        n = len(self)
        if part is not None:
            check_body_method(method)
            if method == "band-dtw":
                return self._dtw(query, np.arange(n, dtype=np.int64), part)
            return self._part_distances(query, part)
        if method == "band-dtw":
            return self._dtw(query, np.arange(n, dtype=np.int64))
        first = self._first_stage(query, method)
        if method in ("stpm", "bag-of-codes"):
            return first
        k = self.params.candidate_count(n)
        top = np.argsort(first, kind="stable")[:k].astype(np.int64)
        return _merge(first, top, self._dtw(query, top))


def _merge(first: FloatArray, top: IntArray, dtw: FloatArray) -> FloatArray:
    """DTW distances for the candidates ``top``; the rest after them in first-stage order."""
    n = first.shape[0]
    out = np.empty(n)
    rest = np.setdiff1d(np.arange(n), top)
    tail_start = float(dtw.max()) + 1.0 if dtw.size else 0.0
    rank_rest = np.argsort(np.argsort(first[rest], kind="stable"), kind="stable")
    out[rest] = tail_start + rank_rest
    out[top] = dtw
    return out


BODY_METHODS: tuple[Method, ...] = ("embed+band-dtw", "band-dtw")
"""The methods that can match a part of the body (the others compare whole-body codes)."""


def check_body_method(method: str) -> None:
    """Raise :class:`indexer.body.BodyMethodError` for a method without partial-body search."""
    if method not in BODY_METHODS:
        raise BodyMethodError(
            f"method {method!r} matches the whole body only; a body part needs "
            f"{' or '.join(BODY_METHODS)}"
        )


@dataclass(frozen=True)
class BodyQuery:
    """A query's part of the body, as the two stages use it.

    Attributes
    ----------
    body : Body
    steps : BodySteps
        The re-ranking's step cost.
    root : ndarray of shape (n_components, n_components)
        The first stage's keyframe transform.
    """

    body: Body
    steps: BodySteps
    root: FloatArray

    @classmethod
    def of(cls, encoder: SequenceEncoder, motion: NormalisedMotion, body: Body) -> BodyQuery:
        return cls(body=body, steps=encoder.body_steps(motion, body), root=encoder.body_root(body))
