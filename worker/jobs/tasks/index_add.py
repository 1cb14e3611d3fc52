"""``index-add``: add a batch of clips to the deployment's index bundle.

Parameters name the clips as absolute paths on the workers' disk (files or folders) and/or as
paths relative to the data directory's ``uploads/`` folder (files the server received). The
clips are added in chunks with the bundle's own models (no relearning): a chunk is read and
encoded without the bundle's lock (:func:`indexer.library_build.encode_files`, one BLAS
thread), then committed under it (:func:`indexer.library_build.add_encoded`, one atomic
update), so several workers' jobs on one bundle encode in parallel and their commits queue on
the lock (each waits up to ``LOCK_TIMEOUT_S``). After a chunk commits, its report is saved in
the job's checkpoint folder, so a re-run after a crash skips the chunks that are in; a chunk
whose commit landed but whose checkpoint did not is recognised by the bundle (same content
hash) and reported under ``duplicates``. The result is ``report.json``; its summary also has
the seconds spent encoding and committing (``stages_s``), from which ``mocap index build
--jobs`` and ``mocap bench index-build`` report clips/s per worker process.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, Any

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from worker.jobs.context import TaskContext
from worker.jobs.errors import PermanentTaskError
from worker.jobs.registry import REGISTRY
from worker.jobs.tasks.uploads import EXAMPLE_FOLDER

if TYPE_CHECKING:
    from indexer.engine import RetrievalModel

MAX_CLIPS = 10_000
LOCK_TIMEOUT_S = 600.0
"""How long a chunk's commit waits for the bundle's lock (other jobs' commits, a rebuild)."""
PROGRESS_EVERY_S = 1.0
"""Least interval between two progress reports while a chunk is encoded."""


class IndexAddParameters(BaseModel):
    """``index-add``: clips added to the served index bundle with its own models."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "uploads": [f"{EXAMPLE_FOLDER}/kick_07.bvh"],
                    "labels": {f"{EXAMPLE_FOLDER}/kick_07.bvh": "kick"},
                    "tags": ["session-3"],
                }
            ]
        },
    )

    paths: list[str] = Field(
        default_factory=list,
        max_length=MAX_CLIPS,
        description="Absolute paths of motion files or folders on the workers' disk",
    )
    uploads: list[str] = Field(
        default_factory=list,
        max_length=MAX_CLIPS,
        description="Paths relative to DATA_DIR/uploads of files uploaded to the server",
    )
    labels: dict[str, str] = Field(
        default_factory=dict, description="Label per entry of paths/uploads, as written there"
    )
    tags: list[str] = Field(default_factory=list, max_length=50)
    chunk_size: int = Field(32, ge=1, le=1000, description="Clips per bundle commit")

    @field_validator("paths")
    @classmethod
    def _absolute(cls, value: list[str]) -> list[str]:
        for item in value:
            if not item or not Path(item).is_absolute() or "\x00" in item:
                raise ValueError(f"not an absolute path: {item!r}")
        return value

    @field_validator("uploads")
    @classmethod
    def _inside_uploads(cls, value: list[str]) -> list[str]:
        for item in value:
            pure = PurePosixPath(item)
            if not item or pure.is_absolute() or ".." in pure.parts or "\x00" in item:
                raise ValueError(f"not a path inside the uploads folder: {item!r}")
        return value

    @model_validator(mode="after")
    def _some_clips(self) -> IndexAddParameters:
        if not self.paths and not self.uploads:
            raise ValueError("name at least one clip in 'paths' or 'uploads'")
        unknown = set(self.labels) - set(self.paths) - set(self.uploads)
        if unknown:
            raise ValueError(f"labels for entries not listed: {sorted(unknown)[:5]}")
        return self


def _resolve(
    ctx: TaskContext, params: IndexAddParameters
) -> tuple[list[Path], dict[Path, str], list[dict[str, str]]]:
    from indexer.library_index import motion_files

    uploads_root = ctx.uploads_dir.resolve()
    entries: list[tuple[str, Path]] = [(p, Path(p)) for p in params.paths]
    missing: list[dict[str, str]] = []
    for item in params.uploads:
        path = (uploads_root / item).resolve()
        if not path.is_relative_to(uploads_root):
            missing.append({"file": item, "reason": "outside the uploads folder"})
            continue
        entries.append((item, path))
    files: list[Path] = []
    labels: dict[Path, str] = {}
    for given, path in entries:
        if not path.exists():
            missing.append({"file": given, "reason": "not found"})
            continue
        found = motion_files([path])
        files.extend(found)
        if given in params.labels:
            for f in found:
                labels[f.resolve()] = params.labels[given]
    return list(dict.fromkeys(files)), labels, missing


@REGISTRY.task(
    "index-add",
    parameters=IndexAddParameters,
    time_limit_s=3600,
    max_attempts=3,
    backoff_base_s=5.0,
    interruptible=False,
)
def index_add(ctx: TaskContext, params: IndexAddParameters) -> dict[str, Any]:
    """Add clips to the index bundle (in chunks; re-runs skip committed chunks)."""
    from indexer.bundle import MANIFEST
    from indexer.library_build import add_encoded, encode_files, load_models
    from mocap_common.threads import one_blas_thread

    if not (ctx.index_dir / MANIFEST).is_file():
        raise PermanentTaskError(f"no index bundle at {ctx.index_dir}")
    files, labels, missing = _resolve(ctx, params)
    chunks = [files[i : i + params.chunk_size] for i in range(0, len(files), params.chunk_size)]
    checkpoints = ctx.checkpoint_dir
    added: list[int] = []
    duplicates: list[dict[str, Any]] = []
    skipped: list[dict[str, str]] = list(missing)
    seconds = 0.0
    stages: dict[str, float] = {}
    models: tuple[RetrievalModel, str] | None = None  # loaded at the first chunk not yet in
    last_report = time.monotonic()

    def reporter(done_before: int) -> Callable[[int], None]:
        """Called after each file of a chunk: stop if asked, report progress now and then."""

        def each(n: int) -> None:
            nonlocal last_report
            ctx.check()
            if time.monotonic() - last_report >= PROGRESS_EVERY_S:
                last_report = time.monotonic()
                done = done_before + n
                ctx.progress(done / max(1, len(files)), f"{done} of {len(files)} clips encoded")

        return each

    ctx.progress(0.0, f"0 of {len(files)} clips")
    for number, chunk in enumerate(chunks):
        mark = checkpoints / f"chunk-{number:05d}.json"
        done_before = sum(len(c) for c in chunks[:number])
        if mark.is_file():
            report = json.loads(mark.read_text(encoding="utf-8"))
        else:
            ctx.check()
            start = time.perf_counter()
            if models is None:
                models = load_models(ctx.index_dir)
            with one_blas_thread():
                batch = encode_files(chunk, models[0], models=models[1], each=reporter(done_before))
                built = add_encoded(
                    ctx.index_dir,
                    batch,
                    labels=labels,
                    tags=params.tags,
                    lock_timeout=LOCK_TIMEOUT_S,
                )
            built.seconds = time.perf_counter() - start
            report = {**built.as_dict(), "added_ids": list(built.added)}
            tmp = mark.with_suffix(".tmp")
            tmp.write_text(json.dumps(report), encoding="utf-8")
            tmp.replace(mark)
        added.extend(report["added_ids"])
        duplicates.extend(report["duplicates"])
        skipped.extend(report["skipped"])
        seconds += float(report["seconds"])
        for stage, value in report.get("stages_s", {}).items():
            stages[stage] = stages.get(stage, 0.0) + float(value)
        done = done_before + len(chunk)
        ctx.progress(done / max(1, len(files)), f"{done} of {len(files)} clips")
    summary = {
        "index": str(ctx.index_dir),
        "files": len(files),
        "added": len(added),
        "duplicates": len(duplicates),
        "skipped": len(skipped),
        "stages_s": {k: round(v, 3) for k, v in stages.items()},
    }
    full = {
        **summary,
        "added_ids": added,
        "duplicate_clips": duplicates,
        "skipped_clips": skipped,
        "seconds": round(seconds, 2),
    }
    (ctx.output_dir / "report.json").write_text(json.dumps(full, indent=2), encoding="utf-8")
    return summary
