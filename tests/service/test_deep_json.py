"""Deeply nested JSON on every entry point: a typed 4xx (an ``error`` on the stream), no 5xx."""

from __future__ import annotations

import asyncio
import json
from typing import Any

import msgpack
import pytest
from websockets.asyncio.client import connect

from tests.support.servers import LiveServer

DEEP_ARRAY = "[" * 1000 + "]" * 1000
DEEP_OBJECT = '{"a":' * 1000 + "1" + "}" * 1000


@pytest.mark.parametrize("body", [DEEP_ARRAY, DEEP_OBJECT], ids=["arrays", "objects"])
def test_deep_json_search_is_422_on_one_keep_alive_connection(live: LiveServer, body: str) -> None:
    with live.client("search") as client:
        for _ in range(3):  # the third such request used to find the connection reset
            response = client.post(
                "/v1/search", content=body, headers={"content-type": "application/json"}
            )
            assert response.status_code == 422, response.text
            assert response.json()["error"] == "MotionFormat"
            assert "nested 1000 levels deep" in response.json()["detail"]
        assert client.get("/v1/index").status_code == 200


@pytest.mark.parametrize(
    ("path", "scope"),
    [
        ("/v1/jobs/synthesis", "jobs"),
        ("/v1/jobs/synthesis/batch", "jobs"),
        ("/v1/clips/remove", "admin"),
    ],
)
def test_deep_json_bodies_of_pydantic_routes_are_422(
    live: LiveServer, path: str, scope: str
) -> None:
    with live.client(scope) as client:
        response = client.post(
            path, content=DEEP_ARRAY, headers={"content-type": "application/json"}
        )
    assert response.status_code == 422, response.text
    body = response.json()
    assert body["error"] == "InvalidRequest"
    assert body["detail"][0]["type"] == "json_invalid"


def test_deep_messages_on_the_stream_get_errors_and_it_goes_on(live: LiveServer) -> None:
    url = f"{live.ws_url}/v1/stream?api_key={live.keys['search']}"

    async def run() -> list[Any]:
        got = []
        async with connect(url) as ws:
            await ws.recv()  # ready
            await ws.send(DEEP_ARRAY)
            await ws.send(DEEP_OBJECT)
            await ws.send(msgpack.packb(json.loads("[" * 100 + "]" * 100)))
            await ws.send(json.dumps({"type": "stats"}))
            async with asyncio.timeout(20):
                while len(got) < 4:
                    raw = await ws.recv()
                    got.append(msgpack.unpackb(raw) if isinstance(raw, bytes) else json.loads(raw))
        return got

    got = asyncio.run(run())
    errors = [m for m in got if m["type"] == "error"]
    assert len(errors) == 3 and all("levels deep" in e["detail"] for e in errors), got
    assert got[-1]["type"] == "stats"
