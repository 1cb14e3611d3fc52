"""What a running task sees: its folders, progress reporting, and the checks that stop it."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from sqlalchemy.engine import Engine

from worker.jobs.errors import JobCancelledError, LeaseLostError, TaskTimeLimitError
from worker.jobs.store import LeaseState, report_progress
from worker.jobs.views import Claim


class LeaseWatch(Protocol):
    """What the context reads of the runner's supervisor thread: the lease's last known state."""

    @property
    def state(self) -> LeaseState: ...


@dataclass
class TaskContext:
    """Handed to every task function.

    Attributes
    ----------
    job_id, attempt : str, int
        The job and the attempt (1-based) this run is.
    output_dir : Path
        An empty folder for this attempt's result files; published under the job's id only if
        the task returns normally (write nothing anywhere else that a re-run could duplicate).
    data_dir, index_dir : Path
        The deployment's data directory (uploads live in ``data_dir/uploads``) and index bundle.
    time_limit_s : float
        This kind's limit for one attempt.
    """

    job_id: str
    attempt: int
    kind: str
    output_dir: Path
    data_dir: Path
    index_dir: Path
    time_limit_s: float
    _engine: Engine
    _claim: Claim
    _lease_s: float
    _supervisor: LeaseWatch | None = None
    _started: float = field(default_factory=time.monotonic)

    @property
    def uploads_dir(self) -> Path:
        return self.data_dir / "uploads"

    @property
    def checkpoint_dir(self) -> Path:
        """A folder kept across this job's attempts (removed when the job ends): a task that
        commits work in steps records there what is done, so a re-run skips it."""
        path = self.data_dir / "results" / ".staging" / f"{self.job_id}.checkpoints"
        path.mkdir(parents=True, exist_ok=True)
        return path

    @property
    def elapsed_s(self) -> float:
        return time.monotonic() - self._started

    def check(self) -> None:
        """Raise if the job was cancelled, lost its lease or ran out of time (no database trip:
        it reads what the heartbeat thread last found)."""
        if self.elapsed_s > self.time_limit_s:
            raise TaskTimeLimitError(f"time limit of {self.time_limit_s:g} s exceeded")
        state = self._supervisor.state if self._supervisor is not None else LeaseState.held
        self._raise(state)

    def progress(self, fraction: float, message: str | None = None) -> None:
        """Record progress on the job (``0..1``) and renew the lease; raises like :meth:`check`
        when the task must stop."""
        self.check()
        state = report_progress(
            engine=self._engine,
            claim=self._claim,
            fraction=fraction,
            message=message,
            lease_s=self._lease_s,
        )
        self._raise(state)

    def _raise(self, state: LeaseState) -> None:
        if state is LeaseState.cancelled:
            raise JobCancelledError(f"job {self.job_id} was cancelled")
        if state is LeaseState.lost:
            raise LeaseLostError(f"job {self.job_id}: the lease of attempt {self.attempt} is gone")
