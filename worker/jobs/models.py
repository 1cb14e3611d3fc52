"""The ``jobs`` table: every job is a row, and the row is the source of truth."""

from __future__ import annotations

from datetime import datetime
from enum import StrEnum
from typing import Any

from sqlalchemy import JSON, CheckConstraint, Float, Index, Integer, String, Text, text
from sqlalchemy.orm import Mapped, mapped_column

from mocap_db import Base, UTCDateTime


class JobStatus(StrEnum):
    """Where a job is in its life (see ``docs/jobs.md`` for the transitions)."""

    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    cancelled = "cancelled"
    dead = "dead"


TERMINAL = frozenset({JobStatus.succeeded, JobStatus.failed, JobStatus.cancelled, JobStatus.dead})
"""Statuses a job never leaves."""

_STATUS_VALUES = ", ".join(f"'{s.value}'" for s in JobStatus)


class JobRecord(Base):
    """One job. Times are UTC; ``attempts`` counts the claims (runs started) so far."""

    __tablename__ = "jobs"
    __table_args__ = (
        CheckConstraint(f"status IN ({_STATUS_VALUES})", name="ck_jobs_status"),
        CheckConstraint("progress >= 0 AND progress <= 1", name="ck_jobs_progress"),
        # An idempotency key is unique per owner key; jobs without an owner (the CLI, tests)
        # share one scope. Two partial indexes because NULLs are distinct in a unique index.
        Index(
            "uq_jobs_owner_idempotency",
            "owner_key_id",
            "idempotency_key",
            unique=True,
            sqlite_where=text("owner_key_id IS NOT NULL AND idempotency_key IS NOT NULL"),
            postgresql_where=text("owner_key_id IS NOT NULL AND idempotency_key IS NOT NULL"),
        ),
        Index(
            "uq_jobs_anonymous_idempotency",
            "idempotency_key",
            unique=True,
            sqlite_where=text("owner_key_id IS NULL AND idempotency_key IS NOT NULL"),
            postgresql_where=text("owner_key_id IS NULL AND idempotency_key IS NOT NULL"),
        ),
        Index("ix_jobs_claim", "status", "next_attempt_at"),
        Index("ix_jobs_lease", "status", "lease_expires_at"),
        Index("ix_jobs_created", "created_at", "id"),
        Index("ix_jobs_owner_created", "owner_key_id", "created_at"),
    )

    id: Mapped[str] = mapped_column(String(32), primary_key=True)
    kind: Mapped[str] = mapped_column(String(64), nullable=False, index=True)
    parameters: Mapped[dict[str, Any]] = mapped_column(JSON, nullable=False)
    idempotency_key: Mapped[str | None] = mapped_column(String(255), nullable=True)
    owner_key_id: Mapped[str | None] = mapped_column(String(32), nullable=True)
    status: Mapped[str] = mapped_column(String(16), nullable=False)
    attempts: Mapped[int] = mapped_column(Integer, nullable=False, default=0)
    max_attempts: Mapped[int] = mapped_column(Integer, nullable=False)
    next_attempt_at: Mapped[datetime] = mapped_column(UTCDateTime(), nullable=False)
    lease_expires_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    worker_id: Mapped[str | None] = mapped_column(String(200), nullable=True)
    progress: Mapped[float] = mapped_column(Float, nullable=False, default=0.0)
    progress_message: Mapped[str | None] = mapped_column(String(500), nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    result_files: Mapped[list[str] | None] = mapped_column(JSON, nullable=True)
    result_summary: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), nullable=False)
    updated_at: Mapped[datetime] = mapped_column(UTCDateTime(), nullable=False)
    enqueued_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime(), nullable=True)
