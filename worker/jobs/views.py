"""What the store hands out: detached, JSON-able snapshots (pydantic), never live ORM rows."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from worker.jobs.models import JobRecord, JobStatus


class JobInfo(BaseModel):
    """One job as a client sees it (the server can use it as a response model)."""

    model_config = ConfigDict(frozen=True)

    id: str
    kind: str
    status: JobStatus
    parameters: dict[str, Any]
    idempotency_key: str | None = None
    owner_key_id: str | None = None
    attempts: int = Field(description="Runs started so far (1 on the first run)")
    max_attempts: int
    progress: float = Field(ge=0.0, le=1.0)
    progress_message: str | None = None
    error: str | None = Field(None, description="The last attempt's error")
    result_files: list[str] = Field(default_factory=list, description="Paths in the result")
    result_summary: dict[str, Any] | None = None
    worker_id: str | None = None
    lease_expires_at: datetime | None = None
    next_attempt_at: datetime | None = Field(None, description="Earliest start of the next run")
    created_at: datetime
    updated_at: datetime
    started_at: datetime | None = Field(None, description="Start of the latest attempt")
    finished_at: datetime | None = None

    @classmethod
    def from_record(cls, row: JobRecord) -> JobInfo:
        return cls(
            id=row.id,
            kind=row.kind,
            status=JobStatus(row.status),
            parameters=dict(row.parameters),
            idempotency_key=row.idempotency_key,
            owner_key_id=row.owner_key_id,
            attempts=row.attempts,
            max_attempts=row.max_attempts,
            progress=row.progress,
            progress_message=row.progress_message,
            error=row.error,
            result_files=list(row.result_files or []),
            result_summary=row.result_summary,
            worker_id=row.worker_id,
            lease_expires_at=row.lease_expires_at,
            next_attempt_at=row.next_attempt_at if row.status == JobStatus.queued else None,
            created_at=row.created_at,
            updated_at=row.updated_at,
            started_at=row.started_at,
            finished_at=row.finished_at,
        )


@dataclass(frozen=True)
class Submission:
    """The outcome of one submission: the job, and whether this call created it."""

    job: JobInfo
    created: bool


@dataclass(frozen=True)
class JobSpec:
    """One specification of a batch."""

    kind: str
    parameters: dict[str, Any] = field(default_factory=dict)
    idempotency_key: str | None = None


@dataclass(frozen=True)
class JobFilter:
    """``list_jobs`` filters; every field set must match (statuses and kinds: any of)."""

    statuses: Sequence[JobStatus | str] = ()
    kinds: Sequence[str] = ()
    owner_key_id: str | None = None
    created_after: datetime | None = None
    created_before: datetime | None = None


@dataclass(frozen=True)
class Paging:
    """Newest first, ``limit`` per page; ``cursor`` is the previous page's ``next_cursor``."""

    limit: int = 50
    cursor: str | None = None


@dataclass(frozen=True)
class JobPage:
    items: list[JobInfo]
    next_cursor: str | None


@dataclass(frozen=True)
class Claim:
    """A job handed to one worker for one attempt; ``(worker_id, attempt)`` fences its writes."""

    job_id: str
    kind: str
    parameters: dict[str, Any]
    attempt: int
    max_attempts: int
    worker_id: str
    lease_expires_at: datetime


@dataclass(frozen=True)
class SweepReport:
    """What a sweep did: jobs put back in the queue, and jobs declared dead."""

    requeued: list[str] = field(default_factory=list)
    dead: list[str] = field(default_factory=list)
