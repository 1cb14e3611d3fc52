"""The logging policy: a key given as ``?api_key=`` never reaches the server's log."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import httpx
from websockets.sync.client import connect

from tests.support.servers import ServerProcess, process_env


def test_redact_replaces_only_secret_values() -> None:
    from service.log_redaction import redact

    line = '127.0.0.1:5 - "WebSocket /v1/stream?api_key=mk_abc.def&k=5" [accepted]'
    assert redact(line) == '127.0.0.1:5 - "WebSocket /v1/stream?api_key=REDACTED&k=5" [accepted]'
    assert redact("GET /v1/clips?token=s3cret HTTP/1.1") == "GET /v1/clips?token=REDACTED HTTP/1.1"
    assert redact("GET /v1/clips?label=walk") == "GET /v1/clips?label=walk"


def test_the_access_log_never_shows_the_key(
    sample_library: tuple[Path, Path], tmp_path: Path
) -> None:
    shutil.copytree(sample_library[1], tmp_path / "index")
    server = ServerProcess(tmp_path, tmp_path / "index", process_env(tmp_path))
    log = tmp_path / "server.log"
    server.start(log_level="info", log=log)
    try:
        with connect(f"ws://127.0.0.1:{server.port}/v1/stream?api_key={server.key}") as ws:
            assert json.loads(ws.recv(timeout=20))["type"] == "ready"
        response = httpx.get(f"{server.url}/v1/index", params={"api_key": server.key}, timeout=20)
        assert response.status_code == 401  # REST takes the header only
    finally:
        server.stop()
    text = log.read_text()
    assert "/v1/stream?api_key=REDACTED" in text and "/v1/index?api_key=REDACTED" in text
    secret = server.key.split(".", 1)[1]
    assert server.key not in text and secret not in text
