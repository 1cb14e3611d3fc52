"""``mocap index build --jobs``: learn the models here, encode the clips in ``index-add`` jobs.

1. The models are learned on a seeded sample of the clips
   (:func:`indexer.library_build.learn_models`) and written into a new bundle with no clips
   (:func:`indexer.library_build.create_bundle`, atomic swap).
2. The files are split into shards, one ``index-add`` job each, submitted with
   :func:`worker.jobs.store.submit_batch` (what ``POST /v1/jobs/index-add/batch`` calls) through
   the deployment's enqueuer (:func:`worker.jobs.runtime.start_jobs_runtime`, as ``mocap
   serve`` starts it): Dramatiq when ``MOCAP_BROKER_URL`` is set, otherwise the database, which
   ``mocap worker`` processes poll, or ``local_workers`` worker processes started for the build.
3. Any number of worker processes encode the shards in parallel (outside the bundle's lock)
   and commit them one at a time (under it); :func:`wait_for_shards` follows them with a
   progress bar and :func:`merge_reports` adds their reports up, with the clips each worker
   process encoded per second.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sqlalchemy import select
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session

from mocap_common.progress import progress_bar
from mocap_db import read_only
from worker.jobs.enqueue import Enqueuer
from worker.jobs.errors import JobError
from worker.jobs.models import TERMINAL, JobRecord, JobStatus
from worker.jobs.store import MAX_BATCH, cancel_job, submit_batch
from worker.jobs.tasks.index_add import MAX_CLIPS
from worker.jobs.views import JobInfo, JobSpec

if TYPE_CHECKING:
    from indexer.encoder import PyramidEncoder
    from indexer.engine import RankingParams
    from indexer.sequences import SequenceEncoder
    from mocap_common.settings import Settings

CLIPS_PER_SHARD = 100
"""Default shard size: enough shards to spread over workers, each worth its commit."""
MAX_CHUNK = 1000
"""The largest ``chunk_size`` of an ``index-add`` job."""


def default_shards(n_files: int) -> int:
    """One shard per ``CLIPS_PER_SHARD`` files (at least one)."""
    return max(1, math.ceil(n_files / CLIPS_PER_SHARD))


def split_shards(files: Sequence[Path], shards: int) -> list[list[Path]]:
    """``files`` in ``shards`` contiguous runs of near-equal size (none empty).

    Raises
    ------
    ValueError
        ``shards`` below 1, or a shard above an ``index-add`` job's ``MAX_CLIPS`` files.
    """
    if shards < 1:
        raise ValueError(f"shards must be at least 1, got {shards}")
    shards = min(shards, max(1, len(files)))
    size, extra = divmod(len(files), shards)
    if size + (1 if extra else 0) > MAX_CLIPS:
        raise ValueError(
            f"{len(files)} files in {shards} shards is more than {MAX_CLIPS} a shard; "
            f"use at least {math.ceil(len(files) / MAX_CLIPS)} shards"
        )
    out, start = [], 0
    for number in range(shards):
        stop = start + size + (1 if number < extra else 0)
        out.append(list(files[start:stop]))
        start = stop
    return [shard for shard in out if shard]


def shard_parameters(
    shard: Sequence[Path],
    *,
    labels: dict[Path, str],
    tags: Sequence[str],
    chunk_size: int | None = None,
) -> dict[str, Any]:
    """The ``index-add`` parameters of one shard: absolute paths, their labels, one commit per
    ``chunk_size`` clips (default: the whole shard, at most ``MAX_CHUNK``)."""
    paths = [str(p.resolve()) for p in shard]
    given = {str(p.resolve()): labels[p.resolve()] for p in shard if p.resolve() in labels}
    return {
        "paths": paths,
        "labels": given,
        "tags": list(tags),
        "chunk_size": min(MAX_CHUNK, chunk_size or len(paths)),
    }


def submit_shards(
    *,
    engine: Engine,
    shards: Sequence[Sequence[Path]],
    labels: dict[Path, str],
    tags: Sequence[str],
    chunk_size: int | None = None,
    enqueuer: Enqueuer | None = None,
) -> list[JobInfo]:
    """One ``index-add`` job per shard, in batches of the store's ``MAX_BATCH``."""
    specs = [
        JobSpec(
            "index-add",
            shard_parameters(shard, labels=labels, tags=tags, chunk_size=chunk_size),
        )
        for shard in shards
    ]
    jobs: list[JobInfo] = []
    for start in range(0, len(specs), MAX_BATCH):
        batch = submit_batch(
            engine=engine, specs=specs[start : start + MAX_BATCH], enqueuer=enqueuer
        )
        jobs.extend(s.job for s in batch)
    return jobs


def _jobs(engine: Engine, ids: Sequence[str]) -> list[JobInfo]:
    with Session(read_only(engine)) as session:
        rows = session.scalars(select(JobRecord).where(JobRecord.id.in_(list(ids))))
        found = {row.id: JobInfo.from_record(row) for row in rows}
    return [found[i] for i in ids if i in found]


def wait_for_shards(
    engine: Engine,
    jobs: Sequence[JobInfo],
    *,
    progress: bool = True,
    poll_s: float = 0.5,
    timeout_s: float | None = None,
    waiting: Callable[[float], None] | None = None,
) -> list[JobInfo]:
    """Poll the jobs until every one has ended (succeeded, failed, dead or cancelled).

    The bar counts files (each job's progress times its files). ``waiting(seconds)`` is
    called once when no job has started after 30 s (no worker running?).

    Raises
    ------
    TimeoutError
        Some jobs had not ended after ``timeout_s``.
    """
    ids = [j.id for j in jobs]
    weights = {j.id: len(j.parameters.get("paths", [])) for j in jobs}
    total = sum(weights.values())
    start = time.monotonic()
    warned = False
    bar = progress_bar(range(total), "encoding (jobs)", enabled=progress, total=total)
    shown = 0.0
    try:
        while True:
            current = _jobs(engine, ids)
            done = sum(
                weights[j.id] * (1.0 if j.status in TERMINAL else j.progress) for j in current
            )
            bar.update(int(done) - int(shown))
            shown = float(int(done))
            if len(current) == len(ids) and all(j.status in TERMINAL for j in current):
                return current
            elapsed = time.monotonic() - start
            idle = all(j.status == JobStatus.queued and j.attempts == 0 for j in current)
            if waiting is not None and not warned and elapsed > 30.0 and idle:
                waiting(elapsed)
                warned = True
            if timeout_s is not None and elapsed > timeout_s:
                left = sum(1 for j in current if j.status not in TERMINAL)
                raise TimeoutError(f"{left} of {len(ids)} index-add jobs unfinished")
            time.sleep(poll_s)
    finally:
        bar.close()


@dataclass
class WorkerFigures:
    """What one worker process did, from its jobs' reports: the files its jobs read and
    encoded (``clips``), the wall and CPU seconds of that, and of its commits."""

    jobs: int = 0
    clips: int = 0
    encode_s: float = 0.0
    encode_cpu_s: float = 0.0
    commit_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        cpu = self.encode_cpu_s
        return {
            "jobs": self.jobs,
            "clips": self.clips,
            "encode_s": round(self.encode_s, 3),
            "encode_cpu_s": round(cpu, 3),
            "commit_s": round(self.commit_s, 3),
            "clips_per_s": round(self.clips / self.encode_s, 2) if self.encode_s > 0 else None,
            "clips_per_cpu_s": round(self.clips / cpu, 2) if cpu > 0 else None,
        }


def worker_process(worker_id: str | None) -> str:
    """``host:pid`` of a ``host:pid:role:random`` worker id (one process, many threads)."""
    if not worker_id:
        return "?"
    return ":".join(worker_id.split(":")[:2])


@dataclass
class ShardedReport:
    """The merged reports of a sharded build's jobs."""

    added: int = 0
    duplicates: list[dict[str, Any]] = field(default_factory=list)
    skipped: list[dict[str, Any]] = field(default_factory=list)
    failed: list[dict[str, Any]] = field(default_factory=list)
    stages: dict[str, float] = field(default_factory=dict)
    workers: dict[str, WorkerFigures] = field(default_factory=dict)
    wall_s: float = 0.0
    indexes: set[str] = field(default_factory=set)

    @property
    def clips_per_s_per_worker(self) -> float | None:
        """Clips encoded per second of encoding, over every worker process (median-free:
        the total clips over the total encoding seconds)."""
        clips = sum(w.clips for w in self.workers.values())
        seconds = sum(w.encode_s for w in self.workers.values())
        return clips / seconds if seconds > 0 else None

    def as_dict(self) -> dict[str, Any]:
        rate = self.clips_per_s_per_worker
        return {
            "added": self.added,
            "duplicates": self.duplicates,
            "skipped": self.skipped,
            "failed_jobs": self.failed,
            "stages_s": {k: round(v, 3) for k, v in self.stages.items()},
            "jobs_wall_s": round(self.wall_s, 3),
            "worker_processes": {k: w.as_dict() for k, w in sorted(self.workers.items())},
            "clips_per_s_per_worker": round(rate, 2) if rate is not None else None,
        }


def _details(data_dir: Path | None, job: JobInfo) -> dict[str, Any] | None:
    """The job's ``report.json`` when this machine sees the workers' data folder."""
    if data_dir is None or "report.json" not in job.result_files:
        return None
    path = data_dir / "results" / job.id / "report.json"
    try:
        loaded: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return loaded


def merge_reports(jobs: Sequence[JobInfo], *, data_dir: Path | None = None) -> ShardedReport:
    """Add up the finished jobs' reports (the details from ``data_dir`` when readable)."""
    out = ShardedReport()
    starts, ends = [], []
    for job in jobs:
        if job.status != JobStatus.succeeded or job.result_summary is None:
            out.failed.append({"job": job.id, "status": job.status.value, "error": job.error})
            continue
        summary = job.result_summary
        out.indexes.add(str(summary.get("index")))
        out.added += int(summary.get("added", 0))
        details = _details(data_dir, job)
        if details is not None:
            out.duplicates.extend(details.get("duplicate_clips", []))
            out.skipped.extend(details.get("skipped_clips", []))
        else:
            n_dup, n_skip = int(summary.get("duplicates", 0)), int(summary.get("skipped", 0))
            if n_dup:
                out.duplicates.append({"job": job.id, "count": n_dup})
            if n_skip:
                out.skipped.append({"job": job.id, "count": n_skip})
        stages = summary.get("stages_s", {})
        for stage, value in stages.items():
            out.stages[stage] = out.stages.get(stage, 0.0) + float(value)
        figures = out.workers.setdefault(worker_process(job.worker_id), WorkerFigures())
        figures.jobs += 1
        figures.clips += int(summary.get("files", 0))
        figures.encode_s += float(stages.get("encode", 0.0))
        figures.encode_cpu_s += float(stages.get("encode_cpu", 0.0))
        figures.commit_s += float(stages.get("commit", 0.0))
        if job.started_at is not None and job.finished_at is not None:
            starts.append(job.started_at)
            ends.append(job.finished_at)
    if starts:
        out.wall_s = (max(ends) - min(starts)).total_seconds()
    return out


@dataclass(frozen=True)
class JobsPlan:
    """How a sharded build uses the job system.

    Attributes
    ----------
    settings : Settings
        The deployment's ``MOCAP_*`` settings (database, data folder, broker, lease).
    shards : int or None
        ``index-add`` jobs (default :func:`default_shards`).
    chunk_size : int or None
        Clips per bundle commit in a job (default: the whole shard).
    local_workers : int
        Worker processes to start for the build (0: rely on ``mocap worker`` processes or a
        server's embedded worker on the same database).
    timeout_s : float or None
        Give up waiting after this long.
    """

    settings: Settings
    shards: int | None = None
    chunk_size: int | None = None
    local_workers: int = 0
    timeout_s: float | None = None


def build_with_jobs(
    files: Sequence[Path],
    index_dir: Path,
    plan: JobsPlan,
    *,
    labels: dict[Path, str] | None = None,
    tags: Sequence[str] = (),
    sequences: SequenceEncoder | None = None,
    pyramid: PyramidEncoder | None = None,
    params: RankingParams | None = None,
    learn_on: int | None = None,
    seed: int = 0,
    progress: bool = True,
    say: Callable[[str], None] = lambda _text: None,
) -> dict[str, Any]:
    """Learn the models, write the empty bundle, encode every file in ``index-add`` jobs.

    Returns the merged report (JSON-able): the counts and lists of a build, each stage's
    seconds (``learn`` here; ``encode`` and ``commit`` summed over the jobs), the jobs' wall
    time and what each worker process did.
    """
    from indexer.library_build import BuildReport, create_bundle, learn_models
    from mocap_db import make_engine
    from mocap_db.migrations import upgrade_database
    from worker.jobs.local import start_local_worker
    from worker.jobs.runtime import JobsRuntime, start_jobs_runtime

    start = time.perf_counter()
    settings = plan.settings
    jobs_settings = settings.jobs
    upgrade_database(settings.database_url)
    engine = make_engine(settings.database_url)
    # Workers first: their start-up (imports) overlaps the learning.
    if plan.local_workers and not jobs_settings.broker_url:
        # What start_jobs_runtime starts for `mocap serve`, quieter: the bar is the news here.
        handle = start_local_worker(
            database_url=settings.database_url,
            data_dir=settings.data_dir,
            index_dir=index_dir,
            processes=plan.local_workers,
            lease_s=jobs_settings.job_lease_s,
            log_level=logging.WARNING,
        )
        runtime = JobsRuntime(enqueuer=handle, local=handle, mode="embedded")
    else:
        runtime = start_jobs_runtime(
            database_url=settings.database_url,
            data_dir=settings.data_dir,
            index_dir=index_dir,
            broker_url=jobs_settings.broker_url,
            local_worker=False,
            lease_s=jobs_settings.job_lease_s,
            namespace=jobs_settings.broker_namespace,
            queue_name=jobs_settings.jobs_queue,
        )
    jobs: list[JobInfo] = []
    try:
        report = BuildReport()
        learned = learn_models(
            files,
            report,
            learn_on=learn_on,
            seed=seed,
            sequences=sequences,
            pyramid=pyramid,
            progress=progress,
        )
        create_bundle(index_dir, learned.model, params)
        learned_on = len(learned.clips)
        learned.clips.clear()  # the jobs read the files again: keep no motion here
        todo = [f for f in files if f not in learned.unreadable]
        jobs = submit_shards(
            engine=engine,
            shards=split_shards(todo, plan.shards or default_shards(len(todo))),
            labels=labels or {},
            tags=tags,
            chunk_size=plan.chunk_size,
            enqueuer=runtime.enqueuer,
        )
        say(
            f"{len(jobs)} index-add jobs of {len(todo)} clips submitted ({runtime.mode}); "
            + (
                f"{plan.local_workers} local worker processes run them"
                if plan.local_workers
                else "waiting for workers (mocap worker)"
            )
        )
        finished = wait_for_shards(
            engine,
            jobs,
            progress=progress,
            timeout_s=plan.timeout_s,
            waiting=lambda s: say(
                f"no job started after {s:.0f} s: is a `mocap worker` running on "
                f"{settings.database_url} with MOCAP_INDEX_DIR={index_dir}?"
            ),
        )
    except BaseException:
        # Interrupted or timed out: the jobs left would still fill the bundle later.
        _cancel_unfinished(engine, jobs)
        raise
    finally:
        runtime.close()
        engine.dispose()
    merged = merge_reports(finished, data_dir=settings.data_dir)
    stages = {**report.stages, **merged.stages}
    out = {
        "added": merged.added,
        "duplicates": merged.duplicates,
        "skipped": [{"file": f, "reason": r} for f, r in report.skipped] + merged.skipped,
        "seconds": round(time.perf_counter() - start, 2),
        "stages_s": {k: round(v, 3) for k, v in stages.items()},
        "learned_on": learned_on,
        "jobs": {
            "submitted": len(jobs),
            "succeeded": sum(1 for j in finished if j.status == JobStatus.succeeded),
            "failed": merged.failed,
            "mode": runtime.mode,
        },
        **{k: v for k, v in merged.as_dict().items() if k in _MERGED_FIGURES},
    }
    elsewhere = merged.indexes - {str(Path(index_dir).resolve())}
    if elsewhere:
        out["other_indexes"] = sorted(elsewhere)
    return out


def _cancel_unfinished(engine: Engine, jobs: Sequence[JobInfo]) -> None:
    for job in _jobs(engine, [j.id for j in jobs]):
        if job.status not in TERMINAL:
            with contextlib.suppress(JobError):
                cancel_job(engine=engine, job_id=job.id)


_MERGED_FIGURES = ("jobs_wall_s", "worker_processes", "clips_per_s_per_worker")
