"""``mocap bench jobs``: job throughput and submission-to-start delay, in both modes.

* ``embedded``: a fresh SQLite database in a temporary folder, ``start_local_worker``.
* ``dramatiq``: a fresh PostgreSQL database (created and dropped here), the real Redis, and
  ``mocap worker`` subprocesses with a broker URL (a namespace of their own in Redis, whose keys
  are deleted afterwards).

Each mode first runs one job to warm the workers up (process start and imports are not
measured), then ``latency_samples`` jobs one at a time (submit, wait until finished: the delay an
idle system adds), then ``jobs`` jobs submitted back to back (throughput: jobs finished per second
from the first submission to the last finish, and the delays under that load). The jobs are the
diagnostic ``noop`` kind, so the figures are the machinery's own cost.
"""

from __future__ import annotations

import logging
import os
import secrets
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session

from mocap_db import make_engine, read_only
from mocap_db.migrations import upgrade_database
from mocap_db.postgres import temporary_pg_database
from worker.jobs.enqueue import Enqueuer
from worker.jobs.models import TERMINAL, JobRecord, JobStatus
from worker.jobs.store import get_job, submit_job

DEFAULT_PG_ADMIN_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/postgres"
DEFAULT_BROKER_URL = "redis://127.0.0.1:6379/0"


def _pct(values: Sequence[float], q: float) -> float:
    ordered = sorted(values)
    if not ordered:
        return float("nan")
    pos = min(len(ordered) - 1, max(0, round(q / 100 * (len(ordered) - 1))))
    return ordered[pos]


def _ms_stats(values: Sequence[float]) -> dict[str, float]:
    ms = [v * 1000 for v in values]
    return {
        "p50_ms": round(_pct(ms, 50), 2),
        "p95_ms": round(_pct(ms, 95), 2),
        "max_ms": round(max(ms), 2) if ms else float("nan"),
        "mean_ms": round(statistics.fmean(ms), 2) if ms else float("nan"),
    }


def _wait_finished(engine: Engine, job_id: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if get_job(engine=engine, job_id=job_id).status in TERMINAL:
            return
        time.sleep(0.005)
    raise TimeoutError(f"job {job_id} did not finish within {timeout_s} s")


def _delays(engine: Engine, ids: Sequence[str]) -> tuple[list[float], datetime, datetime]:
    with Session(read_only(engine)) as session:
        rows = list(session.scalars(select(JobRecord).where(JobRecord.id.in_(list(ids)))))
    bad = [r.id for r in rows if r.status != JobStatus.succeeded]
    if bad or len(rows) != len(ids):
        raise RuntimeError(f"{len(bad)} benchmark jobs did not succeed")
    delays = [
        (r.started_at - r.created_at).total_seconds() for r in rows if r.started_at is not None
    ]
    first = min(r.created_at for r in rows)
    last = max(r.finished_at for r in rows if r.finished_at is not None)
    return delays, first, last


def _measure(
    engine: Engine, enqueuer: Enqueuer, *, jobs: int, latency_samples: int, timeout_s: float
) -> dict[str, Any]:
    warm = submit_job(engine=engine, kind="noop", enqueuer=enqueuer)
    _wait_finished(engine, warm.job.id, timeout_s)
    idle_ids = []
    for _ in range(latency_samples):
        sub = submit_job(engine=engine, kind="noop", enqueuer=enqueuer)
        _wait_finished(engine, sub.job.id, timeout_s)
        idle_ids.append(sub.job.id)
    idle_delays, _, _ = _delays(engine, idle_ids)

    t0 = time.perf_counter()
    ids = [submit_job(engine=engine, kind="noop", enqueuer=enqueuer).job.id for _ in range(jobs)]
    submit_s = time.perf_counter() - t0
    deadline = time.monotonic() + timeout_s
    while True:
        with Session(read_only(engine)) as session:
            done = session.scalar(
                select(func.count())
                .select_from(JobRecord)
                .where(JobRecord.id.in_(ids), JobRecord.status.in_([s.value for s in TERMINAL]))
            )
        if done == len(ids):
            break
        if time.monotonic() > deadline:
            raise TimeoutError(f"{len(ids) - (done or 0)} jobs unfinished after {timeout_s} s")
        time.sleep(0.05)
    delays, first, last = _delays(engine, ids)
    span = (last - first).total_seconds()
    return {
        "jobs": jobs,
        "submit_per_s": round(jobs / submit_s, 1),
        "throughput_jobs_per_s": round(jobs / span, 1) if span > 0 else None,
        "drain_s": round(span, 3),
        "delay_to_start_idle": {"samples": latency_samples, **_ms_stats(idle_delays)},
        "delay_to_start_under_load": _ms_stats(delays),
    }


def bench_embedded(
    *, jobs: int, latency_samples: int, processes: int, timeout_s: float = 300.0
) -> dict[str, Any]:
    """SQLite (WAL) and ``processes`` local worker processes, as ``mocap serve`` runs them."""
    from worker.jobs.local import start_local_worker

    with tempfile.TemporaryDirectory(prefix="mocap-bench-") as tmp:
        url = f"sqlite:///{tmp}/bench.db"
        upgrade_database(url)
        engine = make_engine(url)
        handle = start_local_worker(
            database_url=url,
            data_dir=Path(tmp) / "data",
            index_dir=Path(tmp) / "index",
            processes=processes,
            poll_interval_s=0.5,
            log_level=logging.WARNING,
        )
        try:
            result = _measure(
                engine, handle, jobs=jobs, latency_samples=latency_samples, timeout_s=timeout_s
            )
        finally:
            handle.stop()
            engine.dispose()
    return {"mode": "embedded", "database": "sqlite", "workers": processes, **result}


def worker_command(
    *,
    database_url: str,
    data_dir: Path,
    index_dir: Path,
    broker_url: str | None,
    namespace: str | None = None,
    queue: str | None = None,
    extra: Sequence[str] = (),
) -> list[str]:
    """The ``mocap worker`` command line (the same as the image's worker service runs)."""
    cmd = [sys.executable, "-m", "mocap_cli", "worker"]
    cmd += ["--database-url", database_url, "--data-dir", str(data_dir)]
    cmd += ["--index-dir", str(index_dir)]
    if broker_url:
        cmd += ["--broker-url", broker_url]
    if namespace:
        cmd += ["--namespace", namespace]
    if queue:
        cmd += ["--queue", queue]
    return [*cmd, *extra]


def stop_process(proc: subprocess.Popen[Any], timeout: float = 15.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def delete_redis_namespace(broker_url: str, namespace: str) -> int:
    """Delete the keys of one Dramatiq namespace (nothing else); returns how many."""
    import redis

    client = redis.Redis.from_url(broker_url)
    try:
        keys = list(client.scan_iter(match=f"{namespace}:*", count=1000))
        return int(client.delete(*keys)) if keys else 0
    finally:
        client.close()


def bench_dramatiq(
    *,
    jobs: int,
    latency_samples: int,
    processes: int,
    threads: int,
    pg_admin_url: str = DEFAULT_PG_ADMIN_URL,
    broker_url: str = DEFAULT_BROKER_URL,
    timeout_s: float = 300.0,
) -> dict[str, Any]:
    """PostgreSQL, Redis and ``processes`` ``mocap worker`` processes of ``threads`` threads."""
    from worker.jobs.dramatiq_backend import DramatiqEnqueuer

    url, drop = temporary_pg_database(pg_admin_url, "mocap_bench_")
    namespace = f"mocap-bench-{secrets.token_hex(4)}"
    procs: list[subprocess.Popen[Any]] = []
    enqueuer: DramatiqEnqueuer | None = None
    engine = None
    try:
        upgrade_database(url)
        engine = make_engine(url)
        with tempfile.TemporaryDirectory(prefix="mocap-bench-") as tmp:
            env = {**os.environ, "PYTHONUNBUFFERED": "1"}
            for _ in range(processes):
                cmd = worker_command(
                    database_url=url,
                    data_dir=Path(tmp) / "data",
                    index_dir=Path(tmp) / "index",
                    broker_url=broker_url,
                    namespace=namespace,
                    extra=["--threads", str(threads), "--no-migrate", "--log-level", "WARNING"],
                )
                procs.append(
                    subprocess.Popen(
                        cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
                    )
                )
            enqueuer = DramatiqEnqueuer(broker_url, namespace=namespace)
            result = _measure(
                engine, enqueuer, jobs=jobs, latency_samples=latency_samples, timeout_s=timeout_s
            )
    finally:
        for proc in procs:
            stop_process(proc)
        if enqueuer is not None:
            enqueuer.close()
        if engine is not None:
            engine.dispose()
        drop()
        delete_redis_namespace(broker_url, namespace)
    return {
        "mode": "dramatiq",
        "database": "postgresql",
        "broker": "redis",
        "workers": processes,
        "threads_per_worker": threads,
        **result,
    }
