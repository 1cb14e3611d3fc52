"""Scale-out: ``mocap worker --broker-url`` processes (Dramatiq, the real Redis) on PostgreSQL."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from itertools import pairwise
from pathlib import Path

import pytest
from sqlalchemy import text
from sqlalchemy.engine import Engine

from mocap_db import make_engine
from tests.support.jobs import REDIS_URL, WorkerProcesses, wait_for
from tests.worker.jobs.tasks_for_tests import starts
from worker.jobs import store
from worker.jobs.dramatiq_backend import DramatiqEnqueuer
from worker.jobs.models import JobStatus
from worker.jobs.registry import TaskRegistry


@pytest.fixture
def pg_engine(pg_url: str) -> Iterator[Engine]:
    engine = make_engine(pg_url)
    with engine.begin() as conn:
        conn.execute(text("TRUNCATE jobs, api_keys"))
    yield engine
    engine.dispose()


@pytest.fixture
def enqueuer(redis_namespace: str) -> Iterator[DramatiqEnqueuer]:
    enq = DramatiqEnqueuer(REDIS_URL, namespace=redis_namespace)
    yield enq
    enq.close()


def start(
    procs: WorkerProcesses,
    pg_url: str,
    dirs: dict[str, Path],
    namespace: str,
    *,
    requeue_after_s: float = 2.0,
) -> None:
    procs.start(
        database_url=pg_url,
        dirs=dirs,
        broker_url=REDIS_URL,
        namespace=namespace,
        requeue_after_s=requeue_after_s,
    )


def test_jobs_run_through_redis_and_a_lost_message_is_resent(
    pg_url: str,
    pg_engine: Engine,
    registry: TaskRegistry,
    enqueuer: DramatiqEnqueuer,
    redis_namespace: str,
    worker_procs: WorkerProcesses,
    dirs: dict[str, Path],
) -> None:
    start(worker_procs, pg_url, dirs, redis_namespace)
    subs = [
        store.submit_job(
            engine=pg_engine,
            kind="sleep",
            parameters={"seconds": 0.2, "steps": 2},
            registry=registry,
            enqueuer=enqueuer,
        )
        for _ in range(4)
    ]
    for sub in subs:
        job = wait_for(pg_engine, sub.job.id, timeout=30)
        assert job.status == JobStatus.succeeded, worker_procs.logs()
        assert job.result_files == ["slept.json"] and job.attempts == 1
        assert "dramatiq" in (job.worker_id or "")
    # A job committed but never sent (the API died between commit and send): the sweeper
    # re-sends it once its message is older than --requeue-after-s (2 s here).
    orphan = store.submit_job(engine=pg_engine, kind="noop", registry=registry, enqueuer=None)
    assert wait_for(pg_engine, orphan.job.id, timeout=20).status == JobStatus.succeeded


def test_a_dramatiq_worker_killed_mid_job_the_job_reruns_once(
    pg_url: str,
    pg_engine: Engine,
    registry: TaskRegistry,
    enqueuer: DramatiqEnqueuer,
    redis_namespace: str,
    worker_procs: WorkerProcesses,
    dirs: dict[str, Path],
) -> None:
    start(worker_procs, pg_url, dirs, redis_namespace)
    job = store.submit_job(
        engine=pg_engine,
        kind="test-slow",
        registry=registry,
        enqueuer=enqueuer,
        parameters={"log_dir": str(dirs["log"]), "seconds": 2.0, "steps": 20},
    ).job
    wait_for(
        pg_engine, job.id, lambda j: j.status == JobStatus.running and j.progress >= 0.2, timeout=30
    )
    victim = worker_procs.procs[0]
    victim.send_signal(signal.SIGKILL)
    victim.wait(5)
    start(worker_procs, pg_url, dirs, redis_namespace)
    done = wait_for(pg_engine, job.id, timeout=40)
    assert done.status == JobStatus.succeeded, worker_procs.logs()
    assert done.attempts == 2
    assert [a for a, _ in starts(dirs["log"], job.id)] == [1, 2]
    assert done.result_files == ["out.txt"]
    results = [p.name for p in (dirs["data"] / "results").iterdir() if p.name != ".staging"]
    assert results == [job.id]


def test_retries_with_backoff_then_dead_and_cancelling_through_dramatiq(
    pg_url: str,
    pg_engine: Engine,
    registry: TaskRegistry,
    enqueuer: DramatiqEnqueuer,
    redis_namespace: str,
    worker_procs: WorkerProcesses,
    dirs: dict[str, Path],
) -> None:
    start(worker_procs, pg_url, dirs, redis_namespace)
    log = str(dirs["log"])
    failing = store.submit_job(
        engine=pg_engine,
        kind="test-fail",
        registry=registry,
        enqueuer=enqueuer,
        parameters={"log_dir": log},
    ).job
    long = store.submit_job(
        engine=pg_engine,
        kind="test-slow",
        registry=registry,
        enqueuer=enqueuer,
        parameters={"log_dir": log, "seconds": 30.0, "steps": 300},
    ).job
    wait_for(pg_engine, long.id, lambda j: j.status == JobStatus.running, timeout=30)
    store.cancel_job(engine=pg_engine, job_id=long.id)
    dead = wait_for(pg_engine, failing.id, timeout=30)
    assert dead.status == JobStatus.dead and dead.attempts == 3, worker_procs.logs()
    assert dead.error == "attempt 3: RuntimeError: always fails (attempt 3)"
    runs = starts(dirs["log"], failing.id)
    gaps = [b - a for (_, a), (_, b) in pairwise(runs)]
    assert gaps[0] >= 0.4 and gaps[1] >= 0.8, gaps  # delayed messages honour the backoff
    # The cancelled task stopped: both threads are free again for a new job.
    after = [
        store.submit_job(engine=pg_engine, kind="noop", registry=registry, enqueuer=enqueuer).job
        for _ in range(2)
    ]
    for job in after:
        assert wait_for(pg_engine, job.id, timeout=30).status == JobStatus.succeeded
    cancelled = store.get_job(engine=pg_engine, job_id=long.id)
    assert cancelled.status == JobStatus.cancelled and len(starts(dirs["log"], long.id)) == 1


def test_a_message_that_arrives_before_the_job_is_due_is_deferred(
    pg_url: str,
    pg_engine: Engine,
    registry: TaskRegistry,
    enqueuer: DramatiqEnqueuer,
    redis_namespace: str,
    worker_procs: WorkerProcesses,
    dirs: dict[str, Path],
) -> None:
    from datetime import timedelta

    from sqlalchemy import update

    from mocap_db import utcnow
    from worker.jobs.models import JobRecord

    # The stale-message sweep would re-send it only at due + 20 s: far from the deferral.
    start(worker_procs, pg_url, dirs, redis_namespace, requeue_after_s=20.0)
    warm = store.submit_job(engine=pg_engine, kind="noop", registry=registry, enqueuer=enqueuer)
    wait_for(pg_engine, warm.job.id, timeout=30)
    job = store.submit_job(engine=pg_engine, kind="noop", registry=registry).job
    due = utcnow() + timedelta(seconds=2)
    with pg_engine.begin() as conn:  # as a retry after a 2 s backoff looks
        conn.execute(
            update(JobRecord)
            .where(JobRecord.id == job.id)
            .values(next_attempt_at=due, enqueued_at=due)
        )
    enqueuer.enqueue(job.id)  # ... but its message comes at once (a duplicate, clock skew)
    done = wait_for(pg_engine, job.id, timeout=60)
    assert done.status == JobStatus.succeeded and done.started_at is not None
    assert done.started_at >= due
    # Re-sent with the remaining delay, not left to the sweep (due + 20 s).
    assert (done.started_at - due).total_seconds() < 10.0, worker_procs.logs()
