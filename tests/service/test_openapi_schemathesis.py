"""schemathesis against the published OpenAPI schema: no 5xx, every response as documented.

Issue 17 asks for at least 200 examples per operation. Random path ids almost always miss, so
the run is given real ones through a config file: jobs in each state the result route can
answer for (finished with one file, finished with none, queued, cancelled) and the library's
clip ids. Those ids are drawn with a probability below one, so the fuzzer still tries others.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from indexer.library_build import add_to_index
from tests.support.servers import make_settings, serving, start_server, stop_server, wait_for_jobs
from worker.synthesis.sample_set import write_sample_set

# Every check but two, each left out for a reason the schema cannot carry:
# - positive_data_acceptance: a schema-valid body can still be no motion (random bytes named
#   files.png) or carry a stale paging cursor; those are 4xx by design;
# - use_after_free: DELETE on a job cancels it and the cancelled record stays readable.
# (allow_header_conformance is back since issue 15: each kind has its own route, and a job id,
# 32 hex digits, never matches a kind's path.)
EXCLUDED_CHECKS = "positive_data_acceptance,use_after_free"
EXAMPLES_PER_OPERATION = 200
MAX_UPLOAD_BYTES = 1024 * 1024


def _config(job_ids: list[str], clip_ids: list[int]) -> str:
    """A schemathesis.toml binding ``job_id`` and ``clip_id`` to ids that exist."""
    return "\n".join(
        [
            "[dictionaries.jobs]",
            f"values = {json.dumps(job_ids)}",
            "[dictionaries.clips]",
            f"values = {json.dumps(clip_ids)}",
            "[parameters]",
            'job_id = { dictionary = "jobs", probability = 0.8 }',
            'clip_id = { dictionary = "clips", probability = 0.8 }',
            "",
        ]
    )


@pytest.mark.slow
def test_schemathesis_finds_no_server_error_and_no_schema_mismatch(
    sample_library: tuple[Path, Path], tmp_path: Path
) -> None:
    # First a server with its worker, to finish jobs that have results; then one without, so
    # the jobs the fuzzer submits stay queued instead of running for up to an hour each.
    with serving(sample_library, tmp_path, local_worker=True) as prep, prep.client() as client:
        finished = [
            client.post("/v1/jobs/sleep", json={"seconds": 0.01, "steps": 1}).json()["job"]["id"],
            client.post("/v1/jobs/noop", json={"echo": "x"}).json()["job"]["id"],
        ]
        states = [job["status"] for job in wait_for_jobs(client, finished)]
        assert states == ["succeeded", "succeeded"], states
    # Six walks of one performer (as `make demo` adds), so that `POST /v1/search/variants`
    # finds two clips of one skeleton and answers 202 too, not only 422 `TooFewExamples`.
    walks = write_sample_set(tmp_path / "walks", label="walk", n=6, seed=7)
    add_to_index(walks, tmp_path / "index", tags=["one-performer"], progress=False)
    settings = make_settings(tmp_path, tmp_path / "index", max_upload_bytes=MAX_UPLOAD_BYTES)
    server = start_server(settings, sample_library[0])
    try:
        with server.client() as client:
            queued = client.post("/v1/jobs/sleep", json={"seconds": 5}).json()["job"]["id"]
            cancelled = client.post("/v1/jobs/sleep", json={"seconds": 5}).json()["job"]["id"]
            assert client.delete(f"/v1/jobs/{cancelled}").status_code == 200
            clips = [
                c["id"] for c in client.get("/v1/clips", params={"limit": 500}).json()["items"]
            ]
        config = tmp_path / "schemathesis.toml"
        config.write_text(_config([*finished, queued, cancelled], clips), encoding="utf-8")
        run = subprocess.run(
            [
                sys.executable,
                "-m",
                "schemathesis.cli",
                "--config-file",
                str(config),
                "run",
                f"{server.url}/openapi.json",
                "-H",
                f"X-API-Key: {server.keys['all']}",
                "--checks",
                "all",
                "--exclude-checks",
                EXCLUDED_CHECKS,
                "--max-examples",
                str(EXAMPLES_PER_OPERATION),
                # One worker: on CPython 3.11, hypothesis's ast.parse in two threads at once
                # can fail with "AST constructor recursion depth mismatch".
                "-w",
                "1",
                "--request-timeout",
                "60",
                "--seed",
                "20261212",
                "--exclude-path",
                "/v1/index/reload",
            ],
            capture_output=True,
            text=True,
            timeout=1800,
            cwd=tmp_path,
        )
    finally:
        stop_server(server)
    print(run.stdout[-5000:])
    assert run.returncode == 0, run.stdout[-6000:] + run.stderr[-2000:]
    assert "passed" in run.stdout
