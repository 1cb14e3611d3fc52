"""``index-add`` end to end: the same job on the embedded worker (SQLite) and on Dramatiq
(Redis + PostgreSQL) gives the same result; a repeat finds every clip already in."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import text

from mocap_db import make_engine
from tests.support.jobs import REDIS_URL, WorkerProcesses, wait_for
from worker.jobs import store
from worker.jobs.dramatiq_backend import DramatiqEnqueuer
from worker.jobs.local import start_local_worker
from worker.jobs.models import JobStatus
from worker.jobs.registry import TaskRegistry


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from indexer.library_build import build_index
    from motion.sample_data import generate_library

    root = Path(tmp_path_factory.mktemp("index-add"))
    generate_library(root / "base", clips_per_class=2, seed=5, progress=False)
    generate_library(root / "extra", clips_per_class=1, seed=77, progress=False)
    build_index([root / "base"], root / "bundle", progress=False)
    return {"bundle": root / "bundle", "extra": root / "extra"}


def setup_dirs(tmp: Path, library: dict[str, Path]) -> dict[str, Path]:
    dirs = {"data": tmp / "data", "index": tmp / "lib" / "index", "log": tmp / "log"}
    (tmp / "lib").mkdir(parents=True)
    shutil.copytree(library["bundle"], dirs["index"])
    uploads = dirs["data"] / "uploads" / "batch1"
    uploads.mkdir(parents=True)
    shutil.copy(library["extra"] / "wave_00.bvh", uploads / "wave_00.bvh")
    return dirs


def parameters(library: dict[str, Path]) -> dict[str, Any]:
    extra = library["extra"]
    paths = [str(p) for p in sorted(extra.glob("*.bvh")) if p.name != "wave_00.bvh"]
    return {
        "paths": paths,
        "uploads": ["batch1/wave_00.bvh"],
        "labels": {"batch1/wave_00.bvh": "wave", paths[0]: "first"},
        "tags": ["from-job"],
        "chunk_size": 3,
    }


def comparable(report: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in report.items() if k not in ("seconds", "index", "stages_s")}


def bundle_clips(index: Path) -> list[tuple[str, str | None, tuple[str, ...]]]:
    from indexer.bundle import IndexBundle

    with IndexBundle.open(index) as bundle:
        records = bundle.records(bundle.ids.tolist())
        return sorted((Path(r.source_path).name, r.label or "", tuple(r.tags)) for r in records)


@pytest.mark.slow
def test_index_add_gives_the_same_result_in_both_modes(
    library: dict[str, Path],
    tmp_path: Path,
    registry: TaskRegistry,
    pg_url: str,
    redis_namespace: str,
    worker_procs: WorkerProcesses,
) -> None:
    params = parameters(library)
    outcomes = {}

    # Embedded: SQLite and a local worker process.
    local = setup_dirs(tmp_path / "embedded", library)
    url = f"sqlite:///{tmp_path}/embedded/jobs.db"
    from mocap_db.migrations import upgrade_database

    upgrade_database(url)
    engine = make_engine(url)
    handle = start_local_worker(
        database_url=url, data_dir=local["data"], index_dir=local["index"], poll_interval_s=0.1
    )
    try:
        job = store.submit_job(
            engine=engine, kind="index-add", parameters=params, registry=registry, enqueuer=handle
        ).job
        done = wait_for(engine, job.id, timeout=180)
        assert done.status == JobStatus.succeeded, done.error
        assert done.result_files == ["report.json"]
        outcomes["embedded"] = json.loads(
            (local["data"] / "results" / job.id / "report.json").read_text()
        )
        # The same clips again (a new job): every one is already in the bundle.
        again = store.submit_job(
            engine=engine, kind="index-add", parameters=params, registry=registry, enqueuer=handle
        ).job
        repeat = wait_for(engine, again.id, timeout=180)
        assert repeat.status == JobStatus.succeeded, repeat.error
        assert repeat.result_summary is not None
        assert repeat.result_summary["added"] == 0 and repeat.result_summary["duplicates"] == 8
    finally:
        handle.stop()
        engine.dispose()

    # Scale-out: PostgreSQL, Redis and a `mocap worker --broker-url` process.
    remote = setup_dirs(tmp_path / "dramatiq", library)
    pg = make_engine(pg_url)
    with pg.begin() as conn:
        conn.execute(text("TRUNCATE jobs, api_keys"))
    worker_procs.start(
        database_url=pg_url, dirs=remote, broker_url=REDIS_URL, namespace=redis_namespace
    )
    enqueuer = DramatiqEnqueuer(REDIS_URL, namespace=redis_namespace)
    try:
        job = store.submit_job(
            engine=pg, kind="index-add", parameters=params, registry=registry, enqueuer=enqueuer
        ).job
        done = wait_for(pg, job.id, timeout=180)
        assert done.status == JobStatus.succeeded, (done.error, worker_procs.logs())
        outcomes["dramatiq"] = json.loads(
            (remote["data"] / "results" / job.id / "report.json").read_text()
        )
    finally:
        enqueuer.close()
        pg.dispose()

    embedded, dramatiq = outcomes["embedded"], outcomes["dramatiq"]
    assert embedded["added"] == 8 and embedded["skipped"] == 0 and embedded["duplicates"] == 0
    assert comparable(embedded) == comparable(dramatiq)
    assert bundle_clips(local["index"]) == bundle_clips(remote["index"])
    added = [c for c in bundle_clips(local["index"]) if "from-job" in c[2]]
    assert len(added) == 8
    assert ("wave_00.bvh", "wave", ("from-job",)) in added
    # The checkpoints of the finished jobs are gone with their staging folders.
    assert list((local["data"] / "results" / ".staging").iterdir()) == []


def test_index_add_refuses_bad_parameters(registry: TaskRegistry) -> None:
    from worker.jobs.errors import InvalidJobParametersError

    spec = registry.get("index-add")
    for bad in (
        {},
        {"paths": ["relative/file.bvh"]},
        {"uploads": ["/abs.bvh"]},
        {"uploads": ["a/../../x.bvh"]},
        {"uploads": ["a.bvh"], "labels": {"b.bvh": "x"}},
        {"uploads": ["a.bvh"], "chunk_size": 0},
    ):
        with pytest.raises(InvalidJobParametersError):
            spec.validate(bad)


@pytest.mark.slow
def test_a_rerun_skips_the_chunks_an_earlier_attempt_committed(
    library: dict[str, Path], tmp_path: Path, registry: TaskRegistry, sqlite_url: str
) -> None:
    from mocap_db.migrations import upgrade_database

    dirs = setup_dirs(tmp_path / "rerun", library)
    upgrade_database(sqlite_url)
    engine = make_engine(sqlite_url)
    params = {**parameters(library), "chunk_size": 4}
    job = store.submit_job(
        engine=engine, kind="index-add", parameters=params, registry=registry
    ).job
    # What an attempt that committed chunk 0 and then died leaves behind.
    checkpoints = dirs["data"] / "results" / ".staging" / f"{job.id}.checkpoints"
    checkpoints.mkdir(parents=True)
    earlier = {
        "added_ids": [9001, 9002, 9003, 9004],
        "duplicates": [],
        "skipped": [],
        "seconds": 0.5,
    }
    (checkpoints / "chunk-00000.json").write_text(json.dumps(earlier))
    handle = start_local_worker(
        database_url=sqlite_url,
        data_dir=dirs["data"],
        index_dir=dirs["index"],
        poll_interval_s=0.1,
    )
    try:
        done = wait_for(engine, job.id, timeout=180)
    finally:
        handle.stop()
        engine.dispose()
    assert done.status == JobStatus.succeeded, done.error
    report = json.loads((dirs["data"] / "results" / job.id / "report.json").read_text())
    assert report["added"] == 8 and report["added_ids"][:4] == [9001, 9002, 9003, 9004]
    # Only the second chunk's 4 clips went into the bundle.
    assert len([c for c in bundle_clips(dirs["index"]) if "from-job" in c[2]]) == 4
    assert not checkpoints.exists()
