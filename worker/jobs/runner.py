"""Running one claimed job: the same code for the local worker and for Dramatiq.

While the task runs, a supervisor thread renews the lease every ``heartbeat_s`` and watches the
kind's time limit. When the job is cancelled, its lease is lost or the time limit passes, the
task is stopped: at its next ``ctx.progress()`` / ``ctx.check()`` call, and, for interruptible
kinds, at once by an exception raised asynchronously in its thread (the mechanism Dramatiq's
own time limit uses; it takes effect at the next Python bytecode, not inside a long C call).
"""

from __future__ import annotations

import ctypes
import logging
import os
import shutil
import socket
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pydantic import ValidationError
from sqlalchemy.engine import Engine

from worker.jobs import results
from worker.jobs.context import TaskContext
from worker.jobs.enqueue import Enqueuer
from worker.jobs.errors import (
    JobCancelledError,
    LeaseLostError,
    PermanentTaskError,
    TaskTimeLimitError,
    UnknownJobKindError,
)
from worker.jobs.models import JobStatus
from worker.jobs.registry import TaskRegistry
from worker.jobs.store import LeaseState, complete, fail, heartbeat
from worker.jobs.views import Claim, JobInfo

log = logging.getLogger("worker.jobs")


def make_worker_id(role: str) -> str:
    """``host:pid:role:random``: unique per worker thread, readable in the jobs table."""
    return f"{socket.gethostname()[:100]}:{os.getpid()}:{role}:{uuid.uuid4().hex[:8]}"


def _async_raise(thread_id: int, exc: type[BaseException] | None) -> None:
    obj = ctypes.py_object(exc) if exc is not None else None
    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread_id), obj)


class Supervisor(threading.Thread):
    """Heartbeats and the time limit of one running attempt (a daemon thread)."""

    def __init__(
        self,
        *,
        engine: Engine,
        claim: Claim,
        lease_s: float,
        heartbeat_s: float,
        time_limit_s: float,
        interruptible: bool,
    ) -> None:
        super().__init__(name=f"heartbeat-{claim.job_id[:8]}", daemon=True)
        self.engine = engine
        self.claim = claim
        self.lease_s = lease_s
        self.heartbeat_s = heartbeat_s
        self.deadline = time.monotonic() + time_limit_s
        self.interruptible = interruptible
        self.state = LeaseState.held
        self.timed_out = False
        self._target = threading.get_ident()
        self._armed = False
        self._raised: set[type[BaseException]] = set()
        self._lock = threading.Lock()
        self._stop_event = threading.Event()

    @contextmanager
    def armed(self) -> Iterator[None]:
        """While inside, the task's thread may be interrupted."""
        with self._lock:
            self._armed = True
        try:
            yield
        finally:
            with self._lock:
                self._armed = False
                _async_raise(self._target, None)  # drop an exception not yet delivered

    def _interrupt(self, exc: type[BaseException]) -> None:
        with self._lock:
            if self.interruptible and self._armed and exc not in self._raised:
                self._raised.add(exc)
                _async_raise(self._target, exc)

    def run(self) -> None:
        next_beat = time.monotonic() + self.heartbeat_s
        while not self._stop_event.is_set():
            now = time.monotonic()
            if now >= self.deadline and not self.timed_out:
                self.timed_out = True
                self._interrupt(TaskTimeLimitError)
            if now >= next_beat:
                next_beat = now + self.heartbeat_s
                try:
                    state = heartbeat(engine=self.engine, claim=self.claim, lease_s=self.lease_s)
                except Exception:  # the database is unreachable: the lease may lapse
                    log.warning("heartbeat of job %s failed", self.claim.job_id, exc_info=True)
                    state = LeaseState.held
                if state is not LeaseState.held:
                    self.state = state
                    self._interrupt(
                        JobCancelledError if state is LeaseState.cancelled else LeaseLostError
                    )
            wait = min(next_beat, self.deadline if not self.timed_out else next_beat) - now
            self._stop_event.wait(max(0.01, wait))

    def stop(self) -> None:
        self._stop_event.set()
        if self.is_alive() and threading.current_thread() is not self:
            self.join(timeout=5)


class JobRunner:
    """Runs claimed jobs with the tasks of ``registry``.

    Parameters
    ----------
    engine : Engine
    registry : TaskRegistry
    data_dir, index_dir : Path
    lease_s : float
        Lease length; renewed every ``heartbeat_s`` (default a third of it).
    enqueuer : Enqueuer, optional
        Told about a retry after its backoff (broker mode); local workers poll instead.
    """

    def __init__(
        self,
        *,
        engine: Engine,
        registry: TaskRegistry,
        data_dir: Path,
        index_dir: Path,
        lease_s: float = 30.0,
        heartbeat_s: float | None = None,
        enqueuer: Enqueuer | None = None,
    ) -> None:
        self.engine = engine
        self.registry = registry
        self.data_dir = Path(data_dir)
        self.index_dir = Path(index_dir)
        self.lease_s = lease_s
        self.heartbeat_s = heartbeat_s or lease_s / 3
        self.enqueuer = enqueuer

    def _fail(
        self, claim: Claim, error: str, *, retryable: bool, backoff_s: float
    ) -> JobInfo | None:
        try:
            info = fail(
                engine=self.engine,
                claim=claim,
                error=error,
                retryable=retryable,
                backoff_s=backoff_s,
            )
        except LeaseLostError:
            log.info("job %s: lease lost before its failure was recorded", claim.job_id)
            return None
        if info.status == JobStatus.queued:
            if self.enqueuer is not None:
                self.enqueuer.enqueue(claim.job_id, delay_s=backoff_s)
        else:
            results.discard_staging(self.data_dir, claim.job_id)
        log.info(
            "job %s attempt %d failed (%s): %s", claim.job_id, claim.attempt, info.status, error
        )
        return info

    def run(self, claim: Claim) -> JobInfo | None:
        """Run one attempt and record its outcome; ``None`` when the job was lost or cancelled."""
        try:
            spec = self.registry.get(claim.kind)
        except UnknownJobKindError as exc:
            return self._fail(claim, str(exc), retryable=False, backoff_s=0)
        try:
            params = spec.parameters.model_validate(claim.parameters)
        except ValidationError as exc:
            return self._fail(claim, f"invalid parameters: {exc}", retryable=False, backoff_s=0)
        staging = results.fresh_staging_dir(self.data_dir, claim.job_id, claim.attempt)
        supervisor = Supervisor(
            engine=self.engine,
            claim=claim,
            lease_s=self.lease_s,
            heartbeat_s=self.heartbeat_s,
            time_limit_s=spec.time_limit_s,
            interruptible=spec.interruptible,
        )
        ctx = TaskContext(
            job_id=claim.job_id,
            attempt=claim.attempt,
            kind=claim.kind,
            output_dir=staging,
            data_dir=self.data_dir,
            index_dir=self.index_dir,
            time_limit_s=spec.time_limit_s,
            _engine=self.engine,
            _claim=claim,
            _lease_s=self.lease_s,
            _supervisor=supervisor,
        )
        log.info("job %s (%s) attempt %d started", claim.job_id, claim.kind, claim.attempt)
        error: str | None = None
        retryable = True
        summary = None
        supervisor.start()
        try:
            try:
                with supervisor.armed():
                    summary = spec.func(ctx, params)
            finally:
                supervisor.stop()
        except JobCancelledError:
            log.info("job %s cancelled while running", claim.job_id)
            results.discard_staging(self.data_dir, claim.job_id)
            return None
        except LeaseLostError:
            log.warning("job %s: lease lost during attempt %d", claim.job_id, claim.attempt)
            shutil.rmtree(staging, ignore_errors=True)
            return None
        except TaskTimeLimitError:
            error = f"TaskTimeLimit: time limit of {spec.time_limit_s:g} s exceeded"
        except PermanentTaskError as exc:
            error, retryable = f"{exc.kind}: {exc}", False
        except Exception as exc:
            kind = getattr(exc, "kind", None)
            name = kind if isinstance(kind, str) else type(exc).__name__
            error = f"{name}: {exc}"
            log.warning("job %s attempt %d raised", claim.job_id, claim.attempt, exc_info=True)
        if error is not None:
            shutil.rmtree(staging, ignore_errors=True)
            return self._fail(
                claim, error, retryable=retryable, backoff_s=spec.backoff_s(claim.attempt)
            )
        try:
            results.sync_tree(staging)
            info = complete(
                engine=self.engine,
                claim=claim,
                data_dir=self.data_dir,
                staging=staging,
                summary=summary,
            )
        except JobCancelledError:
            log.info("job %s finished after it was cancelled: not published", claim.job_id)
            results.discard_staging(self.data_dir, claim.job_id)
            return None
        except LeaseLostError as exc:
            log.info("job %s finished but was not published: %s", claim.job_id, exc)
            return None
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        results.discard_staging(self.data_dir, claim.job_id)
        log.info("job %s succeeded (%d files)", claim.job_id, len(info.result_files))
        return info


def run_claimed(runner: JobRunner, claim: Claim) -> JobInfo | None:
    """Run ``claim``; an error while recording the outcome (the database is unreachable, say) is
    logged, not raised: the lease then lapses and the sweeper re-queues the job."""
    try:
        return runner.run(claim)
    except Exception:
        log.exception("job %s: outcome not recorded", claim.job_id)
        return None
