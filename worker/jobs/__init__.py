"""Jobs as database records, a local lease-based worker and a Dramatiq scale-out path.

The public surface, for the server and the CLI (see ``docs/jobs.md``):

* store functions (keyword-only, each one transaction): :func:`submit_job`,
  :func:`submit_batch`, :func:`get_job`, :func:`list_jobs`, :func:`cancel_job`,
  :func:`result_files`; the worker side: :func:`claim_next`, :func:`claim_job`,
  :func:`heartbeat`, :func:`report_progress`, :func:`complete`, :func:`fail`,
  :func:`sweep_expired_leases`, :func:`requeue_stale`;
* the errors callers map to HTTP (:mod:`worker.jobs.errors`);
* :func:`worker.jobs.local.start_local_worker` (embedded mode) and
  :class:`worker.jobs.dramatiq_backend.DramatiqEnqueuer` (scale-out), imported from their
  modules so that importing this package stays light.
"""

from worker.jobs.errors import (
    BatchTooLargeError,
    IdempotencyConflictError,
    InvalidCursorError,
    InvalidJobParametersError,
    JobError,
    JobNotCancellableError,
    JobNotFinishedError,
    JobNotFoundError,
    JobResultUnavailableError,
    UnknownJobKindError,
)
from worker.jobs.models import JobRecord, JobStatus
from worker.jobs.registry import REGISTRY, TaskRegistry, TaskSpec, default_registry
from worker.jobs.store import (
    LeaseState,
    cancel_job,
    claim_job,
    claim_next,
    complete,
    fail,
    get_job,
    heartbeat,
    list_jobs,
    report_progress,
    requeue_stale,
    result_files,
    submit_batch,
    submit_job,
    sweep_expired_leases,
)
from worker.jobs.views import JobFilter, JobInfo, JobPage, JobSpec, Paging, Submission

__all__ = [
    "REGISTRY",
    "BatchTooLargeError",
    "IdempotencyConflictError",
    "InvalidCursorError",
    "InvalidJobParametersError",
    "JobError",
    "JobFilter",
    "JobInfo",
    "JobNotCancellableError",
    "JobNotFinishedError",
    "JobNotFoundError",
    "JobPage",
    "JobRecord",
    "JobResultUnavailableError",
    "JobSpec",
    "JobStatus",
    "LeaseState",
    "Paging",
    "Submission",
    "TaskRegistry",
    "TaskSpec",
    "UnknownJobKindError",
    "cancel_job",
    "claim_job",
    "claim_next",
    "complete",
    "default_registry",
    "fail",
    "get_job",
    "heartbeat",
    "list_jobs",
    "report_progress",
    "requeue_stale",
    "result_files",
    "submit_batch",
    "submit_job",
    "sweep_expired_leases",
]
