"""What the server's lifespan starts for jobs, in one call: the enqueuer, and the local worker.

* ``broker_url`` set: jobs go to Dramatiq (``mocap worker --broker-url`` processes run them);
  no local worker.
* no broker, ``local_worker=True`` (the embedded default): a local worker process is started and
  is also the enqueuer (it is woken at once when a job is submitted).
* no broker, ``local_worker=False``: jobs stay in the database for ``mocap worker`` processes
  (local mode) to poll.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mocap_common.settings import DEFAULT_BROKER_NAMESPACE, DEFAULT_JOBS_QUEUE
from worker.jobs.enqueue import Enqueuer, PollingEnqueuer
from worker.jobs.local import LocalWorkerHandle, start_local_worker


@dataclass
class JobsRuntime:
    """Pass ``enqueuer`` to ``submit_job``/``submit_batch``; call :meth:`close` at shutdown."""

    enqueuer: Enqueuer
    local: LocalWorkerHandle | None = None
    mode: str = "embedded"

    def close(self, timeout: float = 10.0) -> None:
        if self.local is not None:
            self.local.stop(timeout=timeout)
        close = getattr(self.enqueuer, "close", None)
        if callable(close):
            close()


def start_jobs_runtime(
    *,
    database_url: str,
    data_dir: Path,
    index_dir: Path,
    broker_url: str | None = None,
    local_worker: bool = True,
    processes: int = 1,
    lease_s: float = 30.0,
    namespace: str = DEFAULT_BROKER_NAMESPACE,
    queue_name: str = DEFAULT_JOBS_QUEUE,
) -> JobsRuntime:
    """Start what the configuration asks for (the schema must already be at head)."""
    if broker_url:
        from worker.jobs.dramatiq_backend import DramatiqEnqueuer

        return JobsRuntime(
            enqueuer=DramatiqEnqueuer(broker_url, namespace=namespace, queue_name=queue_name),
            mode="dramatiq",
        )
    if local_worker:
        handle = start_local_worker(
            database_url=database_url,
            data_dir=data_dir,
            index_dir=index_dir,
            processes=processes,
            lease_s=lease_s,
        )
        return JobsRuntime(enqueuer=handle, local=handle, mode="embedded")
    return JobsRuntime(enqueuer=PollingEnqueuer(), mode="external-local")
