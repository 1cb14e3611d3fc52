"""The searchable library: build an index bundle from motion files, add and remove clips, search.

A bundle (``indexer.bundle``) holds per clip: the first-stage embedding (FAISS), the banded-DTW
sequence, the STPM descriptor and the bag of codes (extras); the learned models live in its
``model/`` folder. Adding clips reuses the models, so the dictionary is never relearned.

Adding is two steps: :func:`encode_files` reads and encodes clips without any lock (the costly
part, so several processes can do it at once), :func:`add_encoded` commits them under the
bundle's lock (short). :func:`build_index` can learn the models on a seeded sample of the clips
(``learn_on``); :func:`create_bundle` writes such models into a bundle with no clips, for
``index-add`` jobs to fill (``mocap index build --jobs``, :mod:`worker.jobs.sharded_build`).
"""

from __future__ import annotations

import csv
import hashlib
import json
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from indexer.band_dtw import SequenceStore
from indexer.body import Body, parse_body
from indexer.bundle import MANIFEST, MODEL_DIR, BundleWriter, IndexBundle, hash_file
from indexer.catalog import ClipFilter, ClipRecord
from indexer.encoder import PyramidEncoder
from indexer.engine import BodyQuery, ClipCode, RankingParams, RetrievalModel, check_body_method
from indexer.errors import DuplicateClipError, QueryTooShortError, TooShortError
from indexer.methods import DEFAULT_METHOD, METHODS, Method
from indexer.pyramid import Descriptor, DescriptorMatrix
from indexer.sequences import SequenceEncoder
from indexer.weighted_steps import body_embeddings
from mocap_common.progress import progress_bar
from motion.errors import MotionError
from motion.formats import motion_files as expand_motion_files
from motion.formats.asf_amc import find_skeleton
from motion.normalise import NormalisedMotion, normalise
from motion.pipeline import read_common

_SEQUENCES_FILE = "sequences.npz"
_PYRAMID_FILE = "pyramid.npz"


@dataclass(frozen=True)
class Loaded:
    """One clip read and normalised, with what the catalog records of it."""

    path: Path
    motion: NormalisedMotion
    skeleton: str
    content_hash: str
    frames: int
    fps: float


@dataclass
class BuildReport:
    """What a build or an add did.

    ``stages`` holds the seconds of each stage that ran: ``learn`` (reading the learning sample
    and fitting the models), ``encode`` (reading and encoding the clips, no lock; with
    ``encode_cpu``, its CPU time, when encoded by :func:`encode_files`) and ``commit``
    (writing them into the bundle, under its lock, waiting for it included).
    """

    added: list[int] = field(default_factory=list)
    duplicates: list[tuple[str, int]] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    seconds: float = 0.0
    stages: dict[str, float] = field(default_factory=dict)

    def add_time(self, stage: str, seconds: float) -> None:
        self.stages[stage] = self.stages.get(stage, 0.0) + seconds

    def as_dict(self) -> dict[str, Any]:
        return {
            "added": len(self.added),
            "duplicates": [{"file": f, "existing_id": i} for f, i in self.duplicates],
            "skipped": [{"file": f, "reason": r} for f, r in self.skipped],
            "seconds": round(self.seconds, 2),
            "stages_s": {k: round(v, 3) for k, v in self.stages.items()},
        }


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


def _load_all(paths: Sequence[Path], report: BuildReport, progress: bool) -> list[Loaded]:
    loaded = []
    for path in progress_bar(paths, "reading", enabled=progress):
        try:
            loaded.append(load_clip(path))
        except MotionError as exc:
            report.skipped.append((str(path), str(exc)))
    return loaded


@dataclass(frozen=True)
class Encoded:
    """One clip read and encoded with a bundle's models: everything its commit writes."""

    path: Path
    content_hash: str
    skeleton: str
    fps: float
    frames: int
    code: ClipCode


@dataclass
class EncodedBatch:
    """Clips encoded without the bundle's lock, for :func:`add_encoded` to commit.

    Attributes
    ----------
    files : list of Path
        The files tried, in order (to encode them again if the bundle's models changed).
    clips : list of Encoded
    unreadable, too_short : list of (str, str)
        ``(file, reason)`` of the files that could not be read and of the clips too short to
        encode; the report lists the first before the second, as :func:`add_to_index` did.
    models : str
        :func:`model_fingerprint` of the models used ("" when unknown: not checked).
    seconds, cpu_seconds : float
        Wall and process CPU time of the reading and encoding (the CPU time is what a busy
        shared machine does not inflate).
    """

    files: list[Path] = field(default_factory=list)
    clips: list[Encoded] = field(default_factory=list)
    unreadable: list[tuple[str, str]] = field(default_factory=list)
    too_short: list[tuple[str, str]] = field(default_factory=list)
    models: str = ""
    seconds: float = 0.0
    cpu_seconds: float = 0.0


def encode_loaded(model: RetrievalModel, clip: Loaded) -> Encoded:
    """Encode one read clip; :class:`TooShortError` when it is too short for the models."""
    return Encoded(
        path=clip.path,
        content_hash=clip.content_hash,
        skeleton=clip.skeleton,
        fps=clip.fps,
        frames=clip.frames,
        code=model.encode(clip.motion),
    )


def encode_files(
    paths: Sequence[Path],
    model: RetrievalModel,
    *,
    models: str = "",
    progress: bool = False,
    each: Callable[[int], object] | None = None,
) -> EncodedBatch:
    """Read and encode clips, one at a time (only the codes are kept); takes no lock.

    ``each(n)`` is called after the n-th file (an ``index-add`` job checks for cancellation
    and reports progress there). Domain errors of one file skip it; others propagate.
    """
    start, cpu = time.perf_counter(), time.process_time()
    batch = EncodedBatch(files=list(paths), models=models)
    for n, path in enumerate(progress_bar(batch.files, "encoding", enabled=progress), 1):
        try:
            loaded = load_clip(path)
        except MotionError as exc:
            batch.unreadable.append((str(path), str(exc)))
        else:
            try:
                batch.clips.append(encode_loaded(model, loaded))
            except TooShortError as exc:
                batch.too_short.append((str(path), str(exc)))
        if each is not None:
            each(n)
    batch.seconds = time.perf_counter() - start
    batch.cpu_seconds = time.process_time() - cpu
    return batch


def _commit_one(
    writer: BundleWriter,
    clip: Encoded,
    labels: Mapping[Path, str],
    tags: Sequence[str],
    report: BuildReport,
) -> None:
    code = clip.code
    extras: dict[str, Sequence[Any]] = {}
    if code.descriptor is not None and code.bag is not None:
        extras = {
            "stpm": (code.descriptor.keys, code.descriptor.values),
            "bag": (code.bag.astype(np.float32),),
        }
    try:
        new_id = writer.add(
            source_path=str(clip.path),
            content_hash=clip.content_hash,
            skeleton=clip.skeleton,
            fps=clip.fps,
            frames=clip.frames,
            vector=code.embedding,
            label=labels.get(clip.path.resolve()),
            tags=list(tags),
            sequence=code.sequence,
            extras=extras,
        )
    except DuplicateClipError as exc:
        report.duplicates.append((str(clip.path), exc.existing_id))
        return
    report.added.append(new_id)


def commit_encoded(
    writer: BundleWriter,
    batch: EncodedBatch,
    labels: Mapping[Path, str],
    tags: Sequence[str],
    report: BuildReport,
) -> None:
    """Add a batch's clips to an open writer; skipped files and duplicates go to ``report``."""
    report.skipped.extend(batch.unreadable)
    report.skipped.extend(batch.too_short)
    for clip in batch.clips:
        _commit_one(writer, clip, labels, tags, report)


def model_fingerprint(manifest: Mapping[str, Any]) -> str:
    """A digest of a bundle's model files (from its manifest's checksums): equal digests, the
    same models, the same encodings."""
    files = manifest.get("files", {})
    entries = sorted(
        f"{name} {entry['sha256']}"
        for name, entry in files.items()
        if name.startswith(f"{MODEL_DIR}/")
    )
    return hashlib.sha256("\n".join(entries).encode()).hexdigest()


def load_models(index_dir: Path) -> tuple[RetrievalModel, str]:
    """A bundle's models and their :func:`model_fingerprint`."""
    with IndexBundle.open(index_dir) as bundle:
        return _load_model(bundle), model_fingerprint(bundle.manifest)


def add_encoded(
    index_dir: Path,
    batch: EncodedBatch,
    *,
    labels: Mapping[Path, str] | None = None,
    tags: Sequence[str] = (),
    lock_timeout: float = 10.0,
) -> BuildReport:
    """Commit an encoded batch to the bundle: one atomic update, under the bundle's lock.

    Concurrent commits are serialised by the lock and each builds on the version the last one
    left, so none is lost. If the bundle's models are no longer those the batch was encoded
    with (it was rebuilt meanwhile), its files are encoded again with the new ones, under the
    lock, so a bundle never mixes encodings.

    Raises
    ------
    BundleLockedError
        Another writer held the lock for longer than ``lock_timeout`` seconds.
    """
    report = BuildReport()
    report.add_time("encode", batch.seconds)
    report.add_time("encode_cpu", batch.cpu_seconds)
    start = time.perf_counter()
    encoded_again = 0.0
    with IndexBundle.update(index_dir, lock_timeout=lock_timeout) as writer:
        # Under the lock the bundle at index_dir is the version the writer builds on.
        current = model_fingerprint(json.loads((Path(index_dir) / MANIFEST).read_bytes()))
        if batch.models and batch.models != current:
            model, current = load_models(index_dir)
            batch = encode_files(batch.files, model, models=current)
            encoded_again = batch.seconds
            report.add_time("encode", encoded_again)
            report.add_time("encode_cpu", batch.cpu_seconds)
        commit_encoded(writer, batch, labels or {}, tags, report)
    report.add_time("commit", time.perf_counter() - start - encoded_again)
    return report


def method_manifest(model: RetrievalModel, params: RankingParams) -> dict[str, Any]:
    pyramid = model.pyramid.get_params() if model.pyramid is not None else None
    return {
        "default": DEFAULT_METHOD,
        "methods": list(METHODS),
        "ranking": asdict(params),
        "sequence_encoder": model.sequences.get_params(),
        "pyramid_encoder": pyramid,
    }


@dataclass
class LearnedModels:
    """The models fitted by :func:`learn_models`, with what reading the sample found.

    Attributes
    ----------
    model : RetrievalModel
    clips : dict of Path to Loaded
        The clips read to learn on (encoded from memory afterwards, not read twice).
    unreadable : set of Path
        Files met while sampling that could not be read (already in the report).
    """

    model: RetrievalModel
    clips: dict[Path, Loaded]
    unreadable: set[Path]


def learn_models(
    files: Sequence[Path],
    report: BuildReport,
    *,
    learn_on: int | None = None,
    seed: int = 0,
    sequences: SequenceEncoder | None = None,
    pyramid: PyramidEncoder | None = None,
    progress: bool = True,
) -> LearnedModels:
    """Fit the models on every readable clip of ``files``, or on ``learn_on`` of them.

    The sample: the files taken in a random order drawn from ``seed`` until ``learn_on`` were
    read, then fitted on in the order of ``files`` (so one seed, one sample, one model).
    Unreadable files met go to ``report.skipped``.

    Raises
    ------
    MotionError
        No file could be read.
    ValueError
        ``learn_on`` is below 1.
    """
    start = time.perf_counter()
    skipped_before = len(report.skipped)
    if learn_on is not None and learn_on < 1:
        raise ValueError(f"learn_on must be at least 1, got {learn_on}")
    if learn_on is None or learn_on >= len(files):
        clips = _load_all(files, report, progress)
    else:
        order = np.random.default_rng(seed).permutation(len(files))
        chosen: list[tuple[int, Loaded]] = []
        bar = progress_bar(range(learn_on), "reading the sample", enabled=progress)
        for i in order:
            try:
                chosen.append((int(i), load_clip(files[i])))
            except MotionError as exc:
                report.skipped.append((str(files[i]), str(exc)))
                continue
            bar.update(1)
            if len(chosen) == learn_on:
                break
        bar.close()
        clips = [clip for _, clip in sorted(chosen, key=lambda pair: pair[0])]
    if not clips:
        raise MotionError("no readable motion file among the sources")
    model = RetrievalModel.fit(
        [c.motion for c in clips],
        sequences=sequences or SequenceEncoder(),
        pyramid=pyramid or PyramidEncoder(progress=progress),
    )
    report.add_time("learn", time.perf_counter() - start)
    unreadable = {Path(f) for f, _ in report.skipped[skipped_before:]}
    return LearnedModels(model=model, clips={c.path: c for c in clips}, unreadable=unreadable)


def _new_bundle(index_dir: Path, model: RetrievalModel, params: RankingParams) -> BundleWriter:
    writer = IndexBundle.create(
        index_dir,
        method=method_manifest(model, params),
        metric="l2",
        dim=model.sequences.embedding_dim,
    )
    try:
        model.sequences.save(writer.model_dir / _SEQUENCES_FILE)
        if model.pyramid is not None:
            model.pyramid.save(writer.model_dir / _PYRAMID_FILE)
    except BaseException:
        writer.abort()
        raise
    return writer


def create_bundle(
    index_dir: Path, model: RetrievalModel, params: RankingParams | None = None
) -> None:
    """Write a new bundle at ``index_dir`` (atomic swap) with these models and no clips, for
    :func:`add_to_index` or ``index-add`` jobs to fill."""
    with _new_bundle(index_dir, model, params or RankingParams()):
        pass


def build_index(
    sources: Sequence[Path],
    index_dir: Path,
    *,
    labels: dict[Path, str] | None = None,
    tags: Sequence[str] = (),
    sequences: SequenceEncoder | None = None,
    pyramid: PyramidEncoder | None = None,
    params: RankingParams | None = None,
    progress: bool = True,
    learn_on: int | None = None,
    seed: int = 0,
) -> BuildReport:
    """Learn the models over the clips of ``sources`` and write a new bundle at ``index_dir``.

    ``learn_on``: learn them on that many clips drawn with ``seed`` (:func:`learn_models`)
    instead of on all; every clip is encoded and added either way, in the order of the files.
    """
    start = time.perf_counter()
    report = BuildReport()
    files = motion_files(sources)
    learned = learn_models(
        files,
        report,
        learn_on=learn_on,
        seed=seed,
        sequences=sequences,
        pyramid=pyramid,
        progress=progress,
    )
    model, labels = learned.model, labels or {}
    written = time.perf_counter()
    encoding = 0.0
    with _new_bundle(index_dir, model, params or RankingParams()) as writer:
        for path in progress_bar(files, "encoding", enabled=progress):
            if path in learned.unreadable:
                continue
            t0 = time.perf_counter()
            # Popped: the sample's motions are not kept once encoded.
            encoded = _read_and_encode(model, path, learned.clips.pop(path, None), report)
            encoding += time.perf_counter() - t0
            if encoded is not None:
                _commit_one(writer, encoded, labels, tags, report)
    report.add_time("encode", encoding)
    report.add_time("commit", time.perf_counter() - written - encoding)
    report.seconds = time.perf_counter() - start
    return report


def _read_and_encode(
    model: RetrievalModel, path: Path, clip: Loaded | None, report: BuildReport
) -> Encoded | None:
    """``path`` encoded (``clip``: already read); None when it is skipped (reported)."""
    try:
        loaded = clip if clip is not None else load_clip(path)
    except MotionError as exc:
        report.skipped.append((str(path), str(exc)))
        return None
    try:
        return encode_loaded(model, loaded)
    except TooShortError as exc:
        report.skipped.append((str(path), str(exc)))
        return None


def _load_model(bundle: IndexBundle) -> RetrievalModel:
    seq = SequenceEncoder.load(bundle.model_path(_SEQUENCES_FILE))
    pyr = (
        PyramidEncoder.load(bundle.model_path(_PYRAMID_FILE))
        if _PYRAMID_FILE in bundle.model_files
        else None
    )
    return RetrievalModel(seq, pyr)


def add_to_index(
    paths: Sequence[Path],
    index_dir: Path,
    *,
    labels: dict[Path, str] | None = None,
    tags: Sequence[str] = (),
    progress: bool = True,
    lock_timeout: float = 10.0,
) -> BuildReport:
    """Add clips with the bundle's own models (no relearning).

    The clips are read and encoded without the bundle's lock (:func:`encode_files`); only the
    commit takes it (:func:`add_encoded`), so adders in several processes encode at once.
    """
    start = time.perf_counter()
    model, models = load_models(index_dir)
    batch = encode_files(motion_files(paths), model, models=models, progress=progress)
    report = add_encoded(index_dir, batch, labels=labels, tags=tags, lock_timeout=lock_timeout)
    report.seconds = time.perf_counter() - start
    return report


def remove_from_index(ids: Sequence[int], index_dir: Path) -> int:
    """Remove clips by id; returns how many were removed."""
    with IndexBundle.update(index_dir) as writer:
        writer.remove(list(ids))
    return len(ids)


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
        self.model = _load_model(self.bundle)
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
        """The ``k`` best clips for a query motion, and the time spent per stage (ms).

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
