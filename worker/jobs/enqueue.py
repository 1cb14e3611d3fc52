"""Enqueuers: how a committed job reaches a worker.

The database is the source of truth; an enqueuer only tells workers that a job is there (or will
be due after ``delay_s``). Every store function that creates or re-queues a job calls its enqueuer
*after* its transaction has committed, so a worker never receives the id of a job it cannot see
yet. A message that is lost (the broker restarted, the process died between commit and send) is
sent again by the sweeper (:func:`worker.jobs.store.requeue_stale`); a message that arrives twice
is harmless, because claiming a job is a conditional update that only one worker wins.
"""

from __future__ import annotations

from typing import Protocol


class Enqueuer(Protocol):
    def enqueue(self, job_id: str, *, delay_s: float = 0.0) -> None:
        """Tell workers about a queued job (at least once; duplicates are fine)."""


class PollingEnqueuer:
    """For workers that poll the database (the embedded local worker): nothing to send."""

    def enqueue(self, job_id: str, *, delay_s: float = 0.0) -> None:
        return None
