"""The embedded worker dies with its server, and a restarted server re-runs the job at once."""

from __future__ import annotations

import os
import shutil
import signal
import time
from pathlib import Path

import pytest

from mocap_db import make_engine
from tests.support.jobs import wait_for
from tests.support.servers import ServerProcess, process_env
from worker.jobs import store
from worker.jobs.models import JobStatus


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat", encoding="ascii") as fh:  # a zombie is gone in all but name
        return fh.read().split(") ", 1)[1][0] != "Z"


@pytest.mark.slow
def test_sigkill_of_the_server_takes_its_worker_and_the_restart_reclaims_the_job(
    sample_library: tuple[Path, Path], tmp_path: Path
) -> None:
    shutil.copytree(sample_library[1], tmp_path / "index")
    env = process_env(tmp_path)
    engine = make_engine(env["MOCAP_DATABASE_URL"])
    first = ServerProcess(tmp_path, tmp_path / "index", env)
    first.start()
    try:
        with first.client() as client:
            job_id = client.post("/v1/jobs/sleep", json={"seconds": 120, "steps": 120}).json()[
                "job"
            ]["id"]
        running = wait_for(engine, job_id, lambda j: j.status == JobStatus.running, timeout=60)
        assert running.worker_id is not None and running.lease_expires_at is not None
        child = int(running.worker_id.rsplit(":", 3)[1])
        assert _alive(child)
        lease_at_kill = store.get_job(engine=engine, job_id=job_id).lease_expires_at
        assert lease_at_kill is not None
        assert first.proc is not None
        first.proc.send_signal(signal.SIGKILL)
        first.proc.wait(10)
        deadline = time.monotonic() + 30  # far less than the 120 s job it would have run on
        while _alive(child) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not _alive(child), "the embedded worker outlived its server"
    finally:
        first.stop()
    second = ServerProcess(tmp_path, tmp_path / "index", env)
    second.start()
    try:
        rerun = wait_for(
            engine, job_id, lambda j: j.attempts == 2 and j.status == JobStatus.running, timeout=60
        )
        # Re-queued because its worker was gone, not because its lease ran out.
        assert rerun.started_at is not None and rerun.started_at < lease_at_kill
        assert "lost" in (rerun.error or "")
    finally:
        second.stop()
        engine.dispose()
