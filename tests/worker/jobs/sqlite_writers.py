"""The body of the concurrent-writers test (a module, so spawned processes can import it)."""

from __future__ import annotations

import traceback
from pathlib import Path

from mocap_db import make_engine
from worker.jobs import store
from worker.jobs.registry import default_registry

NO_DIR = Path("/nonexistent-mocap-data")  # completions here publish nothing


def write_jobs(database_url: str, writer: int, count: int) -> tuple[int, list[str]]:
    """Submit ``count`` jobs, claim and complete or fail some, heartbeat; returns (done, errors)."""
    engine = make_engine(database_url)
    registry = default_registry()
    errors: list[str] = []
    done = 0
    try:
        for i in range(count):
            try:
                store.submit_job(
                    engine=engine,
                    kind="noop",
                    parameters={"echo": f"{writer}-{i}"},
                    idempotency_key=f"w{writer}-{i}",
                    registry=registry,
                )
                claim = store.claim_next(engine=engine, worker_id=f"writer-{writer}", lease_s=30)
                if claim is not None:
                    store.heartbeat(engine=engine, claim=claim, lease_s=30)
                    if i % 3:
                        store.complete(engine=engine, claim=claim, data_dir=NO_DIR, staging=None)
                    else:
                        store.fail(engine=engine, claim=claim, error="x", backoff_s=0)
                store.list_jobs(engine=engine)
                done += 1
            except Exception:
                errors.append(traceback.format_exc())
    finally:
        engine.dispose()
    return done, errors
