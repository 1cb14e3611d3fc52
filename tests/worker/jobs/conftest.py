"""Fixtures of the jobs tests: the test task registry, worker processes, Redis namespaces.

The databases (``database_url``, ``pg_url``, ``engine``) come from :mod:`tests.support.databases`.
Redis tests use a namespace of their own and delete only its keys."""

from __future__ import annotations

import secrets
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.support.jobs import REDIS_URL, WorkerProcesses
from tests.worker.jobs.tasks_for_tests import MODULE as TEST_TASKS
from worker.jobs.bench import delete_redis_namespace
from worker.jobs.registry import TaskRegistry, default_registry


@pytest.fixture(scope="session")
def registry() -> TaskRegistry:
    return default_registry([TEST_TASKS])


@pytest.fixture
def dirs(tmp_path: Path) -> dict[str, Path]:
    out = {name: tmp_path / name for name in ("data", "index", "log")}
    for path in out.values():
        path.mkdir()
    return out


@pytest.fixture
def redis_namespace() -> Iterator[str]:
    namespace = f"mocap-test-{secrets.token_hex(4)}"
    yield namespace
    delete_redis_namespace(REDIS_URL, namespace)


@pytest.fixture
def worker_procs(tmp_path: Path) -> Iterator[WorkerProcesses]:
    procs = WorkerProcesses(tmp_path)
    yield procs
    procs.stop_all()
