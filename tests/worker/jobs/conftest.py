"""Backends for the jobs tests: SQLite files, and a PostgreSQL database made for this session.

The PostgreSQL database (``mocap_test_<random>``) is created on the machine's server at
127.0.0.1:5432 and dropped at the end; each test starts on empty tables. Redis tests use a
namespace of their own and delete only its keys.
"""

from __future__ import annotations

import secrets
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import text
from sqlalchemy.engine import Engine

from tests.conftest import PROJECT_ROOT
from tests.worker.jobs.tasks_for_tests import MODULE as TEST_TASKS
from worker.database import make_engine
from worker.jobs.bench import delete_redis_namespace, stop_process, temporary_pg_database
from worker.jobs.models import TERMINAL
from worker.jobs.registry import TaskRegistry, default_registry
from worker.jobs.store import get_job
from worker.jobs.views import JobInfo
from worker.migrations import upgrade_database

PG_ADMIN_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/postgres"
REDIS_URL = "redis://127.0.0.1:6379/0"
LEASE_S = 1.5


@pytest.fixture(scope="session")
def pg_url() -> Iterator[str]:
    url, drop = temporary_pg_database(PG_ADMIN_URL, "mocap_test_")
    try:
        upgrade_database(url)
        yield url
    finally:
        drop()


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path}/jobs.db"
        upgrade_database(url)
        yield url
        return
    url = request.getfixturevalue("pg_url")
    engine = make_engine(url)
    with engine.begin() as conn:
        conn.execute(text("TRUNCATE jobs, api_keys"))
    engine.dispose()
    yield url


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    url = f"sqlite:///{tmp_path}/jobs.db"
    upgrade_database(url)
    return url


@pytest.fixture
def engine(database_url: str) -> Iterator[Engine]:
    eng = make_engine(database_url)
    yield eng
    eng.dispose()


@pytest.fixture(scope="session")
def registry() -> TaskRegistry:
    return default_registry([TEST_TASKS])


@pytest.fixture
def dirs(tmp_path: Path) -> dict[str, Path]:
    out = {name: tmp_path / name for name in ("data", "index", "log")}
    for path in out.values():
        path.mkdir()
    return out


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


@pytest.fixture
def redis_namespace() -> Iterator[str]:
    namespace = f"mocap-test-{secrets.token_hex(4)}"
    yield namespace
    delete_redis_namespace(REDIS_URL, namespace)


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


@pytest.fixture
def worker_procs(tmp_path: Path) -> Iterator[WorkerProcesses]:
    procs = WorkerProcesses(tmp_path)
    yield procs
    procs.stop_all()
