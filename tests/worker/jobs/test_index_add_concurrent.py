"""Two ``index-add`` jobs on one bundle at once, in two real ``mocap worker`` processes on one
SQLite job store: both encode at the same time (outside the bundle's lock), their commits
queue on the lock, and every clip ends up in the bundle exactly once."""

from __future__ import annotations

import json
import shutil
from collections import Counter
from pathlib import Path

import pytest

from mocap_db import make_engine
from tests.support.jobs import WorkerProcesses, wait_for
from worker.jobs import JobSpec, store
from worker.jobs.models import JobStatus
from worker.jobs.registry import TaskRegistry
from worker.jobs.sharded_build import merge_reports, wait_for_shards


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from indexer.library_build import build_index
    from motion.sample_data import generate_library

    root = Path(tmp_path_factory.mktemp("concurrent-add"))
    generate_library(root / "base", clips_per_class=1, seed=5, progress=False)
    generate_library(root / "extra", clips_per_class=2, seed=78, progress=False)
    build_index([root / "base"], root / "bundle", progress=False)
    return {"bundle": root / "bundle", "extra": root / "extra"}


@pytest.mark.slow
def test_two_workers_add_to_one_bundle_at_once_and_no_clip_is_lost(
    library: dict[str, Path],
    tmp_path: Path,
    registry: TaskRegistry,
    sqlite_url: str,
    worker_procs: WorkerProcesses,
) -> None:
    from indexer.bundle import IndexBundle

    dirs = {"data": tmp_path / "data", "index": tmp_path / "lib" / "index"}
    dirs["data"].mkdir()
    (tmp_path / "lib").mkdir()
    shutil.copytree(library["bundle"], dirs["index"])
    engine = make_engine(sqlite_url)
    for _ in range(2):
        worker_procs.start(database_url=sqlite_url, dirs=dirs)
    try:
        # Both workers are up once two sleeps have run in two processes.
        for _ in range(10):
            sleepers = [
                store.submit_job(
                    engine=engine, kind="sleep", parameters={"seconds": 2.0}, registry=registry
                ).job
                for _ in range(2)
            ]
            slept = [wait_for(engine, job.id, timeout=120) for job in sleepers]
            if len({j.worker_id for j in slept}) == 2:
                break
        else:
            pytest.fail(f"the two workers never ran jobs side by side: {worker_procs.logs()}")

        extra = sorted(str(p) for p in library["extra"].glob("*.bvh"))
        first, second = extra[:9], extra[8:]  # one clip in both
        batch = store.submit_batch(
            engine=engine,
            specs=[
                JobSpec("index-add", {"paths": part, "chunk_size": 3, "tags": [tag]})
                for part, tag in ((first, "a"), (second, "b"))
            ],
            registry=registry,
        )
        done = wait_for_shards(engine, [s.job for s in batch], progress=False, timeout_s=300)
    finally:
        engine.dispose()
    assert all(j.status == JobStatus.succeeded for j in done), (
        [j.error for j in done],
        worker_procs.logs(),
    )
    # Run by the two processes, at the same time.
    assert len({j.worker_id for j in done}) == 2
    a, b = done
    assert a.started_at is not None and b.started_at is not None
    assert a.finished_at is not None and b.finished_at is not None
    assert a.started_at < b.finished_at and b.started_at < a.finished_at
    reports = [
        json.loads((dirs["data"] / "results" / j.id / "report.json").read_text()) for j in done
    ]
    assert sum(r["added"] for r in reports) == 16 and sum(r["duplicates"] for r in reports) == 1
    assert all(r["stages_s"]["encode"] > 0 for r in reports)
    merged = merge_reports(done, data_dir=dirs["data"])
    assert merged.added == 16 and len(merged.workers) == 2 and not merged.failed
    with IndexBundle.open(dirs["index"]) as bundle:
        sources = Counter(r.source_path for r in bundle.clips())
        assert len(bundle) == 8 + 16
    assert set(sources.values()) == {1}
    assert set(extra) <= set(sources)
