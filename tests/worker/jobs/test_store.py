"""The store on SQLite and PostgreSQL: submission, idempotency, listing, cancelling, leases."""

from __future__ import annotations

import threading
import time
from datetime import timedelta
from pathlib import Path

import pytest
from sqlalchemy.engine import Engine

from worker.jobs import store
from worker.jobs.errors import (
    BatchTooLargeError,
    IdempotencyConflictError,
    InvalidCursorError,
    InvalidJobParametersError,
    JobCancelledError,
    JobNotCancellableError,
    JobNotFinishedError,
    JobNotFoundError,
    JobResultUnavailableError,
    LeaseLostError,
    UnknownJobKindError,
)
from worker.jobs.models import JobStatus
from worker.jobs.registry import TaskRegistry
from worker.jobs.store import LeaseState
from worker.jobs.views import JobFilter, JobSpec, Paging


def test_same_idempotency_key_twice_gives_one_job(engine: Engine, registry: TaskRegistry) -> None:
    first = store.submit_job(
        engine=engine,
        kind="noop",
        parameters={"echo": "a"},
        idempotency_key="k1",
        registry=registry,
    )
    again = store.submit_job(
        engine=engine,
        kind="noop",
        parameters={"echo": "a"},
        idempotency_key="k1",
        registry=registry,
    )
    assert first.created and not again.created
    assert again.job.id == first.job.id
    assert len(store.list_jobs(engine=engine).items) == 1
    # The key is scoped by owner: another key's owner gets a job of its own.
    other = store.submit_job(
        engine=engine,
        kind="noop",
        parameters={"echo": "a"},
        idempotency_key="k1",
        owner_key_id="key2",
        registry=registry,
    )
    assert other.created and other.job.id != first.job.id
    with pytest.raises(IdempotencyConflictError) as info:
        store.submit_job(
            engine=engine,
            kind="noop",
            parameters={"echo": "b"},
            idempotency_key="k1",
            registry=registry,
        )
    assert info.value.existing_job_id == first.job.id


def test_concurrent_submissions_with_one_key_make_one_job(
    engine: Engine, registry: TaskRegistry
) -> None:
    ids: list[str] = []
    errors: list[BaseException] = []

    def submit() -> None:
        try:
            sub = store.submit_job(
                engine=engine, kind="noop", idempotency_key="race", registry=registry
            )
            ids.append(sub.job.id)
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=submit) for _ in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(set(ids)) == 1 and len(ids) == 6


def test_bad_kind_and_parameters_are_domain_errors(engine: Engine, registry: TaskRegistry) -> None:
    with pytest.raises(UnknownJobKindError) as unknown:
        store.submit_job(engine=engine, kind="no-such-kind", registry=registry)
    assert unknown.value.kind == "UnknownJobKind" and "noop" in unknown.value.known
    with pytest.raises(InvalidJobParametersError) as bad:
        store.submit_job(engine=engine, kind="sleep", parameters={"seconds": -1}, registry=registry)
    assert bad.value.errors[0]["loc"] == ["seconds"]
    with pytest.raises(InvalidJobParametersError):
        store.submit_job(engine=engine, kind="noop", parameters={"extra": 1}, registry=registry)
    with pytest.raises(InvalidJobParametersError):
        store.submit_job(
            engine=engine,
            kind="index-add",
            parameters={"uploads": ["../etc/passwd"]},
            registry=registry,
        )
    assert store.list_jobs(engine=engine).items == []


def test_a_batch_is_all_or_nothing(engine: Engine, registry: TaskRegistry) -> None:
    specs = [JobSpec("noop", {"echo": str(i)}) for i in range(3)]
    with pytest.raises(InvalidJobParametersError) as bad:
        store.submit_batch(
            engine=engine, specs=[*specs, JobSpec("sleep", {"seconds": "x"})], registry=registry
        )
    assert bad.value.index == 3
    assert store.list_jobs(engine=engine).items == []
    subs = store.submit_batch(
        engine=engine, specs=[*specs, JobSpec("noop", {}, idempotency_key="b")], registry=registry
    )
    assert [s.created for s in subs] == [True] * 4
    again = store.submit_batch(
        engine=engine, specs=[JobSpec("noop", {}, idempotency_key="b")], registry=registry
    )
    assert not again[0].created and again[0].job.id == subs[3].job.id
    with pytest.raises(BatchTooLargeError):
        store.submit_batch(engine=engine, specs=[], registry=registry)


def test_listing_filters_and_pages(engine: Engine, registry: TaskRegistry) -> None:
    made = [
        store.submit_job(
            engine=engine,
            kind="noop" if i % 2 else "sleep",
            owner_key_id="a" if i < 5 else "b",
            registry=registry,
        ).job.id
        for i in range(7)
    ]
    seen: list[str] = []
    cursor = None
    while True:
        page = store.list_jobs(engine=engine, paging=Paging(limit=3, cursor=cursor))
        seen += [j.id for j in page.items]
        cursor = page.next_cursor
        if cursor is None:
            break
    assert sorted(seen) == sorted(made) and len(seen) == 7
    created = [j.created_at for j in store.list_jobs(engine=engine).items]
    assert created == sorted(created, reverse=True)
    only = store.list_jobs(engine=engine, filters=JobFilter(kinds=["noop"], owner_key_id="a"))
    assert {j.kind for j in only.items} == {"noop"} and len(only.items) == 2
    queued = store.list_jobs(engine=engine, filters=JobFilter(statuses=[JobStatus.running]))
    assert queued.items == []
    with pytest.raises(InvalidCursorError):
        store.list_jobs(engine=engine, paging=Paging(cursor="bm9wZQ"))


def test_owner_scoping_hides_other_keys_jobs(engine: Engine, registry: TaskRegistry) -> None:
    job = store.submit_job(engine=engine, kind="noop", owner_key_id="a", registry=registry).job
    assert store.get_job(engine=engine, job_id=job.id, owner_key_id="a").id == job.id
    assert store.get_job(engine=engine, job_id=job.id).id == job.id  # admin: no owner filter
    with pytest.raises(JobNotFoundError):
        store.get_job(engine=engine, job_id=job.id, owner_key_id="b")
    with pytest.raises(JobNotFoundError):
        store.cancel_job(engine=engine, job_id=job.id, owner_key_id="b")
    with pytest.raises(JobNotFoundError):
        store.get_job(engine=engine, job_id="not-an-id")


def test_cancel_a_queued_job_and_results_of_unfinished_jobs(
    engine: Engine, registry: TaskRegistry, tmp_path: Path
) -> None:
    job = store.submit_job(engine=engine, kind="noop", registry=registry).job
    with pytest.raises(JobNotFinishedError):
        store.result_files(engine=engine, data_dir=tmp_path, job_id=job.id)
    cancelled = store.cancel_job(engine=engine, job_id=job.id)
    assert cancelled.status == JobStatus.cancelled and cancelled.finished_at is not None
    assert store.cancel_job(engine=engine, job_id=job.id).status == JobStatus.cancelled
    assert store.claim_next(engine=engine, worker_id="w", lease_s=5) is None
    with pytest.raises(JobResultUnavailableError):
        store.result_files(engine=engine, data_dir=tmp_path, job_id=job.id)


def test_lease_fencing_expiry_and_exactly_once_publication(
    engine: Engine, registry: TaskRegistry, tmp_path: Path
) -> None:
    job = store.submit_job(engine=engine, kind="noop", registry=registry).job
    first = store.claim_next(engine=engine, worker_id="w1", lease_s=0.2)
    assert first is not None and first.attempt == 1
    assert store.claim_next(engine=engine, worker_id="w2", lease_s=5) is None
    assert store.heartbeat(engine=engine, claim=first, lease_s=0.2) is LeaseState.held
    time.sleep(0.3)
    swept = store.sweep_expired_leases(engine=engine)
    assert swept.requeued == [job.id] and swept.dead == []
    second = store.claim_next(engine=engine, worker_id="w2", lease_s=5)
    assert second is not None and second.attempt == 2
    # The first worker was only slow: every write of its claim is refused now.
    assert store.heartbeat(engine=engine, claim=first, lease_s=5) is LeaseState.lost
    staged = tmp_path / "results" / ".staging" / f"{job.id}.1"
    staged.mkdir(parents=True)
    (staged / "a.txt").write_text("first")
    with pytest.raises(LeaseLostError):
        store.complete(engine=engine, claim=first, data_dir=tmp_path, staging=staged)
    assert not (tmp_path / "results" / job.id).exists()
    # Attempt 2 publishes; a repeat publication (re-run after a lost commit) keeps the first.
    staged2 = tmp_path / "results" / ".staging" / f"{job.id}.2"
    staged2.mkdir(parents=True)
    (staged2 / "b.txt").write_text("second")
    done = store.complete(engine=engine, claim=second, data_dir=tmp_path, staging=staged2)
    assert done.status == JobStatus.succeeded and done.result_files == ["b.txt"]
    assert done.attempts == 2
    files = store.result_files(engine=engine, data_dir=tmp_path, job_id=job.id)
    assert [p.read_text() for p in files] == ["second"]
    with pytest.raises(JobNotCancellableError):
        store.cancel_job(engine=engine, job_id=job.id)


def test_failures_back_off_then_the_job_is_dead(engine: Engine, registry: TaskRegistry) -> None:
    job = store.submit_job(engine=engine, kind="noop", max_attempts=2, registry=registry).job
    claim = store.claim_next(engine=engine, worker_id="w", lease_s=5)
    assert claim is not None
    retry = store.fail(engine=engine, claim=claim, error="boom", backoff_s=30)
    assert retry.status == JobStatus.queued and retry.next_attempt_at is not None
    assert retry.next_attempt_at - retry.updated_at >= timedelta(seconds=29)
    assert store.claim_next(engine=engine, worker_id="w", lease_s=5) is None  # not due yet
    assert store.claim_job(engine=engine, job_id=job.id, worker_id="w", lease_s=5) is None
    # Make it due now, as if the 30 s had passed.
    with engine.begin() as conn:
        from sqlalchemy import update

        from mocap_db import utcnow
        from worker.jobs.models import JobRecord

        conn.execute(update(JobRecord).values(next_attempt_at=utcnow()))
    claim2 = store.claim_job(engine=engine, job_id=job.id, worker_id="w", lease_s=5)
    assert claim2 is not None and claim2.attempt == 2
    dead = store.fail(engine=engine, claim=claim2, error="boom again", backoff_s=30)
    assert dead.status == JobStatus.dead and dead.error == "attempt 2: boom again"
    assert dead.finished_at is not None


def test_a_running_job_cancelled_is_seen_by_its_worker(
    engine: Engine, registry: TaskRegistry, tmp_path: Path
) -> None:
    job = store.submit_job(engine=engine, kind="noop", registry=registry).job
    claim = store.claim_next(engine=engine, worker_id="w", lease_s=5)
    assert claim is not None
    assert store.cancel_job(engine=engine, job_id=job.id).status == JobStatus.cancelled
    assert store.heartbeat(engine=engine, claim=claim, lease_s=5) is LeaseState.cancelled
    assert (
        store.report_progress(engine=engine, claim=claim, fraction=0.5, message=None, lease_s=5)
        is LeaseState.cancelled
    )
    with pytest.raises(JobCancelledError):
        store.complete(engine=engine, claim=claim, data_dir=tmp_path, staging=None)
    assert store.get_job(engine=engine, job_id=job.id).status == JobStatus.cancelled
    # The sweeper leaves a cancelled job alone even after its lease lapses.
    assert store.sweep_expired_leases(engine=engine).requeued == []


def test_lease_expiry_on_the_last_attempt_makes_the_job_dead(
    engine: Engine, registry: TaskRegistry
) -> None:
    job = store.submit_job(engine=engine, kind="noop", max_attempts=1, registry=registry).job
    assert store.claim_next(engine=engine, worker_id="w", lease_s=0.1) is not None
    time.sleep(0.2)
    assert store.sweep_expired_leases(engine=engine).dead == [job.id]
    dead = store.get_job(engine=engine, job_id=job.id)
    assert dead.status == JobStatus.dead and "lost" in (dead.error or "")


def test_leases_of_gone_local_workers_end_at_once(engine: Engine, registry: TaskRegistry) -> None:
    gone = store.submit_job(engine=engine, kind="noop", registry=registry).job
    alive = store.submit_job(engine=engine, kind="noop", registry=registry).job
    other = store.submit_job(engine=engine, kind="noop", registry=registry).job
    for worker_id in ("h1:101:local:aa", "h1:202:local:bb", "h2:101:local:cc"):
        assert store.claim_next(engine=engine, worker_id=worker_id, lease_s=600) is not None
    ended = store.end_leases_of_gone_workers(engine=engine, host="h1", is_alive=lambda p: p == 202)
    assert ended == [gone.id]  # h2 is another host: its pids say nothing here
    assert store.sweep_expired_leases(engine=engine).requeued == [gone.id]
    assert store.get_job(engine=engine, job_id=alive.id).status == JobStatus.running
    assert store.get_job(engine=engine, job_id=other.id).status == JobStatus.running


def test_stale_queued_jobs_are_offered_again(engine: Engine, registry: TaskRegistry) -> None:
    job = store.submit_job(engine=engine, kind="noop", registry=registry).job
    assert store.requeue_stale(engine=engine, older_than_s=60) == []
    time.sleep(0.2)
    assert store.requeue_stale(engine=engine, older_than_s=0.1) == [job.id]
    assert store.requeue_stale(engine=engine, older_than_s=0.1) == []  # just re-sent
