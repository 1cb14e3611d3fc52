"""Jobs test helpers: waiting on a job, ``mocap worker`` subprocesses, the Redis URL."""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sqlalchemy.engine import Engine

from tests.support.paths import PROJECT_ROOT
from tests.worker.jobs.tasks_for_tests import MODULE as TEST_TASKS
from worker.jobs.bench import stop_process
from worker.jobs.models import TERMINAL
from worker.jobs.store import get_job
from worker.jobs.views import JobInfo

REDIS_URL = "redis://127.0.0.1:6379/0"


LEASE_S = 1.5


def wait_for(
    engine: Engine,
    job_id: str,
    until: Callable[[JobInfo], bool] = lambda j: j.status in TERMINAL,
    timeout: float = 20.0,
) -> JobInfo:
    deadline = time.monotonic() + timeout
    while True:
        job = get_job(engine=engine, job_id=job_id)
        if until(job):
            return job
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting on job {job_id}: {job}")
        time.sleep(0.05)


class WorkerProcesses:
    """``mocap worker`` subprocesses, as the image runs them, stopped at teardown."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.procs: list[subprocess.Popen[Any]] = []

    def start(
        self,
        *,
        database_url: str,
        dirs: dict[str, Path],
        broker_url: str | None = None,
        namespace: str | None = None,
        requeue_after_s: float = 2.0,
    ) -> subprocess.Popen[Any]:
        from worker.jobs.bench import worker_command

        cmd = worker_command(
            database_url=database_url,
            data_dir=dirs["data"],
            index_dir=dirs["index"],
            broker_url=broker_url,
            namespace=namespace,
            extra=[
                "--lease-s",
                str(LEASE_S),
                "--sweep-interval-s",
                "0.3",
                "--poll-interval-s",
                "0.1",
                "--requeue-after-s",
                str(requeue_after_s),
                "--tasks",
                TEST_TASKS,
                "--no-migrate",
            ],
        )
        log = (self.tmp / f"worker-{len(self.procs)}.log").open("w")
        proc = subprocess.Popen(cmd, cwd=PROJECT_ROOT, stdout=log, stderr=subprocess.STDOUT)
        self.procs.append(proc)
        return proc

    def logs(self) -> str:
        return "\n".join(p.read_text() for p in sorted(self.tmp.glob("worker-*.log")))

    def stop_all(self) -> None:
        for proc in self.procs:
            stop_process(proc)
