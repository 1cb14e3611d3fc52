"""The job store: every change of a job is one short transaction on its row.

Callers pass the engine (``make_engine``); every function is keyword-only. Creating functions
take an optional :class:`~worker.jobs.enqueue.Enqueuer` and call it after their commit.

Fencing: a worker's writes (heartbeat, progress, completion, failure) name the claim they belong
to, ``(worker_id, attempt)``; they apply only while the row is still ``running`` under that claim.
A worker whose lease expired and whose job was handed out again gets :class:`LeaseLostError`;
one whose job was cancelled gets :class:`JobCancelledError`. Rows are locked for update
(``SELECT … FOR UPDATE [SKIP LOCKED]`` on PostgreSQL; SQLite's ``BEGIN IMMEDIATE`` takes the
database's write lock), so two workers never claim the same job.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
import os
import socket
import uuid
from collections.abc import Callable, Collection, Sequence
from datetime import datetime, timedelta
from enum import StrEnum
from pathlib import Path
from typing import Any

from sqlalchemy import and_, or_, select
from sqlalchemy.engine import Engine
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from mocap_db import read_only, utcnow
from worker.jobs import results
from worker.jobs.enqueue import Enqueuer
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
)
from worker.jobs.models import JobRecord, JobStatus
from worker.jobs.registry import TaskRegistry, TaskSpec, default_registry
from worker.jobs.views import (
    Claim,
    JobFilter,
    JobInfo,
    JobPage,
    JobSpec,
    Paging,
    Submission,
    SweepReport,
)

MAX_BATCH = 1000
MAX_PAGE = 1000
MAX_IDEMPOTENCY_KEY = 255
MAX_ERROR_CHARS = 4000
_INSERT_TRIES = 3


class LeaseState(StrEnum):
    """What a heartbeat found: the lease is still ours, the job was cancelled, or it is gone."""

    held = "held"
    cancelled = "cancelled"
    lost = "lost"


def new_job_id() -> str:
    return uuid.uuid4().hex


def _is_job_id(job_id: str) -> bool:
    return len(job_id) == 32 and all(c in "0123456789abcdef" for c in job_id)


def _truncate(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"


# ------------------------------------------------------------------------------ submission


def _check_key(key: str | None, index: int | None, kind: str) -> None:
    if key is not None and not (1 <= len(key) <= MAX_IDEMPOTENCY_KEY):
        raise InvalidJobParametersError(
            kind, f"an idempotency key is 1 to {MAX_IDEMPOTENCY_KEY} characters", index=index
        )


def _find_by_key(session: Session, owner_key_id: str | None, key: str) -> JobRecord | None:
    owner = (
        JobRecord.owner_key_id.is_(None)
        if owner_key_id is None
        else JobRecord.owner_key_id == owner_key_id
    )
    return session.scalars(
        select(JobRecord).where(owner, JobRecord.idempotency_key == key)
    ).one_or_none()


def _insert(
    engine: Engine,
    items: Sequence[tuple[TaskSpec, dict[str, Any], str | None]],
    owner_key_id: str | None,
    max_attempts: int | None,
) -> list[Submission]:
    for try_no in range(_INSERT_TRIES):
        try:
            out: list[Submission] = []
            with Session(engine, expire_on_commit=False) as session, session.begin():
                now = utcnow()
                for spec, params, key in items:
                    existing = _find_by_key(session, owner_key_id, key) if key else None
                    if existing is not None:
                        if existing.kind != spec.kind or existing.parameters != params:
                            raise IdempotencyConflictError(key or "", existing.id)
                        out.append(Submission(JobInfo.from_record(existing), created=False))
                        continue
                    row = JobRecord(
                        id=new_job_id(),
                        kind=spec.kind,
                        parameters=params,
                        idempotency_key=key,
                        owner_key_id=owner_key_id,
                        status=JobStatus.queued.value,
                        attempts=0,
                        max_attempts=max_attempts or spec.max_attempts,
                        next_attempt_at=now,
                        progress=0.0,
                        created_at=now,
                        updated_at=now,
                        enqueued_at=now,
                    )
                    session.add(row)
                    session.flush()
                    out.append(Submission(JobInfo.from_record(row), created=True))
            return out
        except IntegrityError:
            # A concurrent submission with the same idempotency key won the race: on the next
            # try the lookup finds its row.
            if try_no == _INSERT_TRIES - 1:
                raise
    raise AssertionError("unreachable")


def _dispatch(enqueuer: Enqueuer | None, submissions: Sequence[Submission]) -> None:
    if enqueuer is None:
        return
    for sub in submissions:
        if sub.created:
            enqueuer.enqueue(sub.job.id)


def submit_job(
    *,
    engine: Engine,
    kind: str,
    parameters: dict[str, Any] | None = None,
    idempotency_key: str | None = None,
    owner_key_id: str | None = None,
    registry: TaskRegistry | None = None,
    enqueuer: Enqueuer | None = None,
    max_attempts: int | None = None,
) -> Submission:
    """Create a queued job, or return the one created earlier with the same idempotency key.

    Raises
    ------
    UnknownJobKindError, InvalidJobParametersError
        Before anything is written.
    IdempotencyConflictError
        The key was used (by the same owner) for another kind or other parameters.
    """
    spec = (registry or default_registry()).get(kind)
    params = spec.validate(parameters)
    _check_key(idempotency_key, None, kind)
    if max_attempts is not None and max_attempts < 1:
        raise InvalidJobParametersError(kind, "max_attempts must be at least 1")
    [submission] = _insert(engine, [(spec, params, idempotency_key)], owner_key_id, max_attempts)
    _dispatch(enqueuer, [submission])
    return submission


def submit_batch(
    *,
    engine: Engine,
    specs: Sequence[JobSpec],
    owner_key_id: str | None = None,
    registry: TaskRegistry | None = None,
    enqueuer: Enqueuer | None = None,
    max_batch: int = MAX_BATCH,
) -> list[Submission]:
    """One job per specification, all in one transaction: every one is valid or none is created.

    Raises the errors of :func:`submit_job` (``InvalidJobParametersError.index`` names the item)
    and :class:`BatchTooLargeError`.
    """
    if not 1 <= len(specs) <= max_batch:
        raise BatchTooLargeError(len(specs), max_batch)
    reg = registry or default_registry()
    items: list[tuple[TaskSpec, dict[str, Any], str | None]] = []
    for index, item in enumerate(specs):
        spec = reg.get(item.kind)
        items.append((spec, spec.validate(item.parameters, index=index), item.idempotency_key))
        _check_key(item.idempotency_key, index, item.kind)
    submissions = _insert(engine, items, owner_key_id, None)
    _dispatch(enqueuer, submissions)
    return submissions


# ------------------------------------------------------------------------------- reading


def _owned(row: JobRecord | None, job_id: str, owner_key_id: str | None) -> JobRecord:
    if row is None or (owner_key_id is not None and row.owner_key_id != owner_key_id):
        raise JobNotFoundError(job_id)
    return row


def get_job(*, engine: Engine, job_id: str, owner_key_id: str | None = None) -> JobInfo:
    """One job. With ``owner_key_id``, another key's job is reported as not found."""
    if not _is_job_id(job_id):
        raise JobNotFoundError(job_id)
    with Session(read_only(engine)) as session, session.begin():
        return JobInfo.from_record(_owned(session.get(JobRecord, job_id), job_id, owner_key_id))


def _encode_cursor(row: JobInfo) -> str:
    raw = json.dumps([row.created_at.isoformat(), row.id]).encode()
    return base64.urlsafe_b64encode(raw).decode().rstrip("=")


def _decode_cursor(cursor: str) -> tuple[datetime, str]:
    try:
        raw = base64.urlsafe_b64decode(cursor + "=" * (-len(cursor) % 4))
        created, job_id = json.loads(raw)
        when = datetime.fromisoformat(created)
        if when.tzinfo is None or not isinstance(job_id, str) or not _is_job_id(job_id):
            raise ValueError("bad cursor")
        return when, job_id
    except (ValueError, TypeError, binascii.Error, UnicodeDecodeError):
        raise InvalidCursorError(cursor) from None


def list_jobs(
    *, engine: Engine, filters: JobFilter | None = None, paging: Paging | None = None
) -> JobPage:
    """Jobs newest first, filtered, one page (keyset paging: stable under inserts)."""
    filters = filters or JobFilter()
    paging = paging or Paging()
    limit = max(1, min(paging.limit, MAX_PAGE))
    query = select(JobRecord)
    if filters.statuses:
        query = query.where(JobRecord.status.in_([JobStatus(s).value for s in filters.statuses]))
    if filters.kinds:
        query = query.where(JobRecord.kind.in_(list(filters.kinds)))
    if filters.owner_key_id is not None:
        query = query.where(JobRecord.owner_key_id == filters.owner_key_id)
    if filters.created_after is not None:
        query = query.where(JobRecord.created_at >= filters.created_after)
    if filters.created_before is not None:
        query = query.where(JobRecord.created_at < filters.created_before)
    if paging.cursor:
        at, last_id = _decode_cursor(paging.cursor)
        query = query.where(
            or_(
                JobRecord.created_at < at,
                and_(JobRecord.created_at == at, JobRecord.id < last_id),
            )
        )
    query = query.order_by(JobRecord.created_at.desc(), JobRecord.id.desc()).limit(limit + 1)
    with Session(read_only(engine)) as session, session.begin():
        rows = [JobInfo.from_record(r) for r in session.scalars(query)]
    more = len(rows) > limit
    items = rows[:limit]
    return JobPage(items=items, next_cursor=_encode_cursor(items[-1]) if more else None)


def result_files(
    *, engine: Engine, data_dir: Path, job_id: str, owner_key_id: str | None = None
) -> list[Path]:
    """The absolute paths of a succeeded job's result files (under ``data_dir/results/<id>``).

    Raises :class:`JobNotFinishedError` (queued, running) or :class:`JobResultUnavailableError`
    (failed, dead, cancelled).
    """
    job = get_job(engine=engine, job_id=job_id, owner_key_id=owner_key_id)
    if job.status in (JobStatus.queued, JobStatus.running):
        raise JobNotFinishedError(job_id, job.status.value)
    if job.status != JobStatus.succeeded:
        raise JobResultUnavailableError(job_id, job.status.value)
    folder = results.result_dir(data_dir, job_id)
    return [folder / name for name in job.result_files]


# ------------------------------------------------------------------------------ cancelling


def cancel_job(*, engine: Engine, job_id: str, owner_key_id: str | None = None) -> JobInfo:
    """Cancel a queued or running job (a running task stops at its next heartbeat or check).

    Cancelling a cancelled job returns it unchanged; a finished one raises
    :class:`JobNotCancellableError`.
    """
    if not _is_job_id(job_id):
        raise JobNotFoundError(job_id)
    with Session(engine, expire_on_commit=False) as session, session.begin():
        row = _owned(session.get(JobRecord, job_id, with_for_update=True), job_id, owner_key_id)
        if row.status in (JobStatus.queued, JobStatus.running):
            now = utcnow()
            row.status = JobStatus.cancelled.value
            row.finished_at = now
            row.updated_at = now
        elif row.status != JobStatus.cancelled:
            raise JobNotCancellableError(job_id, row.status)
        return JobInfo.from_record(row)


# -------------------------------------------------------------------------------- workers


def _start(row: JobRecord, worker_id: str, lease_s: float, now: datetime) -> Claim:
    row.status = JobStatus.running.value
    row.attempts += 1
    row.worker_id = worker_id
    row.lease_expires_at = now + timedelta(seconds=lease_s)
    row.started_at = now
    row.updated_at = now
    row.progress = 0.0
    row.progress_message = None
    return Claim(
        job_id=row.id,
        kind=row.kind,
        parameters=dict(row.parameters),
        attempt=row.attempts,
        max_attempts=row.max_attempts,
        worker_id=worker_id,
        lease_expires_at=row.lease_expires_at,
    )


def claim_next(
    *,
    engine: Engine,
    worker_id: str,
    lease_s: float,
    kinds: Collection[str] | None = None,
) -> Claim | None:
    """Take the oldest due queued job (of ``kinds``, if given) and lease it to ``worker_id``."""
    now = utcnow()
    query = select(JobRecord).where(
        JobRecord.status == JobStatus.queued.value, JobRecord.next_attempt_at <= now
    )
    if kinds is not None:
        query = query.where(JobRecord.kind.in_(list(kinds)))
    query = (
        query.order_by(JobRecord.next_attempt_at, JobRecord.created_at, JobRecord.id)
        .limit(1)
        .with_for_update(skip_locked=True)
    )
    with Session(engine) as session, session.begin():
        row = session.scalars(query).first()
        return None if row is None else _start(row, worker_id, lease_s, now)


def claim_job(*, engine: Engine, job_id: str, worker_id: str, lease_s: float) -> Claim | None:
    """Lease one given job (a broker message names it) if it is queued and due, else ``None``."""
    if not _is_job_id(job_id):
        return None
    now = utcnow()
    with Session(engine) as session, session.begin():
        row = session.get(JobRecord, job_id, with_for_update=True)
        if row is None or row.status != JobStatus.queued or row.next_attempt_at > now:
            return None
        return _start(row, worker_id, lease_s, now)


def _fenced(session: Session, claim: Claim) -> tuple[JobRecord | None, LeaseState]:
    row = session.get(JobRecord, claim.job_id, with_for_update=True)
    if row is None:
        return None, LeaseState.lost
    if (
        row.status == JobStatus.running
        and row.worker_id == claim.worker_id
        and row.attempts == claim.attempt
    ):
        return row, LeaseState.held
    if row.status == JobStatus.cancelled and row.attempts == claim.attempt:
        return row, LeaseState.cancelled
    return row, LeaseState.lost


def heartbeat(*, engine: Engine, claim: Claim, lease_s: float) -> LeaseState:
    """Extend the lease by ``lease_s`` from now, if it is still this claim's."""
    with Session(engine) as session, session.begin():
        row, state = _fenced(session, claim)
        if row is not None and state is LeaseState.held:
            now = utcnow()
            row.lease_expires_at = now + timedelta(seconds=lease_s)
            row.updated_at = now
        return state


def report_progress(
    *, engine: Engine, claim: Claim, fraction: float, message: str | None, lease_s: float
) -> LeaseState:
    """Record progress (``0 ≤ fraction ≤ 1``, clamped) and extend the lease, like a heartbeat."""
    if math.isnan(fraction):
        raise ValueError("progress must be a number between 0 and 1")
    with Session(engine) as session, session.begin():
        row, state = _fenced(session, claim)
        if row is not None and state is LeaseState.held:
            now = utcnow()
            row.progress = min(1.0, max(0.0, float(fraction)))
            row.progress_message = _truncate(message, 500) if message is not None else None
            row.lease_expires_at = now + timedelta(seconds=lease_s)
            row.updated_at = now
        return state


def _raise_for(state: LeaseState, claim: Claim) -> None:
    if state is LeaseState.cancelled:
        raise JobCancelledError(f"job {claim.job_id} was cancelled")
    if state is LeaseState.lost:
        raise LeaseLostError(
            f"job {claim.job_id}: attempt {claim.attempt} by {claim.worker_id} no longer holds it"
        )


def complete(
    *,
    engine: Engine,
    claim: Claim,
    data_dir: Path,
    staging: Path | None,
    summary: dict[str, Any] | None = None,
) -> JobInfo:
    """Publish the staged result under the job's id (once) and mark the job succeeded.

    Raises :class:`JobCancelledError` or :class:`LeaseLostError` (nothing is published then).
    """
    with Session(engine, expire_on_commit=False) as session, session.begin():
        row, state = _fenced(session, claim)
        _raise_for(state, claim)
        assert row is not None
        final = results.result_dir(data_dir, claim.job_id)
        if staging is not None and staging.exists():
            files = results.publish(staging, final)
        else:
            files = results.list_files(final)
        now = utcnow()
        row.status = JobStatus.succeeded.value
        row.result_files = files
        row.result_summary = summary
        row.progress = 1.0
        row.error = None
        row.lease_expires_at = None
        row.finished_at = now
        row.updated_at = now
        return JobInfo.from_record(row)


def fail(
    *,
    engine: Engine,
    claim: Claim,
    error: str,
    retryable: bool = True,
    backoff_s: float = 0.0,
) -> JobInfo:
    """Record a failed attempt: re-queued after ``backoff_s``, or ``dead`` when attempts are
    used up, or ``failed`` at once when not ``retryable``.

    A cancelled job is returned unchanged; a lost lease raises :class:`LeaseLostError`.
    """
    with Session(engine, expire_on_commit=False) as session, session.begin():
        row, state = _fenced(session, claim)
        if state is LeaseState.lost:
            _raise_for(state, claim)
        assert row is not None
        if state is LeaseState.cancelled:
            return JobInfo.from_record(row)
        now = utcnow()
        row.error = _truncate(f"attempt {claim.attempt}: {error}", MAX_ERROR_CHARS)
        row.lease_expires_at = None
        row.updated_at = now
        if not retryable:
            row.status = JobStatus.failed.value
            row.finished_at = now
        elif row.attempts >= row.max_attempts:
            row.status = JobStatus.dead.value
            row.finished_at = now
        else:
            row.status = JobStatus.queued.value
            row.next_attempt_at = now + timedelta(seconds=max(0.0, backoff_s))
            row.enqueued_at = row.next_attempt_at
        return JobInfo.from_record(row)


def sweep_expired_leases(*, engine: Engine, limit: int = 500) -> SweepReport:
    """Running jobs whose lease expired (their worker died or hung): re-queue them at once, or
    declare them dead when their attempts are used up. Call :meth:`Enqueuer.enqueue` for the
    re-queued ids afterwards (broker mode)."""
    now = utcnow()
    query = (
        select(JobRecord)
        .where(JobRecord.status == JobStatus.running.value, JobRecord.lease_expires_at < now)
        .order_by(JobRecord.lease_expires_at)
        .limit(limit)
        .with_for_update(skip_locked=True)
    )
    report = SweepReport()
    with Session(engine) as session, session.begin():
        for row in session.scalars(query):
            row.error = _truncate(
                f"attempt {row.attempts}: worker {row.worker_id} lost "
                f"(lease expired at {row.lease_expires_at:%Y-%m-%dT%H:%M:%S}Z)"
                if row.lease_expires_at
                else f"attempt {row.attempts}: worker lost",
                MAX_ERROR_CHARS,
            )
            row.lease_expires_at = None
            row.updated_at = now
            if row.attempts >= row.max_attempts:
                row.status = JobStatus.dead.value
                row.finished_at = now
                report.dead.append(row.id)
            else:
                row.status = JobStatus.queued.value
                row.next_attempt_at = now
                row.enqueued_at = now
                report.requeued.append(row.id)
    return report


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's process: alive
    return True


def end_leases_of_gone_workers(
    *, engine: Engine, host: str | None = None, is_alive: Callable[[int], bool] = _pid_alive
) -> list[str]:
    """Running jobs claimed on this host by a process that no longer exists: end their leases
    now, so that the next sweep re-queues them without waiting for the lease to lapse.

    A worker id reads ``host:pid:role:random`` (:func:`worker.jobs.runner.make_worker_id`). Only
    ids of this host are judged; a pid that was reused counts as alive (the lease then decides).
    """
    host = host if host is not None else socket.gethostname()[:100]
    now = utcnow()
    ended: list[str] = []
    query = (
        select(JobRecord)
        .where(JobRecord.status == JobStatus.running.value, JobRecord.worker_id.like(f"{host}:%"))
        .with_for_update(skip_locked=True)
    )
    with Session(engine) as session, session.begin():
        for row in session.scalars(query):
            parts = (row.worker_id or "").rsplit(":", 3)
            ours = len(parts) == 4 and parts[0] == host and parts[1].isdigit()
            if ours and not is_alive(int(parts[1])):
                row.lease_expires_at = now - timedelta(microseconds=1)
                ended.append(row.id)
    return ended


def requeue_stale(*, engine: Engine, older_than_s: float, limit: int = 500) -> list[str]:
    """Queued, due jobs whose last message went out more than ``older_than_s`` ago (it may have
    been lost): marks them sent now and returns their ids, for the caller to enqueue again."""
    now = utcnow()
    cutoff = now - timedelta(seconds=older_than_s)
    query = (
        select(JobRecord)
        .where(
            JobRecord.status == JobStatus.queued.value,
            JobRecord.next_attempt_at <= now,
            or_(JobRecord.enqueued_at.is_(None), JobRecord.enqueued_at < cutoff),
        )
        .order_by(JobRecord.next_attempt_at)
        .limit(limit)
        .with_for_update(skip_locked=True)
    )
    with Session(engine) as session, session.begin():
        rows = list(session.scalars(query))
        for row in rows:
            row.enqueued_at = now
        return [row.id for row in rows]
