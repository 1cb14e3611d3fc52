"""The jobs machinery's errors: plain Python, no HTTP; a ``kind`` is the class name less ``Error``.

The first group is what a caller of the store can get back (the server maps each class to a
status). The second group travels inside a worker only: a running task is stopped with them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from mocap_common.errors import DomainError


class JobError(DomainError):
    """Base class of every error the jobs machinery raises on purpose."""


class JobNotFoundError(JobError):
    """No job with this id (or not one the caller's key owns)."""

    def __init__(self, job_id: str) -> None:
        self.job_id = job_id
        super().__init__(f"no job {job_id!r}")


class UnknownJobKindError(JobError):
    """A job kind no task is registered for."""

    def __init__(self, job_kind: str, known: Sequence[str]) -> None:
        self.job_kind = job_kind
        self.known = list(known)
        super().__init__(f"unknown job kind {job_kind!r} (known: {', '.join(self.known)})")


class InvalidJobParametersError(JobError):
    """Parameters that the kind's parameters model rejects.

    ``errors`` are pydantic's error dicts (``loc``, ``msg``, ``type``); ``index`` is the position
    of the offending specification in a batch, ``None`` for a single submission.
    """

    def __init__(
        self,
        job_kind: str,
        reason: str,
        *,
        errors: Sequence[dict[str, Any]] = (),
        index: int | None = None,
    ) -> None:
        self.job_kind = job_kind
        self.reason = reason
        self.errors = list(errors)
        self.index = index
        where = f"batch item {index}: " if index is not None else ""
        super().__init__(f"{where}invalid parameters for {job_kind!r}: {reason}")


class IdempotencyConflictError(JobError):
    """An idempotency key already used, by the same owner, for another kind or other parameters."""

    def __init__(self, idempotency_key: str, existing_job_id: str) -> None:
        self.idempotency_key = idempotency_key
        self.existing_job_id = existing_job_id
        super().__init__(
            f"idempotency key {idempotency_key!r} was used for job {existing_job_id} "
            "with a different kind or parameters"
        )


class JobNotFinishedError(JobError):
    """A result asked for while the job is still queued or running."""

    def __init__(self, job_id: str, status: str) -> None:
        self.job_id = job_id
        self.status = status
        super().__init__(f"job {job_id} is {status}; its result is not ready")


class JobResultUnavailableError(JobError):
    """A result asked for of a job that ended without one (failed, dead or cancelled)."""

    def __init__(self, job_id: str, status: str) -> None:
        self.job_id = job_id
        self.status = status
        super().__init__(f"job {job_id} ended {status}; it has no result")


class JobNotCancellableError(JobError):
    """Cancelling a job that has already finished (succeeded, failed or dead)."""

    def __init__(self, job_id: str, status: str) -> None:
        self.job_id = job_id
        self.status = status
        super().__init__(f"job {job_id} has already ended ({status}); it cannot be cancelled")


class BatchTooLargeError(JobError):
    """A batch with more specifications than allowed (or none)."""

    def __init__(self, size: int, limit: int) -> None:
        self.size = size
        self.limit = limit
        super().__init__(f"a batch holds 1 to {limit} job specifications, not {size}")


class InvalidCursorError(JobError):
    """A paging cursor that this store did not hand out."""

    def __init__(self, cursor: str) -> None:
        self.cursor = cursor
        super().__init__("invalid paging cursor")


# ------------------------------------------------------------------ inside a worker only


class LeaseLostError(JobError):
    """The worker no longer owns the job (its lease expired and it was handed out again)."""


class JobCancelledError(JobError):
    """The job was cancelled while it ran: raised inside the task to stop it."""


class TaskTimeLimitError(JobError):
    """The task ran longer than its kind's time limit (a retryable failure)."""


class PermanentTaskError(JobError):
    """Raised by a task for a failure that retrying cannot fix: the job fails at once."""
