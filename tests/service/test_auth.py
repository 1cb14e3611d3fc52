"""API keys: 401 without one, 403 with the wrong scope, revocation, rate limits (429)."""

from __future__ import annotations

import asyncio
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
import websockets
from websockets.exceptions import ConnectionClosed

from service.api_keys import KeyVerifier, create_key, list_keys, revoke_key
from service.app import prepare_database
from service.errors import BadRequestError, UnauthorisedError
from tests.support.servers import LiveServer, serving


def test_health_needs_no_key_but_everything_else_does(live: LiveServer) -> None:
    with httpx.Client(base_url=live.url) as client:
        assert client.get("/healthz").json() == {"status": "ok"}
        ready = client.get("/readyz").json()
        assert ready["status"] == "ready" and ready["checks"] == {"index": "ok", "database": "ok"}
        for method, path in [
            ("GET", "/v1/clips"),
            ("GET", "/v1/clips/1"),
            ("GET", "/v1/index"),
            ("POST", "/v1/search"),
            ("GET", "/metrics"),
        ]:
            response = client.request(method, path)
            assert response.status_code == 401, path
            assert response.json()["error"] == "Unauthorised"
        wrong = client.get("/v1/clips", headers={"X-API-Key": "mk_nothing.secret"})
        assert wrong.status_code == 401 and wrong.json()["detail"] == "unknown API key"


@pytest.mark.parametrize(
    ("method", "path", "scope"),
    [
        ("GET", "/v1/clips", "search"),
        ("POST", "/v1/clips/remove", "ingest"),
        ("POST", "/v1/index/reload", "admin"),
        ("GET", "/metrics", "admin"),
    ],
)
def test_wrong_scope_is_403(live: LiveServer, method: str, path: str, scope: str) -> None:
    other = "jobs"
    with live.client(other) as client:
        response = client.request(method, path, json={"ids": [1]})
    assert response.status_code == 403, response.text
    assert response.json()["error"] == "Forbidden" and scope in response.json()["detail"]


def test_metrics_with_an_admin_key(live: LiveServer) -> None:
    with live.client("search") as client:
        client.get("/v1/clips")
    with live.client("admin") as client:
        text = client.get("/metrics").text
    assert "mocap_http_request_seconds_bucket" in text
    assert 'route="/v1/clips"' in text
    assert "mocap_index_clips 32.0" in text


async def _close_code(url: str) -> int | None:
    async with websockets.connect(url) as ws:
        with pytest.raises(ConnectionClosed) as info:
            await ws.recv()
    return info.value.rcvd.code if info.value.rcvd is not None else None


def test_websocket_refuses_a_missing_or_wrong_key(live: LiveServer) -> None:
    assert asyncio.run(_close_code(f"{live.ws_url}/v1/stream")) == 4401
    wrong_scope = f"{live.ws_url}/v1/stream?api_key={live.keys['ingest']}"
    assert asyncio.run(_close_code(wrong_scope)) == 4403


def test_keys_are_stored_hashed_and_can_be_revoked(tmp_path: Path) -> None:
    engine = prepare_database(f"sqlite:///{tmp_path / 'k.db'}")
    key, token = create_key(engine=engine, name="tool", scopes=["search", "jobs"])
    assert token.startswith("mk_") and key.scopes == ("search", "jobs")
    raw = (tmp_path / "k.db").read_bytes()
    assert token.split(".")[1].encode() not in raw
    verifier = KeyVerifier(engine, cache_s=0.0)
    assert verifier.verify(token).id == key.id
    revoke_key(engine=engine, key_id=key.prefix)
    with pytest.raises(UnauthorisedError, match="revoked"):
        verifier.verify(token)
    assert list_keys(engine=engine) == []
    assert len(list_keys(engine=engine, include_revoked=True)) == 1
    with pytest.raises(BadRequestError, match="unknown scope"):
        create_key(engine=engine, name="x", scopes=["root"])


def test_keys_cli(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    mocap = [sys.executable, "-m", "mocap_cli"]
    created = subprocess.run(
        [*mocap, "keys", "create", "--name", "bridge", "--scope", "search", "--database-url", url],
        capture_output=True,
        text=True,
        check=True,
    )
    token = created.stdout.strip()
    assert token.startswith("mk_")
    listed = subprocess.run(
        [*mocap, "keys", "list", "--json", "--database-url", url],
        capture_output=True,
        text=True,
        check=True,
    )
    assert '"name": "bridge"' in listed.stdout and token not in listed.stdout
    key_id = token[3:].split(".")[0]
    subprocess.run([*mocap, "keys", "revoke", key_id, "--database-url", url], check=True)
    bad = subprocess.run(
        [*mocap, "keys", "create", "--name", "x", "--scope", "root", "--database-url", url],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "unknown scope" in bad.stderr


def test_rate_limit_per_key_is_429(sample_library: tuple[Path, Path], tmp_path: Path) -> None:
    with (
        serving(sample_library, tmp_path, rate_limit_per_minute=60.0, rate_limit_burst=3) as server,
        server.client("search") as client,
    ):
        codes = [client.get("/v1/clips", params={"limit": 1}).status_code for _ in range(5)]
        limited = client.get("/v1/clips")
    assert codes[:3] == [200, 200, 200] and codes[3:] == [429, 429]
    assert limited.json()["error"] == "RateLimited"
    assert int(limited.headers["Retry-After"]) >= 1
