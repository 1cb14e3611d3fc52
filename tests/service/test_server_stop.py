"""Issue 15: stopping ``mocap serve`` leaves nothing behind ("leaked semaphore objects").

The embedded worker used to be signalled through two ``multiprocessing`` Events: named
semaphores that only a finaliser at interpreter exit unlinks, and a server stopped by SIGTERM
never gets there (uvicorn re-raises the signal after its shutdown), so Python's resource tracker
reported "There appear to be 10 leaked semaphore objects" at every stop.
"""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from service.api_keys import create_key
from service.app import prepare_database
from tests.support.servers import free_port, process_env, wait_for_jobs


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_stopped_server_leaks_no_semaphore(
    sample_library: tuple[Path, Path], tmp_path: Path, sig: signal.Signals
) -> None:
    shutil.copytree(sample_library[1], tmp_path / "index")
    env = process_env(tmp_path)
    engine = prepare_database(env["MOCAP_DATABASE_URL"])
    key = create_key(engine=engine, name="t", scopes=["jobs"])[1]
    engine.dispose()
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    cmd = [sys.executable, "-m", "mocap_cli", "serve", "--index", str(tmp_path / "index")]
    cmd += ["--port", str(port), "--log-level", "warning"]
    # stderr is a pipe read to its end: the resource tracker (a process of its own, which
    # writes the warning after the server has exited) holds it open until it is done too.
    proc = subprocess.Popen(
        cmd,
        env={**env},
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            assert proc.poll() is None and time.monotonic() < deadline, "server did not start"
            time.sleep(0.2)
        with httpx.Client(base_url=url, headers={"X-API-Key": key}, timeout=30) as client:
            ids = [
                client.post("/v1/jobs/noop", json={"echo": "x"}).json()["job"]["id"],
                client.post("/v1/jobs/sleep", json={"seconds": 0.1, "steps": 2}).json()["job"][
                    "id"
                ],
            ]
            jobs = wait_for_jobs(client, ids)  # the embedded worker ran them
        assert [j["status"] for j in jobs] == ["succeeded", "succeeded"]
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=10)
    stderr = err.decode(errors="replace")
    assert "leaked semaphore" not in stderr, stderr[-3000:]
    assert "resource_tracker" not in stderr, stderr[-3000:]
    assert "Traceback" not in stderr, stderr[-3000:]
