"""Posture correction on the live stream, and as a batch job, with a model trained here."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from websockets.asyncio.client import connect

from tests.support.servers import (
    LiveServer,
    ServerProcess,
    kinect_records,
    process_env,
    serving,
    wait_for_jobs,
)


@pytest.fixture(scope="module")
def correction_model(
    sample_library: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory
) -> Path:
    """A small model trained by ``mocap correction train`` on two generated clips."""
    lib = sample_library[0]
    out = Path(tmp_path_factory.mktemp("model")) / "correction.npz"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "mocap_cli",
            "correction",
            "train",
            str(lib / "walk_00.bvh"),
            str(lib / "wave_00.bvh"),
            str(lib / "punch_00.bvh"),
            "--validation",
            str(lib / "walk_01.bvh"),
            "--model",
            str(out),
            "--n-inducing",
            "8",
            "--n-hyper",
            "30",
        ],
        check=True,
        capture_output=True,
        timeout=600,
    )
    return out


@pytest.fixture(scope="module")
def correcting(
    sample_library: tuple[Path, Path],
    correction_model: Path,
    tmp_path_factory: pytest.TempPathFactory,
) -> Iterator[LiveServer]:
    root = Path(tmp_path_factory.mktemp("correcting"))
    with serving(sample_library, root, correction_model=correction_model) as server:
        yield server


def test_every_frame_comes_back_corrected(correcting: LiveServer) -> None:
    records = kinect_records(correcting.library / "kick_01.bvh")[:60]
    records[10]["joints"][7] = [0.0, 0.0, 0.0]  # HandLeft lost
    records[10]["tracking"] = [2] * 20
    records[10]["tracking"][7] = 0
    url = f"{correcting.ws_url}/v1/stream?api_key={correcting.keys['search']}"

    async def run() -> tuple[dict[str, Any], list[dict[str, Any]]]:
        async with connect(url) as ws:
            ready = json.loads(await ws.recv())
            for record in records:
                await ws.send(json.dumps({"type": "frame", **record}))
            got = []
            async with asyncio.timeout(30):
                while len(got) < len(records):
                    message = json.loads(await ws.recv())
                    if message["type"] == "corrected":
                        got.append(message)
            return ready, got

    ready, corrected = asyncio.run(run())
    assert ready["correction"] is True
    assert [m["frame"] for m in corrected] == list(range(len(records)))
    assert all(len(m["joints"]) == 20 for m in corrected)
    lost = corrected[10]
    assert 7 in lost["reconstructed"]
    assert lost["joints"][7] != [0.0, 0.0, 0.0]


@pytest.mark.slow
def test_a_correction_job_returns_jsonl_and_bvh(
    correction_model: Path, sample_library: tuple[Path, Path], tmp_path: Path
) -> None:
    import shutil

    from motion.formats import read_motion

    shutil.copytree(sample_library[1], tmp_path / "index")
    recording = tmp_path / "take.jsonl"
    lines = [json.dumps({"format": "kinect-jsonl", "version": 1, "fps": 30.0})]
    lines += [json.dumps(r) for r in kinect_records(sample_library[0] / "kick_01.bvh")[:45]]
    recording.write_text("\n".join(lines) + "\n")
    server = ServerProcess(
        tmp_path,
        tmp_path / "index",
        process_env(tmp_path, MOCAP_CORRECTION_MODEL=str(correction_model)),
    )
    server.start()
    try:
        with server.client() as client:
            stored = client.post(
                "/v1/uploads", files=[("files", ("take.jsonl", recording.read_bytes()))]
            )
            job = client.post("/v1/jobs/correction", json={"upload": stored.json()["files"][0]})
            assert job.status_code == 201, job.text
            (done,) = wait_for_jobs(client, [job.json()["job"]["id"]])
            assert done["status"] == "succeeded", done
            names = set(done["result_files"])
            assert {"take.corrected.jsonl", "take.corrected.bvh", "report.json"} <= names
            jsonl = client.get(
                f"/v1/jobs/{done['id']}/result", params={"file": "take.corrected.jsonl"}
            )
            bvh = client.get(f"/v1/jobs/{done['id']}/result", params={"file": "take.corrected.bvh"})
            bad = client.post("/v1/jobs/correction", json={"upload": "../etc/passwd"})
    finally:
        server.stop()
    assert bad.status_code == 422
    corrected = read_motion(jsonl.content, name="c.jsonl")
    assert corrected.n_frames == 45
    assert read_motion(bvh.content, name="c.bvh").n_frames == 45


@pytest.mark.slow
def test_an_uploaded_model_corrects_a_recording_in_a_job(
    correction_model: Path, sample_library: tuple[Path, Path], tmp_path: Path
) -> None:
    """Issue 15: a correction model goes through ``POST /v1/uploads`` (checked, with its own
    size limit) and the ``correction`` kind's ``model`` names it: no MOCAP_CORRECTION_MODEL."""
    import numpy as np

    from motion.formats import read_motion

    recording = tmp_path / "take.jsonl"
    lines = [json.dumps({"format": "kinect-jsonl", "version": 1, "fps": 30.0})]
    lines += [json.dumps(r) for r in kinect_records(sample_library[0] / "kick_01.bvh")[:30]]
    recording.write_text("\n".join(lines) + "\n")
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, meta=np.array(json.dumps({"format": "someone-elses", "version": 1})))
    headless = tmp_path / "headless.npz"
    np.savez(headless, weights=np.zeros(3))
    limit = max(1024, correction_model.stat().st_size + 4096)
    root = tmp_path / "server"
    root.mkdir()
    with (
        serving(sample_library, root, local_worker=True, max_model_upload_bytes=limit) as server,
        server.client("jobs") as client,
    ):
        stored = client.post(
            "/v1/uploads",
            files=[
                ("files", ("take.jsonl", recording.read_bytes())),
                ("files", ("correction.npz", correction_model.read_bytes())),
            ],
        )
        assert stored.status_code == 201, stored.text
        take, model = stored.json()["files"]
        assert model.endswith("/correction.npz")
        refused = {
            name: client.post("/v1/uploads", files=[("files", (name, data))])
            for name, data in [
                ("junk.npz", b"not a zip at all"),
                ("foreign.npz", foreign.read_bytes()),
                ("headless.npz", headless.read_bytes()),
                ("huge.npz", b"0" * (limit + 1)),
                ("model.pkl", correction_model.read_bytes()),
            ]
        }
        job = client.post("/v1/jobs/correction", json={"upload": take, "model": model})
        assert job.status_code == 201, job.text
        (done,) = wait_for_jobs(client, [job.json()["job"]["id"]], timeout=600)
        assert done["status"] == "succeeded", done
        jsonl = client.get(f"/v1/jobs/{done['id']}/result", params={"file": "take.corrected.jsonl"})
        wrong = client.post("/v1/jobs/correction", json={"upload": take, "model": take})
        (failed,) = wait_for_jobs(client, [wrong.json()["job"]["id"]], timeout=600)
    for name in ("junk.npz", "foreign.npz", "headless.npz"):
        assert refused[name].status_code == 422, (name, refused[name].text)
        assert refused[name].json()["error"] == "ModelUpload"
        assert name in refused[name].json()["detail"]
    assert "someone-elses" in refused["foreign.npz"].json()["detail"]
    assert refused["huge.npz"].status_code == 413
    assert "MOCAP_MAX_MODEL_UPLOAD_BYTES" in refused["huge.npz"].json()["detail"]
    assert refused["model.pkl"].status_code == 400
    assert read_motion(jsonl.content, name="c.jsonl").n_frames == 30
    assert failed["status"] in {"failed", "dead"}  # a recording is no model
