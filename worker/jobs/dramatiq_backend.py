"""Scale-out: Dramatiq (Redis broker) carries job ids; the database still decides who runs what.

A message is one job id. The actor claims that job with a lease (:func:`claim_job`) and runs it
with the same :class:`JobRunner` as the local worker; a message for a job that is not queued
(already running elsewhere, finished, cancelled) is dropped, and one that arrives before the
job is due is sent again with the remaining delay. So Dramatiq's at-least-once delivery is
harmless, and Dramatiq's own retries, time limits and results are not used (no middleware):
backoff, attempts and time limits live in the job row and the runner.

Every ``mocap worker`` process also runs a sweeper thread: running jobs whose lease expired
are re-queued (or declared dead) and their ids sent again; queued, due jobs whose last message
went out more than ``requeue_after_s`` ago are sent again (covers a message lost between the
API's commit and its send, or a Redis restart: this Redis keeps nothing on disk).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from datetime import timedelta
from typing import Any

import dramatiq
from dramatiq.brokers.redis import RedisBroker
from sqlalchemy.engine import Engine

from mocap_common.settings import DEFAULT_BROKER_NAMESPACE, DEFAULT_JOBS_QUEUE
from mocap_db import make_engine, utcnow
from worker.jobs.enqueue import Enqueuer
from worker.jobs.local import WorkerSettings
from worker.jobs.models import JobStatus
from worker.jobs.registry import default_registry
from worker.jobs.runner import JobRunner, make_worker_id, run_claimed
from worker.jobs.store import (
    claim_job,
    get_job,
    requeue_stale,
    sweep_expired_leases,
)

log = logging.getLogger("worker.jobs")

ACTOR_NAME = "mocap_run_job"
_MAX_DELAY_MS = 7 * 24 * 3600 * 1000 - 1


def make_broker(broker_url: str, *, namespace: str = DEFAULT_BROKER_NAMESPACE) -> dramatiq.Broker:
    """A Dramatiq broker without middleware for ``redis://`` (or ``rediss://``, ``unix://``)."""
    if broker_url.startswith(("redis://", "rediss://", "unix://")):
        return RedisBroker(url=broker_url, namespace=namespace, middleware=[])  # type: ignore[no-untyped-call]
    raise ValueError(f"unsupported broker URL {broker_url.split(':', 1)[0]}://… (use redis://)")


def _declare(
    broker: dramatiq.Broker, queue_name: str, fn: Callable[[str], None]
) -> dramatiq.Actor[Any, Any]:
    return dramatiq.Actor(
        fn,
        broker=broker,
        actor_name=ACTOR_NAME,
        queue_name=queue_name,
        priority=0,
        options={},
    )


def _not_here(job_id: str) -> None:
    raise RuntimeError("job messages are processed by `mocap worker`, not by the API process")


class DramatiqEnqueuer:
    """Sends job ids to the broker (the API's enqueuer in scale-out mode)."""

    def __init__(
        self,
        broker_url: str | None = None,
        *,
        namespace: str = DEFAULT_BROKER_NAMESPACE,
        queue_name: str = DEFAULT_JOBS_QUEUE,
        actor: dramatiq.Actor[Any, Any] | None = None,
    ) -> None:
        if actor is None:
            if broker_url is None:
                raise ValueError("a broker URL or an actor is needed")
            actor = _declare(make_broker(broker_url, namespace=namespace), queue_name, _not_here)
        self.actor = actor

    def enqueue(self, job_id: str, *, delay_s: float = 0.0) -> None:
        delay = min(_MAX_DELAY_MS, int(delay_s * 1000)) if delay_s > 0 else None
        self.actor.send_with_options(args=(job_id,), delay=delay)

    def close(self) -> None:
        self.actor.broker.close()


def run_dramatiq_worker(
    settings: WorkerSettings,
    *,
    broker_url: str,
    namespace: str = DEFAULT_BROKER_NAMESPACE,
    queue_name: str = DEFAULT_JOBS_QUEUE,
    threads: int = 2,
    requeue_after_s: float = 60.0,
    stop: threading.Event | None = None,
    poll_ms: int = 100,
) -> None:
    """Consume job messages with ``threads`` worker threads and sweep, until ``stop`` is set."""
    stop = stop or threading.Event()
    registry = default_registry(settings.task_modules)
    engine = make_engine(settings.database_url)
    broker = make_broker(broker_url, namespace=namespace)
    holder: dict[str, DramatiqEnqueuer] = {}
    runner_box: dict[str, JobRunner] = {}

    def handle(job_id: str) -> None:
        worker_id = make_worker_id(f"dramatiq-{threading.current_thread().name}")
        claim = claim_job(
            engine=engine, job_id=job_id, worker_id=worker_id, lease_s=settings.lease_s
        )
        if claim is None:
            _resend_if_early(job_id)
            return
        run_claimed(runner_box["runner"], claim)

    def _resend_if_early(job_id: str) -> None:
        try:
            job = get_job(engine=engine, job_id=job_id)
        except Exception:
            return
        if job.status == JobStatus.queued and job.next_attempt_at is not None:
            wait = (job.next_attempt_at - utcnow()) / timedelta(seconds=1)
            if wait > 0:
                holder["enqueuer"].enqueue(job_id, delay_s=wait + 0.01)

    actor = _declare(broker, queue_name, handle)
    enqueuer = DramatiqEnqueuer(actor=actor)
    holder["enqueuer"] = enqueuer
    runner_box["runner"] = JobRunner(
        engine=engine,
        registry=registry,
        data_dir=settings.data_dir,
        index_dir=settings.index_dir,
        lease_s=settings.lease_s,
        heartbeat_s=settings.heartbeat_s,
        enqueuer=enqueuer,
    )
    worker = dramatiq.Worker(
        broker, queues={queue_name}, worker_threads=threads, worker_timeout=poll_ms
    )
    worker.start()
    log.info(
        "dramatiq worker: queue %s:%s, %d threads, kinds %s",
        namespace,
        queue_name,
        threads,
        ", ".join(registry.kinds()),
    )
    try:
        while not stop.is_set():
            try:
                sweep(engine=engine, enqueuer=enqueuer, requeue_after_s=requeue_after_s)
            except Exception:
                log.warning("sweep failed", exc_info=True)
            stop.wait(settings.sweep_interval_s)
    finally:
        worker.stop(timeout=int(settings.lease_s * 1000))
        broker.close()
        engine.dispose()


def sweep(
    *, engine: Engine, enqueuer: Enqueuer, requeue_after_s: float
) -> tuple[list[str], list[str]]:
    """One sweep: re-queue expired leases and re-send stale messages; returns (sent, dead)."""
    report = sweep_expired_leases(engine=engine)
    stale = requeue_stale(engine=engine, older_than_s=requeue_after_s)
    sent = [*report.requeued, *stale]
    for job_id in sent:
        enqueuer.enqueue(job_id)
    if sent or report.dead:
        log.info("sweep: sent %s, dead %s", sent, report.dead)
    return sent, report.dead
