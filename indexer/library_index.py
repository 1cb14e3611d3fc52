"""The searchable library: clips read for indexing, and a bundle opened for searching.

A bundle (``indexer.bundle``) holds per clip: the first-stage embedding (FAISS), the banded-DTW
sequence, the STPM descriptor and the bag of codes (extras); the learned models live in its
``model/`` folder. :class:`LibraryIndex` opens one and searches it; building, adding and
removing clips are :mod:`indexer.library_build`'s.
"""

from __future__ import annotations

import csv
import hashlib
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from indexer.band_dtw import SequenceStore
from indexer.body import Body, parse_body
from indexer.bundle import IndexBundle, hash_file
from indexer.catalog import ClipFilter, ClipRecord
from indexer.encoder import PyramidEncoder
from indexer.engine import BodyQuery, ClipCode, RankingParams, RetrievalModel, check_body_method
from indexer.errors import QueryTooShortError, TooShortError
from indexer.methods import DEFAULT_METHOD, METHODS, Method
from indexer.pyramid import Descriptor, DescriptorMatrix
from indexer.sequences import SequenceEncoder
from indexer.weighted_steps import body_embeddings
from motion.errors import MotionError
from motion.formats import motion_files as expand_motion_files
from motion.formats.asf_amc import find_skeleton
from motion.normalise import NormalisedMotion, normalise
from motion.pipeline import read_common

SEQUENCES_FILE = "sequences.npz"
PYRAMID_FILE = "pyramid.npz"


@dataclass(frozen=True)
class Loaded:
    """One clip read and normalised, with what the catalog records of it."""

    path: Path
    motion: NormalisedMotion
    skeleton: str
    content_hash: str
    frames: int
    fps: float


@dataclass(frozen=True)
class Hit:
    """One search result; a subsequence search's hit also says where in the clip it is.

    ``start_s`` and ``end_s`` (seconds from the clip's first frame) are None for whole-clip
    ranking and left out of :meth:`as_dict` then, so its results read as before.
    """

    id: int
    score: float
    label: str | None
    source_path: str
    duration_s: float
    tags: tuple[str, ...]
    start_s: float | None = None
    end_s: float | None = None

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "id": self.id,
            "score": self.score,
            "label": self.label,
            "source_path": self.source_path,
            "duration_s": self.duration_s,
            "tags": list(self.tags),
        }
        if self.start_s is not None and self.end_s is not None:
            out["start_s"] = self.start_s
            out["end_s"] = self.end_s
        return out


def motion_files(sources: Iterable[Path]) -> list[Path]:
    """Motion files named directly or found under folders, sorted, without duplicates."""
    return list(dict.fromkeys(expand_motion_files(sources)))


def read_labels(csv_path: Path, label_column: str) -> dict[Path, str]:
    """``file → label`` from a CSV whose ``file`` column is relative to the CSV's folder."""
    with csv_path.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames is None or "file" not in reader.fieldnames:
            raise MotionError(f"{csv_path}: no 'file' column")
        if label_column not in reader.fieldnames:
            raise MotionError(f"{csv_path}: no column {label_column!r}")
        return {(csv_path.parent / row["file"]).resolve(): row[label_column] for row in reader}


def motion_hash(path: Path, *, skeleton: Path | None = None) -> str:
    """The catalog's ``content_hash`` of a motion file: its SHA-256, and for an AMC file that of
    its ASF skeleton too (one AMC under two skeletons is two motions).

    Call it after the file has been read: the AMC's skeleton is then known to be found.
    """
    if path.suffix.lower() != ".amc":
        return hash_file(path)
    asf = skeleton if skeleton is not None else find_skeleton(path)
    return hashlib.sha256(f"amc {hash_file(path)} asf {hash_file(asf)}".encode()).hexdigest()


def load_clip(path: Path, *, skeleton: Path | None = None) -> Loaded:
    """Read, map and normalise (clip mode) one file; domain errors propagate.

    ``skeleton``: the ASF file of an AMC motion (by default the ``.asf`` found beside it).
    """
    common = read_common(path, skeleton=skeleton)
    motion = normalise(common, mode="clip")
    return Loaded(
        path=path,
        motion=motion,
        skeleton=common.report.table,
        content_hash=motion_hash(path, skeleton=skeleton),
        frames=common.n_frames,
        fps=common.fps,
    )


def load_model(bundle: IndexBundle) -> RetrievalModel:
    seq = SequenceEncoder.load(bundle.model_path(SEQUENCES_FILE))
    pyr = (
        PyramidEncoder.load(bundle.model_path(PYRAMID_FILE))
        if PYRAMID_FILE in bundle.model_files
        else None
    )
    return RetrievalModel(seq, pyr)


PYRAMID_METHODS = frozenset({"stpm", "stpm+band-dtw", "bag-of-codes"})
"""The methods that read a query's STPM descriptor or bag of codes."""

_PART_CACHE = 4
"""Body parts whose first-stage library embeddings a :class:`LibraryIndex` keeps."""


class LibraryIndex:
    """A bundle opened for searching, with its models loaded once.

    Parameters
    ----------
    index_dir : Path
    """

    def __init__(self, index_dir: Path) -> None:
        self.bundle = IndexBundle.open(index_dir)
        self.model = load_model(self.bundle)
        # A bundle written before stretch matching existed keeps ranking whole clips.
        ranking: dict[str, Any] = {
            "subsequence_ratio": None,
            **self.bundle.method.get("ranking", {}),
        }
        self.params = RankingParams(**ranking)
        self._stpm: DescriptorMatrix | None = None
        self._bags: NDArray[np.float64] | None = None
        self._store: SequenceStore | None = None
        self._vectors: NDArray[np.float32] | None = None
        self._part_vectors: dict[bytes, NDArray[np.float32]] = {}

    def close(self) -> None:
        self.bundle.close()

    def __enter__(self) -> LibraryIndex:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __len__(self) -> int:
        return len(self.bundle)

    def encode(self, motion: NormalisedMotion, *, pyramid: bool = True) -> ClipCode:
        """The query's codes; ``pyramid=False`` skips the STPM descriptor and the bag of codes
        (sparse coding of every frame), which only the pyramid methods read."""
        model = self.model if pyramid else RetrievalModel(self.model.sequences, None)
        try:
            return model.encode(motion)
        except TooShortError as exc:
            raise QueryTooShortError(str(exc)) from exc

    def _sequence_store(self) -> SequenceStore:
        if self._store is None:
            data, offsets = self.bundle.packed_sequences()
            dims = int(data.shape[1]) if data.ndim == 2 else 0
            self._store = SequenceStore.from_packed(data.reshape(-1), offsets * dims, dims)
        return self._store

    def _dtw(
        self,
        code: ClipCode,
        ids: NDArray[np.int64],
        part: BodyQuery | None = None,
        keep: int = 0,
    ) -> NDArray[np.float64]:
        """The re-ranking's distances to ``ids`` (best guesses first); with ``keep``, only the
        ``keep`` smallest are exact (early abandoning, :meth:`RankingParams.rerank`)."""
        rows = np.searchsorted(self.bundle.ids, ids).astype(np.int64)
        store = self._sequence_store()
        return self.params.rerank(
            store,
            code.sequence,
            rows,
            self.model.sequences.target_fps,
            reliability=code.reliability,
            part=part.steps if part is not None else None,
            keep=keep,
        )

    def _part_candidates(
        self, code: ClipCode, part: BodyQuery, allowed: NDArray[np.int64], n_cand: int
    ) -> NDArray[np.int64]:
        """The first stage of a body-part query: the ``n_cand`` allowed clips whose embeddings
        are nearest seen through the part (every allowed clip when they are no more)."""
        if n_cand >= allowed.size:
            return allowed
        if self._vectors is None:
            self._vectors = self.bundle.vectors(self.bundle.ids)
        key = part.root.tobytes()
        library = self._part_vectors.pop(key, None)
        if library is None:
            library = body_embeddings(self._vectors, part.root)
        self._part_vectors[key] = library  # most recently used last
        while len(self._part_vectors) > _PART_CACHE:
            self._part_vectors.pop(next(iter(self._part_vectors)))
        rows = np.searchsorted(self.bundle.ids, allowed)
        q = body_embeddings(code.embedding, part.root)
        first = ((library[rows] - q[None, :]) ** 2).sum(axis=1, dtype=np.float64)
        order = np.argsort(first, kind="stable")[:n_cand]
        return allowed[order]

    def _bag_matrix(self) -> NDArray[np.float64]:
        if self._bags is None:
            if "bag" not in self.bundle.extra_names:
                raise MotionError("this index has no bag-of-codes vectors")
            self._bags = np.stack(
                [
                    np.asarray(self.bundle.extra("bag", int(i))[0], dtype=np.float64)
                    for i in self.bundle.ids
                ]
            )
        return self._bags

    def _stpm_matrix(self) -> DescriptorMatrix:
        if self._stpm is None:
            if self.model.pyramid is None or "stpm" not in self.bundle.extra_names:
                raise MotionError("this index has no STPM descriptors")
            descs = []
            for clip_id in self.bundle.ids:
                keys, values = self.bundle.extra("stpm", int(clip_id))
                descs.append(
                    Descriptor(keys=np.asarray(keys), values=np.asarray(values), n_slices=0)
                )
            self._stpm = DescriptorMatrix(descs, self.model.pyramid.n_columns)
        return self._stpm

    def search(
        self,
        motion: NormalisedMotion,
        *,
        k: int = 20,
        method: Method = DEFAULT_METHOD,
        filters: ClipFilter | None = None,
        exclude: Iterable[int] = (),
        body: Body | str | None = None,
        subsequence: bool = False,
    ) -> tuple[list[Hit], dict[str, float]]:
        """The ``k`` best clips for a query motion, and the time spent per stage (keys ending in
        ``_ms``; a subsequence search also counts the stretches its DTW compared,
        ``stretches_compared``).

        ``body``: match a part of the body only (:func:`indexer.body.parse_body`); None or
        ``"whole"`` ranks whole bodies. ``subsequence``: the ``k`` best stretches of the clips
        instead, each hit with ``start_s`` / ``end_s`` (:mod:`indexer.subsequence`; the DTW
        methods only).
        """
        if method not in METHODS:
            raise MotionError(f"unknown method {method!r} (known: {', '.join(METHODS)})")
        chosen = parse_body(body)
        if not chosen.is_whole:
            check_body_method(method)
        if subsequence:
            from indexer.subsequence_search import search_stretches

            return search_stretches(
                self, motion, k=k, method=method, filters=filters, exclude=exclude, body=chosen
            )
        t0 = time.perf_counter()
        code = self.encode(motion, pyramid=method in PYRAMID_METHODS)
        part = None
        if not chosen.is_whole:
            part = BodyQuery.of(self.model.sequences, motion, chosen)
        t1 = time.perf_counter()
        excluded = np.fromiter(exclude, dtype=np.int64)
        restricted = filters is not None or excluded.size > 0
        allowed = self.bundle.ids_matching(filters) if filters is not None else self.bundle.ids
        if excluded.size:
            allowed = np.setdiff1d(allowed, excluded)
        if allowed.size == 0:
            return [], {"encode_ms": (t1 - t0) * 1e3}
        if method == "bag-of-codes":
            if code.bag is None:
                raise MotionError("the index has no pyramid encoder")
            bags = self._bag_matrix()[np.searchsorted(self.bundle.ids, allowed)]
            first = 1.0 - np.minimum(bags, code.bag[None, :]).sum(axis=1)
            order = np.argsort(first, kind="stable")
            cand_ids, cand_first = allowed[order], first[order]
        elif method in ("stpm", "stpm+band-dtw"):
            matrix = self._stpm_matrix()
            if code.descriptor is None:
                raise MotionError("the index has no pyramid encoder")
            rows = np.searchsorted(self.bundle.ids, allowed)
            first = 1.0 - matrix.normalised_kernel(code.descriptor)[rows]
            order = np.argsort(first, kind="stable")
            cand_ids, cand_first = allowed[order], first[order]
        elif part is not None:
            n_cand = max(k, self.params.candidate_count(allowed.size))
            if method == "band-dtw":
                n_cand = allowed.size
            cand_ids = self._part_candidates(code, part, allowed, n_cand)
        else:
            n_cand = max(k, self.params.candidate_count(allowed.size))
            if method == "band-dtw":
                n_cand = allowed.size
            ids, dist = self.bundle.vector_search(
                code.embedding,
                min(n_cand, allowed.size),
                allowed_ids=allowed if restricted else None,
            )
            keep = ids >= 0
            cand_ids, cand_first = ids[keep].astype(np.int64), dist[keep].astype(np.float64)
        t2 = time.perf_counter()
        if method in ("stpm", "bag-of-codes"):
            final_ids, scores = cand_ids[:k], cand_first[:k]
        else:
            top = (
                cand_ids[: max(k, self.params.candidate_count(allowed.size))]
                if method != "band-dtw"
                else cand_ids
            )
            reranked = self._dtw(code, top, part, keep=k)  # exact top k, the rest abandoned
            order = np.argsort(reranked, kind="stable")[:k]
            final_ids, scores = top[order], reranked[order]
        t3 = time.perf_counter()
        records = {r.id: r for r in self.bundle.records(final_ids.tolist())}
        hits = [_hit(records[int(i)], float(s)) for i, s in zip(final_ids, scores, strict=True)]
        timings = {
            "encode_ms": (t1 - t0) * 1e3,
            "first_stage_ms": (t2 - t1) * 1e3,
            "rerank_ms": (t3 - t2) * 1e3,
            "total_ms": (time.perf_counter() - t0) * 1e3,
        }
        return hits, timings


def _hit(record: ClipRecord, score: float) -> Hit:
    return Hit(
        id=record.id,
        score=score,
        label=record.label,
        source_path=record.source_path,
        duration_s=record.duration_s,
        tags=tuple(record.tags),
    )
