"""``mocap worker`` (run jobs) and ``mocap bench jobs`` (measure the jobs machinery).

Configuration comes from options or the same ``MOCAP_*`` environment variables the server
reads, so a container only sets its environment.
"""

from __future__ import annotations

import json
import logging
import signal
import sys
import threading
from enum import StrEnum
from pathlib import Path
from types import FrameType
from typing import Annotated

import typer


def worker_command(
    database_url: Annotated[
        str | None, typer.Option(help="Jobs database (default: $MOCAP_DATABASE_URL)")
    ] = None,
    data_dir: Annotated[
        Path | None, typer.Option(help="Uploads and job results (default: $MOCAP_DATA_DIR)")
    ] = None,
    index_dir: Annotated[
        Path | None, typer.Option(help="The index bundle (default: $MOCAP_INDEX_DIR)")
    ] = None,
    broker_url: Annotated[
        str | None,
        typer.Option(help="redis://… to consume Dramatiq messages; unset: poll the database"),
    ] = None,
    namespace: Annotated[str | None, typer.Option(help="Redis key prefix")] = None,
    queue: Annotated[str | None, typer.Option(help="Dramatiq queue")] = None,
    threads: Annotated[int | None, typer.Option(min=1, max=64, help="Dramatiq threads")] = None,
    processes: Annotated[int | None, typer.Option(min=1, max=64, help="Local processes")] = None,
    lease_s: Annotated[float | None, typer.Option(min=0.5, help="Lease per claim (s)")] = None,
    sweep_interval_s: Annotated[
        float | None, typer.Option(min=0.1, help="Lease sweep period (s)")
    ] = None,
    poll_interval_s: Annotated[
        float, typer.Option(min=0.05, help="Local mode: longest idle wait (s)")
    ] = 0.5,
    requeue_after_s: Annotated[
        float | None, typer.Option(min=0.5, help="Re-send unclaimed jobs (s)")
    ] = None,
    tasks: Annotated[
        list[str] | None,
        typer.Option("--tasks", envvar="MOCAP_TASK_MODULES", help="Extra task modules"),
    ] = None,
    migrate: Annotated[
        bool, typer.Option("--migrate/--no-migrate", help="Upgrade the schema first")
    ] = True,
    log_level: Annotated[str, typer.Option(envvar="MOCAP_LOG_LEVEL")] = "INFO",
) -> None:
    """Run background jobs: a Dramatiq consumer with --broker-url, else a local polling worker.

    Both also sweep: jobs whose worker died (lease expired) are re-queued or declared dead.
    SIGTERM or Ctrl-C stops after the jobs in progress.
    """
    from mocap_common.settings import load_settings
    from mocap_db.migrations import upgrade_database
    from worker.jobs.local import WorkerSettings, run_worker_loop, start_local_worker

    # The environment (MOCAP_*, the same variables the server reads), then the options given.
    config = load_settings(
        database_url=database_url,
        data_dir=data_dir,
        index_dir=index_dir,
        broker_url=broker_url,
        broker_namespace=namespace,
        jobs_queue=queue,
        worker_threads=threads,
        worker_processes=processes,
        job_lease_s=lease_s,
        job_sweep_s=sweep_interval_s,
        job_resend_s=requeue_after_s,
    )
    jobs = config.jobs
    level = getattr(logging, log_level.upper(), logging.INFO)
    logging.basicConfig(level=level, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    if migrate:
        upgrade_database(config.database_url)
    settings = WorkerSettings(
        database_url=config.database_url,
        data_dir=config.data_dir.resolve(),
        index_dir=config.index_dir.resolve(),
        lease_s=jobs.job_lease_s,
        poll_interval_s=poll_interval_s,
        sweep_interval_s=jobs.job_sweep_s,
        task_modules=tuple(tasks or ()),
    )
    stop = threading.Event()

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        if stop.is_set():  # a second signal: stop now
            raise SystemExit(128 + signum)
        logging.getLogger("worker.jobs").info("signal %d: stopping after current jobs", signum)
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    if jobs.broker_url:
        from worker.jobs.dramatiq_backend import run_dramatiq_worker

        run_dramatiq_worker(
            settings,
            broker_url=jobs.broker_url,
            namespace=jobs.broker_namespace,
            queue_name=jobs.jobs_queue,
            threads=jobs.worker_threads,
            requeue_after_s=jobs.job_resend_s,
            stop=stop,
        )
    elif jobs.worker_processes == 1:
        run_worker_loop(settings, should_stop=stop.is_set, wait=stop.wait)
    else:
        handle = start_local_worker(
            database_url=settings.database_url,
            data_dir=settings.data_dir,
            index_dir=settings.index_dir,
            processes=jobs.worker_processes,
            lease_s=settings.lease_s,
            poll_interval_s=poll_interval_s,
            sweep_interval_s=settings.sweep_interval_s,
            task_modules=settings.task_modules,
            log_level=level,
        )
        while not stop.wait(1.0):
            if not handle.is_alive():
                raise typer.Exit(code=1)
        handle.stop(timeout=settings.lease_s)


class BenchMode(StrEnum):
    embedded = "embedded"
    dramatiq = "dramatiq"
    both = "both"


def jobs_bench(
    mode: Annotated[BenchMode, typer.Option(help="Which deployment mode(s) to measure")] = (
        BenchMode.both
    ),
    jobs: Annotated[int, typer.Option(min=1, max=100_000, help="Jobs in the burst")] = 300,
    latency_samples: Annotated[int, typer.Option(min=1, max=1000)] = 30,
    workers: Annotated[int, typer.Option(min=1, max=16, help="Worker processes")] = 1,
    threads: Annotated[int, typer.Option(min=1, max=64, help="Dramatiq threads each")] = 2,
    pg_admin_url: Annotated[
        str, typer.Option(help="PostgreSQL to create the benchmark database in")
    ] = "postgresql+psycopg://postgres@127.0.0.1:5432/postgres",
    broker_url: Annotated[str, typer.Option(help="Redis for the Dramatiq mode")] = (
        "redis://127.0.0.1:6379/0"
    ),
) -> None:
    """Job throughput and submission-to-start delay, embedded (SQLite) and Dramatiq (Redis+PG)."""
    from worker.jobs.bench import bench_dramatiq, bench_embedded

    out: list[dict[str, object]] = []
    if mode in (BenchMode.embedded, BenchMode.both):
        out.append(bench_embedded(jobs=jobs, latency_samples=latency_samples, processes=workers))
    if mode in (BenchMode.dramatiq, BenchMode.both):
        out.append(
            bench_dramatiq(
                jobs=jobs,
                latency_samples=latency_samples,
                processes=workers,
                threads=threads,
                pg_admin_url=pg_admin_url,
                broker_url=broker_url,
            )
        )
    sys.stdout.write(json.dumps({"benchmark": "jobs", "results": out}, indent=2) + "\n")
