"""Build an index bundle from motion files, add and remove clips.

Adding reuses the bundle's models, so the dictionary is never relearned, and is two steps:
:func:`encode_files` reads and encodes clips without any lock (the costly part, so several
processes can do it at once), :func:`add_encoded` commits them under the bundle's lock (short).
:func:`build_index` can learn the models on a seeded sample of the clips (``learn_on``);
:func:`create_bundle` writes such models into a bundle with no clips, for ``index-add`` jobs to
fill (``mocap index build --jobs``, :mod:`worker.jobs.sharded_build`).
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from indexer.bundle import MANIFEST, MODEL_DIR, BundleWriter, IndexBundle
from indexer.encoder import PyramidEncoder
from indexer.engine import ClipCode, RankingParams, RetrievalModel
from indexer.errors import DuplicateClipError, TooShortError
from indexer.library_index import (
    PYRAMID_FILE,
    SEQUENCES_FILE,
    Loaded,
    load_clip,
    load_model,
    motion_files,
)
from indexer.methods import DEFAULT_METHOD, METHODS
from indexer.sequences import SequenceEncoder
from mocap_common.progress import progress_bar
from motion.errors import MotionError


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
        return load_model(bundle), model_fingerprint(bundle.manifest)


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
        model.sequences.save(writer.model_dir / SEQUENCES_FILE)
        if model.pyramid is not None:
            model.pyramid.save(writer.model_dir / PYRAMID_FILE)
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
