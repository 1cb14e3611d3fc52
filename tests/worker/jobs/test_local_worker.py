"""The embedded worker (spawned processes polling the database) on SQLite and PostgreSQL."""

from __future__ import annotations

from collections.abc import Iterator
from itertools import pairwise
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy.engine import Engine

from tests.support.jobs import LEASE_S, wait_for
from tests.worker.jobs.tasks_for_tests import MODULE as TEST_TASKS
from tests.worker.jobs.tasks_for_tests import starts
from worker.jobs import store
from worker.jobs.local import LocalWorkerHandle, start_local_worker
from worker.jobs.models import JobStatus
from worker.jobs.registry import TaskRegistry


class Workers:
    def __init__(self, database_url: str, dirs: dict[str, Path]) -> None:
        self.database_url = database_url
        self.dirs = dirs
        self.handles: list[LocalWorkerHandle] = []

    def start(self, **overrides: Any) -> LocalWorkerHandle:
        options: dict[str, Any] = {
            "lease_s": LEASE_S,
            "poll_interval_s": 0.1,
            "sweep_interval_s": 0.3,
            "task_modules": [TEST_TASKS],
        }
        options.update(overrides)
        handle = start_local_worker(
            database_url=self.database_url,
            data_dir=self.dirs["data"],
            index_dir=self.dirs["index"],
            **options,
        )
        self.handles.append(handle)
        return handle


@pytest.fixture
def workers(database_url: str, dirs: dict[str, Path]) -> Iterator[Workers]:
    w = Workers(database_url, dirs)
    yield w
    for handle in w.handles:
        handle.stop(timeout=5)


def result_dirs(data: Path) -> list[str]:
    root = data / "results"
    return (
        sorted(p.name for p in root.iterdir() if not p.name.startswith("."))
        if root.exists()
        else []
    )


def test_a_worker_killed_mid_job_the_job_reruns_once(
    engine: Engine, registry: TaskRegistry, workers: Workers, dirs: dict[str, Path]
) -> None:
    first = workers.start()
    job = store.submit_job(
        engine=engine,
        kind="test-slow",
        registry=registry,
        enqueuer=first,
        parameters={"log_dir": str(dirs["log"]), "seconds": 2.0, "steps": 20},
    ).job
    wait_for(engine, job.id, lambda j: j.status == JobStatus.running and j.progress >= 0.2)
    first.kill()  # SIGKILL: no clean-up, the lease is left to expire
    assert not first.is_alive()
    assert store.get_job(engine=engine, job_id=job.id).status == JobStatus.running
    workers.start()
    done = wait_for(engine, job.id, timeout=30)
    assert done.status == JobStatus.succeeded, done
    assert done.attempts == 2
    assert [a for a, _ in starts(dirs["log"], job.id)] == [1, 2]
    assert done.result_files == ["out.txt"]
    assert result_dirs(dirs["data"]) == [job.id]
    assert (dirs["data"] / "results" / job.id / "out.txt").read_text() == "attempt 2\n"
    assert list((dirs["data"] / "results" / ".staging").iterdir()) == []


def test_an_always_failing_task_backs_off_then_dies(
    engine: Engine, registry: TaskRegistry, workers: Workers, dirs: dict[str, Path]
) -> None:
    handle = workers.start()
    job = store.submit_job(
        engine=engine,
        kind="test-fail",
        registry=registry,
        enqueuer=handle,
        parameters={"log_dir": str(dirs["log"])},
    ).job
    dead = wait_for(engine, job.id, timeout=30)
    assert dead.status == JobStatus.dead
    assert dead.attempts == 3 == dead.max_attempts
    assert dead.error == "attempt 3: RuntimeError: always fails (attempt 3)"
    runs = starts(dirs["log"], job.id)
    assert [a for a, _ in runs] == [1, 2, 3]
    gaps = [b - a for (_, a), (_, b) in pairwise(runs)]
    # backoff_base_s = 0.4: 0.4 s before the 2nd run, 0.8 s before the 3rd.
    assert gaps[0] >= 0.4 and gaps[1] >= 0.8, gaps
    assert gaps[1] > gaps[0]
    assert result_dirs(dirs["data"]) == []
    with pytest.raises(Exception, match="ended dead"):
        store.result_files(engine=engine, data_dir=dirs["data"], job_id=job.id)


def test_cancelling_a_running_and_a_queued_job(
    engine: Engine, registry: TaskRegistry, workers: Workers, dirs: dict[str, Path]
) -> None:
    handle = workers.start()  # one process: it runs one job at a time
    params = {"log_dir": str(dirs["log"]), "seconds": 30.0, "steps": 300}
    running = store.submit_job(
        engine=engine, kind="test-slow", registry=registry, enqueuer=handle, parameters=params
    ).job
    wait_for(engine, running.id, lambda j: j.status == JobStatus.running)
    queued = store.submit_job(
        engine=engine, kind="test-slow", registry=registry, enqueuer=handle, parameters=params
    ).job
    assert store.cancel_job(engine=engine, job_id=queued.id).status == JobStatus.cancelled
    assert store.cancel_job(engine=engine, job_id=running.id).status == JobStatus.cancelled
    # The worker must drop the 30 s task: a job submitted now runs within seconds.
    after = store.submit_job(engine=engine, kind="noop", registry=registry, enqueuer=handle).job
    assert wait_for(engine, after.id, timeout=20).status == JobStatus.succeeded
    assert store.get_job(engine=engine, job_id=running.id).status == JobStatus.cancelled
    assert store.get_job(engine=engine, job_id=running.id).attempts == 1
    q = store.get_job(engine=engine, job_id=queued.id)
    assert q.status == JobStatus.cancelled and q.attempts == 0
    assert starts(dirs["log"], queued.id) == []
    assert len(starts(dirs["log"], running.id)) == 1
    assert result_dirs(dirs["data"]) == [after.id]


def test_cancelling_a_task_that_never_checks_in_interrupts_it(
    engine: Engine, registry: TaskRegistry, workers: Workers, dirs: dict[str, Path]
) -> None:
    handle = workers.start()
    job = store.submit_job(
        engine=engine,
        kind="test-quiet",
        registry=registry,
        enqueuer=handle,
        parameters={"log_dir": str(dirs["log"]), "seconds": 30.0},
    ).job
    wait_for(engine, job.id, lambda j: j.status == JobStatus.running)
    store.cancel_job(engine=engine, job_id=job.id)
    # The heartbeat thread sees the cancellation (every lease/3 s) and interrupts the task.
    after = store.submit_job(engine=engine, kind="noop", registry=registry, enqueuer=handle).job
    assert wait_for(engine, after.id, timeout=20).status == JobStatus.succeeded
    assert store.get_job(engine=engine, job_id=job.id).status == JobStatus.cancelled


def test_the_time_limit_stops_a_task_that_never_checks_in(
    engine: Engine, registry: TaskRegistry, workers: Workers, dirs: dict[str, Path]
) -> None:
    handle = workers.start()
    job = store.submit_job(
        engine=engine,
        kind="test-spin",
        registry=registry,
        enqueuer=handle,
        parameters={"log_dir": str(dirs["log"]), "seconds": 60.0},
    ).job
    dead = wait_for(engine, job.id, timeout=40)
    assert dead.status == JobStatus.dead and dead.attempts == 1
    assert "TaskTimeLimit" in (dead.error or "")
    assert dead.finished_at is not None and dead.started_at is not None
    # Stopped by the 1 s limit, not by the end of its 60 s spin.
    assert (dead.finished_at - dead.started_at).total_seconds() < 30


def test_a_restart_with_jobs_queued_and_running_loses_none(
    engine: Engine, registry: TaskRegistry, workers: Workers, dirs: dict[str, Path]
) -> None:
    first = workers.start()
    slow = store.submit_job(
        engine=engine,
        kind="test-slow",
        registry=registry,
        enqueuer=first,
        parameters={"log_dir": str(dirs["log"]), "seconds": 1.0, "steps": 10},
    ).job
    wait_for(engine, slow.id, lambda j: j.status == JobStatus.running)
    queued = [
        store.submit_job(engine=engine, kind="noop", registry=registry, enqueuer=first).job.id
        for _ in range(5)
    ]
    first.kill()  # the server process (and its embedded worker) dies
    workers.start()  # the server comes back
    assert wait_for(engine, slow.id, timeout=30).status == JobStatus.succeeded
    for job_id in queued:
        job = wait_for(engine, job_id, timeout=10)
        assert job.status == JobStatus.succeeded and job.attempts == 1
    assert store.get_job(engine=engine, job_id=slow.id).attempts == 2


def test_the_runtime_the_server_starts(sqlite_url: str, dirs: dict[str, Path]) -> None:
    from mocap_db import make_engine
    from worker.jobs.dramatiq_backend import DramatiqEnqueuer
    from worker.jobs.runtime import start_jobs_runtime

    runtime = start_jobs_runtime(
        database_url=sqlite_url, data_dir=dirs["data"], index_dir=dirs["index"]
    )
    engine = make_engine(sqlite_url)
    try:
        assert runtime.mode == "embedded" and runtime.local is not None
        job = store.submit_job(engine=engine, kind="noop", enqueuer=runtime.enqueuer).job
        assert wait_for(engine, job.id, timeout=20).status == JobStatus.succeeded
    finally:
        runtime.close()
        engine.dispose()
    assert not runtime.local.is_alive()
    remote = start_jobs_runtime(
        database_url=sqlite_url,
        data_dir=dirs["data"],
        index_dir=dirs["index"],
        broker_url="redis://127.0.0.1:6379/0",
    )
    assert remote.mode == "dramatiq" and remote.local is None
    assert isinstance(remote.enqueuer, DramatiqEnqueuer)
    remote.close()


def test_sigterm_lets_the_foreground_worker_finish_its_job(
    sqlite_url: str, registry: TaskRegistry, dirs: dict[str, Path], tmp_path: Path
) -> None:
    import signal

    from mocap_db import make_engine
    from tests.support.jobs import WorkerProcesses

    procs = WorkerProcesses(tmp_path)
    engine = make_engine(sqlite_url)
    try:
        proc = procs.start(database_url=sqlite_url, dirs=dirs)  # `mocap worker`, no broker
        job = store.submit_job(
            engine=engine,
            kind="test-slow",
            registry=registry,
            parameters={"log_dir": str(dirs["log"]), "seconds": 1.5, "steps": 15},
        ).job
        wait_for(engine, job.id, lambda j: j.status == JobStatus.running, timeout=30)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=20) == 0, procs.logs()
        done = store.get_job(engine=engine, job_id=job.id)
        assert done.status == JobStatus.succeeded and done.attempts == 1
    finally:
        procs.stop_all()
        engine.dispose()
