"""Eight processes writing job records to one SQLite file at once: no "database is locked"."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from mocap_db import make_engine
from tests.worker.jobs.sqlite_writers import write_jobs
from worker.jobs.models import JobRecord

WRITERS = 8
PER_WRITER = 40


def test_eight_processes_write_concurrently_without_lock_errors(sqlite_url: str) -> None:
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=WRITERS, mp_context=ctx) as pool:
        futures = [pool.submit(write_jobs, sqlite_url, w, PER_WRITER) for w in range(WRITERS)]
        outcomes = [f.result(timeout=300) for f in futures]
    errors = [e for _, errs in outcomes for e in errs]
    assert not errors, errors[0]
    assert sum(done for done, _ in outcomes) == WRITERS * PER_WRITER
    engine = make_engine(sqlite_url)
    with Session(engine) as session:
        assert session.scalar(select(func.count()).select_from(JobRecord)) == WRITERS * PER_WRITER
        rows = session.execute(select(JobRecord.status, func.count()).group_by(JobRecord.status))
        statuses = {status: int(n) for status, n in rows}
    engine.dispose()
    # Every job was claimed by someone: none left running (each claim was completed or failed).
    assert statuses.get("running", 0) == 0
    assert sum(statuses.values()) == WRITERS * PER_WRITER
