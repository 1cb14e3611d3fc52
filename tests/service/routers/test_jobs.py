"""Jobs through the API: scopes, idempotency, batches, cancellation, results; restarts; modes."""

from __future__ import annotations

import json
import secrets
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from mocap_db.postgres import temporary_pg_database
from tests.support.databases import PG_ADMIN_URL
from tests.support.servers import LiveServer, ServerProcess, process_env, wait_for_jobs
from worker.jobs.bench import delete_redis_namespace

REDIS_URL = "redis://127.0.0.1:6379/0"


def test_scopes_kinds_parameters_and_idempotency(live: LiveServer) -> None:
    with live.client("search") as client:
        assert client.post("/v1/jobs/noop", json={}).status_code == 403
    with live.client("jobs") as client:
        unknown = client.post("/v1/jobs/teleport", json={})
        assert unknown.status_code == 404 and unknown.json()["error"] == "UnknownJobKind"
        bad = client.post("/v1/jobs/sleep", json={"seconds": -1})
        assert bad.status_code == 422 and bad.json()["error"] == "InvalidJobParameters"
        key = {"Idempotency-Key": f"k-{secrets.token_hex(4)}"}
        first = client.post("/v1/jobs/noop", json={"echo": "a"}, headers=key)
        again = client.post("/v1/jobs/noop", json={"echo": "a"}, headers=key)
        clash = client.post("/v1/jobs/noop", json={"echo": "b"}, headers=key)
        assert first.status_code == 201 and first.json()["created"] is True
        assert again.status_code == 200 and again.json()["created"] is False
        assert again.json()["job"]["id"] == first.json()["job"]["id"]
        assert clash.status_code == 409 and clash.json()["error"] == "IdempotencyConflict"
        paths = client.post("/v1/jobs/index-add", json={"paths": ["/etc/passwd"]})
        assert paths.status_code == 403


def test_batch_list_cancel_and_unfinished_result(live: LiveServer) -> None:
    with live.client("jobs") as client:
        batch = client.post(
            "/v1/jobs/sleep/batch", json={"jobs": [{"parameters": {"seconds": 5}}] * 3}
        )
        assert batch.status_code == 201, batch.text
        ids = [j["job"]["id"] for j in batch.json()["jobs"]]
        assert len(set(ids)) == 3
        listed = client.get("/v1/jobs", params={"kind": "sleep", "status": "queued"}).json()
        assert set(ids) <= {j["id"] for j in listed["items"]}
        pending = client.get(f"/v1/jobs/{ids[0]}/result")
        assert pending.status_code == 409 and pending.json()["error"] == "JobNotFinished"
        cancelled = client.delete(f"/v1/jobs/{ids[0]}")
        assert cancelled.status_code == 200 and cancelled.json()["status"] == "cancelled"
        assert client.get(f"/v1/jobs/{ids[0]}").json()["status"] == "cancelled"
        gone = client.get(f"/v1/jobs/{ids[0]}/result")
        assert gone.status_code == 410 and gone.json()["error"] == "JobResultUnavailable"
        documented = client.get("/openapi.json").json()["paths"]["/v1/jobs/{job_id}/result"]
        responses = documented["get"]["responses"]
        assert {"200", "404", "409", "410"} <= set(responses)
        assert set(responses["200"]["content"]) == {"application/octet-stream", "application/zip"}
        bad_batch = client.post(
            "/v1/jobs/sleep/batch",
            json={"jobs": [{"parameters": {"seconds": 1}}, {"parameters": {"seconds": -5}}]},
        )
        assert bad_batch.status_code == 422
    with live.client("ingest") as other:
        assert other.get(f"/v1/jobs/{ids[1]}").status_code == 403
    with live.client("admin") as admin:
        assert admin.get(f"/v1/jobs/{ids[1]}").status_code == 403


@pytest.fixture
def copy_index(sample_library: tuple[Path, Path], tmp_path: Path) -> Iterator[Path]:
    import shutil

    shutil.copytree(sample_library[1], tmp_path / "index")
    yield tmp_path


@pytest.mark.slow
def test_api_restart_with_jobs_queued_and_running_loses_none(copy_index: Path) -> None:
    root = copy_index
    server = ServerProcess(root, root / "index", process_env(root))
    server.start()
    try:
        with server.client() as client:
            ids = [
                client.post("/v1/jobs/sleep", json={"seconds": 1.5, "steps": 15}).json()["job"][
                    "id"
                ]
                for _ in range(4)
            ]
            deadline = time.monotonic() + 30
            while client.get(f"/v1/jobs/{ids[0]}").json()["status"] != "running":
                assert time.monotonic() < deadline
                time.sleep(0.1)
        server.stop(signal.SIGTERM)
        server.start()
        with server.client() as client:
            jobs = wait_for_jobs(client, ids)
            results = [json.loads(client.get(f"/v1/jobs/{i}/result").content) for i in ids]
    finally:
        server.stop()
    assert [j["status"] for j in jobs] == ["succeeded"] * 4
    assert all(r["seconds"] == 1.5 for r in results)


def _index_add_through_api(server: ServerProcess, files: list[Path]) -> dict[str, Any]:
    with server.client() as client:
        stored = client.post(
            "/v1/uploads", files=[("files", (f.name, f.read_bytes())) for f in files]
        )
        assert stored.status_code == 201, stored.text
        uploads = stored.json()["files"]
        before = client.get("/v1/index").json()["clips"]
        job = client.post(
            "/v1/jobs/index-add",
            json={"uploads": uploads, "tags": ["via-job"]},
            headers={"Idempotency-Key": "add-1"},
        ).json()["job"]
        (done,) = wait_for_jobs(client, [job["id"]])
        assert done["status"] == "succeeded", done
        result = client.get(f"/v1/jobs/{job['id']}/result")
        assert result.headers["content-type"] == "application/octet-stream"  # as documented
        report = json.loads(result.content)
        deadline = time.monotonic() + 20
        while client.get("/v1/index").json()["clips"] != before + len(files):
            assert time.monotonic() < deadline, "the server did not reload the bundle"
            time.sleep(0.2)
        hits = client.get("/v1/clips", params={"tag": "via-job"}).json()["items"]
    return {
        "added": report["added"],
        "files": report["files"],
        "duplicates": report["duplicates"],
        "added_ids": report["added_ids"],
        "tagged": sorted(Path(h["source_path"]).name for h in hits),
    }


@pytest.mark.slow
def test_index_add_gives_the_same_result_embedded_and_on_dramatiq(
    copy_index: Path, sample_library: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory
) -> None:
    from motion.sample_data import generate_library

    new = Path(tmp_path_factory.mktemp("new-clips"))
    generate_library(new, clips_per_class=1, seed=77)
    files = [new / "kick_00.bvh", new / "wave_00.bvh"]

    embedded_root = copy_index
    embedded = ServerProcess(embedded_root, embedded_root / "index", process_env(embedded_root))
    embedded.start()
    try:
        first = _index_add_through_api(embedded, files)
    finally:
        embedded.stop()

    import shutil

    scaled = Path(tmp_path_factory.mktemp("scaled"))
    shutil.copytree(sample_library[1], scaled / "index")
    pg_url, drop = temporary_pg_database(PG_ADMIN_URL, "mocap_test_api_")
    namespace = f"mocap-test-{secrets.token_hex(4)}"
    env = process_env(
        scaled,
        MOCAP_DATABASE_URL=pg_url,
        MOCAP_BROKER_URL=REDIS_URL,
        MOCAP_BROKER_NAMESPACE=namespace,
        MOCAP_JOBS_QUEUE=f"{namespace}-q",
    )
    server = ServerProcess(scaled, scaled / "index", env)
    worker = subprocess.Popen(
        [sys.executable, "-m", "mocap_cli", "worker"], env=server.env, cwd=scaled
    )
    server.start()
    try:
        second = _index_add_through_api(server, files)
    finally:
        server.stop()
        worker.send_signal(signal.SIGTERM)
        worker.wait(30)
        delete_redis_namespace(REDIS_URL, namespace)
        drop()
    assert first == second
    assert first["added"] == 2 and first["tagged"] == ["kick_00.bvh", "wave_00.bvh"]
