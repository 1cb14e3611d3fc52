"""The embedded worker: processes (``spawn``) that claim jobs from the database with a lease.

``mocap serve`` starts one with :func:`start_local_worker` in its lifespan and stops it on the
way out; ``mocap worker`` without a broker URL runs the same loop in the foreground. Each process
loops: sweep expired leases now and then, claim the oldest due job, run it (heartbeats renew
the lease), and when the queue is empty wait ``poll_interval_s`` or until woken by
:meth:`LocalWorkerHandle.enqueue` (the API's enqueuer in embedded mode). Nothing but the
database is shared, so several servers' local workers (or ``mocap worker`` processes) on the
same database cooperate.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from pathlib import Path

from mocap_db import make_engine
from worker.jobs.registry import default_registry
from worker.jobs.runner import JobRunner, make_worker_id, run_claimed
from worker.jobs.store import claim_next, end_leases_of_gone_workers, sweep_expired_leases

log = logging.getLogger("worker.jobs")

_PR_SET_PDEATHSIG = 1  # <sys/prctl.h>


@dataclass(frozen=True)
class WorkerSettings:
    """What a worker process needs (plain values: it crosses a ``spawn``).

    Attributes
    ----------
    database_url, data_dir, index_dir
        ``MOCAP_DATABASE_URL``, ``MOCAP_DATA_DIR``, ``MOCAP_INDEX_DIR``.
    lease_s : float
        How long a claim lasts without a heartbeat; a dead worker's job is re-run this long after
        its last heartbeat (at most one sweep interval later).
    heartbeat_s : float, optional
        Default: a third of ``lease_s``.
    poll_interval_s : float
        Longest wait for new jobs when not woken.
    sweep_interval_s : float
        How often expired leases are looked for.
    task_modules : tuple of str
        Extra modules to import for their job kinds (the built-in ones always are).
    """

    database_url: str
    data_dir: Path
    index_dir: Path
    lease_s: float = 30.0
    heartbeat_s: float | None = None
    poll_interval_s: float = 0.5
    sweep_interval_s: float = 5.0
    task_modules: tuple[str, ...] = field(default_factory=tuple)


def run_worker_loop(
    settings: WorkerSettings,
    *,
    should_stop: Callable[[], bool],
    wait: Callable[[float], object],
    clear_wake: Callable[[], object] = lambda: None,
) -> None:
    """Claim and run jobs until ``should_stop()``; ``wait(seconds)`` idles (and may be woken)."""
    registry = default_registry(settings.task_modules)
    engine = make_engine(settings.database_url)
    runner = JobRunner(
        engine=engine,
        registry=registry,
        data_dir=settings.data_dir,
        index_dir=settings.index_dir,
        lease_s=settings.lease_s,
        heartbeat_s=settings.heartbeat_s,
    )
    worker_id = make_worker_id("local")
    kinds = registry.kinds()
    next_sweep = 0.0
    log.info("local worker %s: kinds %s", worker_id, ", ".join(kinds))
    try:
        # A worker of this host that died (its server was killed) left its job running: the
        # first sweep below re-queues it now rather than when its lease lapses.
        if orphaned := end_leases_of_gone_workers(engine=engine):
            log.info("jobs of workers that are gone: %s", orphaned)
    except Exception:
        log.warning("looking for jobs of gone workers failed", exc_info=True)
    try:
        while not should_stop():
            now = time.monotonic()
            if now >= next_sweep:
                next_sweep = now + settings.sweep_interval_s
                try:
                    report = sweep_expired_leases(engine=engine)
                    if report.requeued or report.dead:
                        log.info("sweep: requeued %s, dead %s", report.requeued, report.dead)
                except Exception:
                    log.warning("sweep failed", exc_info=True)
            clear_wake()
            try:
                claim = claim_next(
                    engine=engine, worker_id=worker_id, lease_s=settings.lease_s, kinds=kinds
                )
            except Exception:
                log.warning("claim failed", exc_info=True)
                wait(settings.poll_interval_s)
                continue
            if claim is not None:
                run_claimed(runner, claim)
            else:
                wait(settings.poll_interval_s)
    finally:
        engine.dispose()


class _Bell:
    """The child's end of its line from the parent: a byte wakes it, end-of-file stops it.

    A pipe rather than ``multiprocessing.Event``s: those are named POSIX semaphores, unlinked
    only by a finaliser at interpreter exit, which a server stopped by SIGTERM never reaches
    (uvicorn re-raises the signal once it has shut down), so every stop printed
    "resource_tracker: There appear to be 10 leaked semaphore objects". A pipe is closed by the
    kernel with its last holder, and the end-of-file also tells the child its parent is gone.
    """

    def __init__(self, conn: Connection) -> None:
        self._conn = conn
        self._stopped = False

    def _drain(self) -> None:
        fd = self._conn.fileno()
        while not self._stopped and wait([self._conn], 0):
            try:
                data = os.read(fd, 4096)
            except BlockingIOError:  # pragma: no cover - wait() said it was readable
                return
            if not data:
                self._stopped = True

    def stopped(self) -> bool:
        self._drain()
        return self._stopped

    def wait(self, timeout: float) -> None:
        if not self._stopped:
            wait([self._conn], timeout)

    def clear(self) -> None:
        self._drain()


def _child_main(
    settings: WorkerSettings,
    line: Connection,
    parent_pid: int,
    log_level: int,
) -> None:
    logging.basicConfig(
        level=log_level, format="%(asctime)s %(processName)s %(name)s %(levelname)s %(message)s"
    )
    # The parent decides when we stop; Ctrl-C in a terminal reaches the whole group.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # If the server dies without stopping us (SIGKILL, OOM), die too rather than run on orphaned.
    _die_with_parent(parent_pid)
    bell = _Bell(line)
    run_worker_loop(
        settings,
        should_stop=lambda: bell.stopped() or os.getppid() != parent_pid,
        wait=bell.wait,
        clear_wake=bell.clear,
    )


def _die_with_parent(parent_pid: int) -> None:
    """Ask Linux for SIGKILL when the parent dies (``PR_SET_PDEATHSIG``); elsewhere, and as a
    second guard, a watchdog thread ends the process once its parent is gone.

    Linux sends the signal when the *thread* that started the process ends: start the worker
    from a thread that lives as long as it should (the server's lifespan, a main thread).
    """
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os._exit(1)

    if os.getppid() != parent_pid:  # the parent died before the request took effect
        os._exit(1)
    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


class LocalWorkerHandle:
    """The embedded worker processes; also the API's enqueuer in embedded mode."""

    def __init__(self, processes: Sequence[BaseProcess], lines: Sequence[Connection]) -> None:
        self.processes = list(processes)
        self._lines = list(lines)  # the parent's (writing) end of each process's line
        self._lock = threading.Lock()

    @property
    def pids(self) -> list[int]:
        return [p.pid for p in self.processes if p.pid is not None]

    def is_alive(self) -> bool:
        return any(p.is_alive() for p in self.processes)

    def enqueue(self, job_id: str, *, delay_s: float = 0.0) -> None:
        """Wake the idle workers (a delayed job is found by polling when it is due)."""
        if delay_s > 0:
            return
        with self._lock:
            for line in self._lines:
                # Never blocks: a full pipe already holds a wake-up, a closed one has no reader.
                with contextlib.suppress(BlockingIOError, BrokenPipeError, OSError):
                    os.write(line.fileno(), b"w")

    def _hang_up(self) -> None:
        with self._lock:
            for line in self._lines:
                line.close()
            self._lines = []

    def stop(self, timeout: float = 10.0) -> None:
        """Let the processes finish their current job (up to ``timeout``), then end them.

        A job still running at the deadline is terminated; its lease lapses and it is re-run.
        """
        self._hang_up()
        deadline = time.monotonic() + timeout
        for proc in self.processes:
            proc.join(max(0.0, deadline - time.monotonic()))
        for proc in self.processes:
            if proc.is_alive():
                proc.terminate()
                proc.join(5)
            if proc.is_alive():
                proc.kill()
                proc.join(5)

    def kill(self) -> None:
        """SIGKILL every process at once (what a crash looks like; used by tests)."""
        for proc in self.processes:
            if proc.is_alive():
                proc.kill()
        for proc in self.processes:
            proc.join(5)
        self._hang_up()


def start_local_worker(
    *,
    database_url: str,
    data_dir: Path,
    index_dir: Path,
    processes: int = 1,
    lease_s: float = 30.0,
    heartbeat_s: float | None = None,
    poll_interval_s: float = 0.5,
    sweep_interval_s: float = 5.0,
    task_modules: Sequence[str] = (),
    log_level: int = logging.INFO,
) -> LocalWorkerHandle:
    """Start ``processes`` worker processes (``spawn``) on the database at ``database_url``.

    The schema must be at head already (:func:`mocap_db.migrations.upgrade_database`).
    """
    if processes < 1:
        raise ValueError("processes must be at least 1")
    settings = WorkerSettings(
        database_url=database_url,
        data_dir=Path(data_dir).resolve(),
        index_dir=Path(index_dir).resolve(),
        lease_s=lease_s,
        heartbeat_s=heartbeat_s,
        poll_interval_s=poll_interval_s,
        sweep_interval_s=sweep_interval_s,
        task_modules=tuple(task_modules),
    )
    ctx = multiprocessing.get_context("spawn")
    procs: list[BaseProcess] = []
    lines: list[Connection] = []
    for number in range(processes):
        reader, writer = ctx.Pipe(duplex=False)
        os.set_blocking(writer.fileno(), False)
        proc = ctx.Process(
            target=_child_main,
            args=(settings, reader, os.getpid(), log_level),
            name=f"mocap-local-worker-{number}",
            daemon=True,
        )
        proc.start()
        reader.close()  # the child has its own copy now
        procs.append(proc)
        lines.append(writer)
    return LocalWorkerHandle(procs, lines)
