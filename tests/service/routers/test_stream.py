"""The websocket stream: capture by clap, manual capture, msgpack, limits, floods."""

from __future__ import annotations

import asyncio
import json
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest
from websockets.asyncio.client import ClientConnection, connect
from websockets.client import ClientProtocol
from websockets.exceptions import ConnectionClosed
from websockets.frames import Frame, Opcode
from websockets.protocol import State
from websockets.uri import parse_uri

from motion.gestures import synthesise_clap
from tests.support.servers import LiveServer, kinect_records, serving


def clap_records(pose: list[list[float]], start: float, fps: float = 30.0) -> list[dict[str, Any]]:
    frames = synthesise_clap(np.asarray(pose), fps, lead_s=1.2, tail_s=1.2)
    return [
        {"timestamp": round(start + i / fps, 6), "joints": f.round(5).tolist(), "tracking": None}
        for i, f in enumerate(frames)
    ]


def bracketed(path: Path) -> list[dict[str, Any]]:
    """A clip with a clap before and after it, timestamps continuous (a capture by clap)."""
    body = kinect_records(path)
    before = clap_records(body[0]["joints"], 0.0)
    t0 = before[-1]["timestamp"] + 1 / 30
    body = [dict(r, timestamp=round(t0 + r["timestamp"], 6)) for r in body]
    after = clap_records(body[-1]["joints"], body[-1]["timestamp"] + 1 / 30)
    return before + body + after


async def _receive_until(ws: ClientConnection, kind: str, timeout: float = 20) -> list[Any]:
    got: list[Any] = []
    async with asyncio.timeout(timeout):
        while True:
            raw = await ws.recv()
            message = msgpack.unpackb(raw) if isinstance(raw, bytes) else json.loads(raw)
            got.append(message)
            if message["type"] == kind:
                return got


async def _send_frames(
    ws: ClientConnection,
    records: list[dict[str, Any]],
    *,
    binary: bool = False,
    pause: float = 0.002,
) -> None:
    for record in records:
        message = {"type": "frame", **record}
        await ws.send(msgpack.packb(message) if binary else json.dumps(message))
        await asyncio.sleep(pause)


def _url(live: LiveServer, scope: str = "search") -> str:
    return f"{live.ws_url}/v1/stream?api_key={live.keys[scope]}"


def test_capture_by_clap_sends_gestures_then_results(live: LiveServer) -> None:
    records = bracketed(live.library / "squat_02.bvh")

    async def run() -> list[Any]:
        async with connect(_url(live)) as ws:
            ready = json.loads(await ws.recv())
            assert ready["type"] == "ready" and ready["protocol"] == 1
            sender = asyncio.create_task(_send_frames(ws, records))
            got = await _receive_until(ws, "results")
            await sender
            return got

    got = asyncio.run(run())
    kinds = [m["type"] for m in got]
    claps = [m for m in got if m["type"] == "gesture" and m["name"] == "clap"]
    assert len(claps) == 2, kinds
    captures = [m for m in got if m["type"] == "capture"]
    assert [c["state"] for c in captures] == ["started", "stopped"]
    assert captures[1]["reason"] == "clap"
    assert not [m for m in got if m["type"] in ("error", "warning")]
    results = got[-1]
    assert results["results"][0]["label"] == "squat"
    assert results["query"]["reason"] == "clap"


def test_manual_capture_with_msgpack(live: LiveServer) -> None:
    records = kinect_records(live.library / "jump_01.bvh")

    async def run() -> list[Any]:
        async with connect(_url(live)) as ws:
            await ws.recv()
            await ws.send(msgpack.packb({"type": "search", "k": 3}))
            await ws.send(msgpack.packb({"type": "capture", "action": "start"}))
            await _send_frames(ws, records, binary=True)
            await ws.send(msgpack.packb({"type": "capture", "action": "stop"}))
            return await _receive_until(ws, "results")

    got = asyncio.run(run())
    results = got[-1]
    assert len(results["results"]) == 3 and results["results"][0]["label"] == "jump"
    stopped = next(m for m in got if m["type"] == "capture" and m["state"] == "stopped")
    assert stopped["frames"] == len(records) and stopped["reason"] == "client"


def test_a_search_message_sets_the_body_part(live: LiveServer) -> None:
    records = kinect_records(live.library / "clap_01.bvh")

    async def run() -> list[Any]:
        async with connect(_url(live)) as ws:
            await ws.recv()
            await ws.send(json.dumps({"type": "search", "body": "torso"}))
            await ws.send(json.dumps({"type": "search", "body": {"HandRight": 3}}))
            await ws.send(json.dumps({"type": "search", "k": 2, "body": "arms"}))
            await ws.send(json.dumps({"type": "capture", "action": "start"}))
            await _send_frames(ws, records)
            await ws.send(json.dumps({"type": "capture", "action": "stop"}))
            return await _receive_until(ws, "results")

    got = asyncio.run(run())
    errors = [m for m in got if m["type"] == "error"]
    assert [e["error"] for e in errors] == ["UnknownBodyPart", "BodyWeight"]
    settings = [m for m in got if m["type"] == "search"]
    assert settings == [
        {"type": "search", "k": 2, "method": None, "body": "arms", "subsequence": False}
    ]
    results = got[-1]
    assert results["query"]["body"]["name"] == "arms"
    assert len(results["results"]) == 2 and results["results"][0]["label"] == "clap"


def test_a_hello_message_sets_the_body_part(live: LiveServer) -> None:
    records = kinect_records(live.library / "clap_01.bvh")

    async def run() -> list[Any]:
        async with connect(_url(live)) as ws:
            await ws.recv()
            await ws.send(json.dumps({"type": "hello", "fps": 25, "body": "torso"}))
            await ws.send(json.dumps({"type": "hello", "body": {"Tail": 1}}))
            await ws.send(msgpack.packb({"type": "hello", "body": {"HandRight": 3}}))
            await ws.send(json.dumps({"type": "hello", "body": "HandRight=0"}))
            await ws.send(json.dumps({"type": "hello", "fps": 30, "body": "arms"}))
            await ws.send(json.dumps({"type": "search", "k": 2}))
            await ws.send(json.dumps({"type": "capture", "action": "start"}))
            await _send_frames(ws, records)
            await ws.send(json.dumps({"type": "capture", "action": "stop"}))
            return await _receive_until(ws, "results")

    got = asyncio.run(run())
    errors = [m for m in got if m["type"] == "error"]
    assert [e["error"] for e in errors] == [
        "UnknownBodyPart",
        "UnknownJoint",
        "BodyWeight",
        "EmptyBody",
    ]
    assert all(e["detail"] for e in errors)
    hellos = [m for m in got if m["type"] == "hello"]
    # A bad body changes nothing (the first hello's fps of 25 was not applied either).
    assert hellos == [
        {
            "type": "hello",
            "fps": 30.0,
            "skeleton": None,
            "floor": None,
            "body": "arms",
            "subsequence": False,
        }
    ]
    settings = [m for m in got if m["type"] == "search"]
    assert settings == [
        {"type": "search", "k": 2, "method": None, "body": "arms", "subsequence": False}
    ]
    results = got[-1]
    assert results["query"]["body"]["name"] == "arms"
    assert len(results["results"]) == 2 and results["results"][0]["label"] == "clap"


def test_bad_messages_get_errors_and_the_stream_goes_on(live: LiveServer) -> None:
    good = kinect_records(live.library / "wave_00.bvh")[:3]

    async def run() -> list[Any]:
        async with connect(_url(live)) as ws:
            await ws.recv()
            await ws.send("not json")
            await ws.send(json.dumps({"type": "frame", "timestamp": 0, "joints": [[1, 2]]}))
            await ws.send('{"type": "frame", "timestamp": 0, "joints": [[NaN, 0, 0]]}')
            await ws.send(json.dumps({"type": "dance"}))
            await ws.send(json.dumps([1, 2]))
            await ws.send(b"\xc1\xc1")
            await _send_frames(ws, good)
            await ws.send(json.dumps({"type": "capture", "action": "stop"}))
            return await _receive_until(ws, "warning")

    got = asyncio.run(run())
    errors = [m for m in got if m["type"] == "error"]
    assert len(errors) == 6
    assert {e["error"] for e in errors} >= {"BadMessage", "MotionFormat"}
    assert got[-1]["code"] == "not_capturing"


def test_oversize_message_closes_with_1009(live: LiveServer) -> None:
    async def run() -> int | None:
        async with connect(_url(live), max_size=None) as ws:
            await ws.recv()
            await ws.send("x" * (live.settings.ws_max_message_bytes + 10))
            with pytest.raises(ConnectionClosed) as info:
                while True:
                    await ws.recv()
            return info.value.rcvd.code if info.value.rcvd else None

    assert asyncio.run(run()) == 1009


@pytest.fixture(scope="module")
def tight(
    sample_library: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory
) -> Iterator[LiveServer]:
    """A server with a tiny frame queue and at most two streams."""
    root = Path(tmp_path_factory.mktemp("tight"))
    with serving(sample_library, root, ws_queue_frames=8, ws_max_connections=2) as server:
        yield server


def _flood(live: LiveServer, texts: list[str]) -> list[Any]:
    """Write every message in one burst (a sans-I/O websockets client on a raw socket), so the
    server finds them all buffered at once, then read replies until the search results."""
    protocol = ClientProtocol(parse_uri(_url(live)), max_size=None)
    port = int(live.url.rsplit(":", 1)[1])
    got: list[Any] = []
    with socket.create_connection(("127.0.0.1", port), timeout=60) as sock:
        protocol.send_request(protocol.connect())
        sock.sendall(b"".join(protocol.data_to_send()))
        pending: list[Any] = []
        while protocol.state is not State.OPEN:
            protocol.receive_data(sock.recv(65536))
            pending.extend(protocol.events_received())
        for text in texts:
            protocol.send_text(text.encode())
        burst = b"".join(protocol.data_to_send())
        sock.sendall(burst)
        while not got or got[-1]["type"] != "results":
            if not pending:
                data = sock.recv(65536)
                assert data, "the server closed the connection"
                protocol.receive_data(data)
                pending.extend(protocol.events_received())
            while pending:
                event = pending.pop(0)
                if isinstance(event, Frame) and event.opcode == Opcode.TEXT:
                    got.append(json.loads(event.data))
    return got


def test_a_flood_loses_no_frame_silently_and_the_server_stays_up(tight: LiveServer) -> None:
    record = kinect_records(tight.library / "walk_00.bvh")[0]
    frames = [json.dumps({"type": "frame", **dict(record, timestamp=i / 30)}) for i in range(1500)]
    start = json.dumps({"type": "capture", "action": "start"})
    stop = json.dumps({"type": "capture", "action": "stop"})
    got = _flood(tight, [start, *frames, stop])
    # Frames that found the 8-frame queue full were dropped and reported; here the server may
    # keep up with the whole burst. Either way every frame is accounted for.
    warnings = [m for m in got if m["type"] == "warning" and m["code"] == "frames_dropped"]
    dropped = sum(w["dropped"] for w in warnings)
    assert sum(w["dropped_during_capture"] for w in warnings) == dropped
    stopped = next(m for m in got if m["type"] == "capture" and m["state"] == "stopped")
    assert stopped["frames"] + dropped == len(frames)
    with tight.client("search") as client:
        assert client.get("/v1/index").status_code == 200


def test_connections_beyond_the_limit_are_refused_with_1013(tight: LiveServer) -> None:
    async def run() -> int | None:
        async with connect(_url(tight)) as a, connect(_url(tight)) as b:
            await a.recv()
            await b.recv()
            async with connect(_url(tight)) as c:
                with pytest.raises(ConnectionClosed) as info:
                    await c.recv()
                return info.value.rcvd.code if info.value.rcvd else None

    assert asyncio.run(run()) == 1013


def test_the_stream_searches_inside_clips_when_asked(live: LiveServer) -> None:
    records = kinect_records(live.library / "wave_01.bvh")

    async def run() -> list[Any]:
        async with connect(_url(live)) as ws:
            await ws.recv()
            await ws.send(json.dumps({"type": "hello", "subsequence": "yes"}))
            await ws.send(json.dumps({"type": "search", "method": "stpm", "subsequence": True}))
            await ws.send(json.dumps({"type": "hello", "subsequence": True}))
            await ws.send(json.dumps({"type": "search", "method": "bag-of-codes"}))
            await ws.send(json.dumps({"type": "search", "k": 3}))
            await ws.send(json.dumps({"type": "capture", "action": "start"}))
            await _send_frames(ws, records[: len(records) // 3])
            await ws.send(json.dumps({"type": "capture", "action": "stop"}))
            return await _receive_until(ws, "results")

    got = asyncio.run(run())
    errors = [m["error"] for m in got if m["type"] == "error"]
    assert errors == ["BadMessage", "SubsequenceMethod", "SubsequenceMethod"]
    hellos = [m for m in got if m["type"] == "hello"]
    assert [h["subsequence"] for h in hellos] == [True]
    settings = [m for m in got if m["type"] == "search"]
    assert settings == [
        {"type": "search", "k": 3, "method": None, "body": "whole", "subsequence": True}
    ]
    results = got[-1]
    assert results["query"]["subsequence"] is True and len(results["results"]) == 3
    for hit in results["results"]:
        assert 0.0 <= hit["start_s"] < hit["end_s"] <= hit["duration_s"] + 1e-6
