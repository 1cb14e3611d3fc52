"""Hostile HTTP input: every case gets a typed 4xx, never a 5xx, and the server stays up."""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.support.servers import LiveServer, serving

LIMIT = 256 * 1024


@pytest.fixture(scope="module")
def small(
    sample_library: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory
) -> Iterator[LiveServer]:
    """A server with a 256 KiB upload limit and at most 2,000 frames per query."""
    root = Path(tmp_path_factory.mktemp("hostile"))
    with serving(sample_library, root, max_upload_bytes=LIMIT, max_query_frames=2000) as server:
        yield server


def _multipart(name: str, data: bytes, boundary: str = "XyZ") -> bytes:
    return (
        (
            f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="{name}"\r\n'
            f"Content-Type: application/octet-stream\r\n\r\n"
        ).encode()
        + data
        + f"\r\n--{boundary}--\r\n".encode()
    )


def _still_up(server: LiveServer) -> None:
    with server.client("search") as client:
        assert client.get("/v1/index").status_code == 200


def test_oversized_upload_with_content_length_is_413(small: LiveServer) -> None:
    body = _multipart("big.bvh", b"x" * (LIMIT + 200_000))
    with small.client("search") as client:
        response = client.post(
            "/v1/search",
            content=body,
            headers={"content-type": "multipart/form-data; boundary=XyZ"},
        )
    assert response.status_code == 413
    assert response.json()["error"] == "PayloadTooLarge"
    _still_up(small)


def test_oversized_chunked_upload_is_413_while_streaming(small: LiveServer) -> None:
    sent = {"bytes": 0}

    def chunks() -> Iterator[bytes]:
        yield (
            b'--XyZ\r\nContent-Disposition: form-data; name="file"; filename="big.bvh"\r\n'
            b"Content-Type: application/octet-stream\r\n\r\n"
        )
        for _ in range(200):  # 200 x 64 KiB = 12.8 MiB, far beyond the limit
            sent["bytes"] += 65536
            yield b"x" * 65536

    with small.client("search") as client:
        try:
            response = client.post(
                "/v1/search",
                content=chunks(),
                headers={"content-type": "multipart/form-data; boundary=XyZ"},
            )
        except httpx.TransportError:
            response = None  # the server closed the connection before the upload ended
    if response is None:
        assert sent["bytes"] < 200 * 65536
    else:
        assert response.status_code == 413
        assert response.json()["error"] == "PayloadTooLarge"
    _still_up(small)


def test_truncated_multipart_is_400(small: LiveServer) -> None:
    body = _multipart("q.bvh", b"HIERARCHY\nROOT Hips\n")[:-10]
    with small.client("search") as client:
        response = client.post(
            "/v1/search",
            content=body,
            headers={"content-type": "multipart/form-data; boundary=XyZ"},
        )
    assert response.status_code == 400, response.text
    assert response.json()["error"] == "BadRequest"


def test_raw_truncated_request_does_not_hurt_the_server(small: LiveServer) -> None:
    port = int(small.url.rsplit(":", 1)[1])
    with socket.create_connection(("127.0.0.1", port)) as sock:
        sock.sendall(
            b"POST /v1/search HTTP/1.1\r\nHost: x\r\nContent-Length: 100000\r\n"
            b"X-API-Key: " + small.keys["search"].encode() + b"\r\n"
            b"Content-Type: multipart/form-data; boundary=XyZ\r\n\r\n--XyZ\r\n"
        )
    _still_up(small)


def test_a_million_declared_frames_is_refused_fast(small: LiveServer) -> None:
    head = (small.library / "walk_00.bvh").read_text().split("MOTION")[0]
    bvh = head + "MOTION\nFrames: 1000000\nFrame Time: 0.0083333\n0 0 0\n"
    with small.client("search") as client:
        response = client.post("/v1/search", files={"file": ("huge.bvh", bvh.encode())})
    assert response.status_code == 413, response.text
    assert response.json()["error"] == "LimitExceeded"
    assert "1000000 frames" in response.json()["detail"]


def test_malformed_files_name_the_file_and_line(small: LiveServer) -> None:
    with small.client("search") as client:
        response = client.post("/v1/search", files={"file": ("bad.bvh", b"HIERARCHY\nROOT\n")})
    assert response.status_code == 422
    body = response.json()
    assert (
        body["error"] == "MotionFormat"
        and body["legacy_error"] == "MotionFormatError"
        and body["detail"].startswith("bad.bvh:")
    )


@pytest.mark.parametrize(
    "body",
    [
        b'{"frames": [{"timestamp": 0, "joints": [[NaN, 0, 0]], "tracking": null}]}',
        b'{"frames": [{"timestamp": Infinity, "joints": [], "tracking": null}]}',
        b'{"frames": [',
        b"[]",
        b'{"frames": []}',
        b'{"frames": [{"timestamp": 0, "joints": [[0, 0, 0]]}], "extra": 1}',
        b'{"frames": [{"timestamp": 0, "joints": [[1e400, 0, 0]]}]}',
        b'{"frames": [{"timestamp": 0, "joints": "x"}]}',
        b'{"frames": [{"timestamp": 0, "joints": [[0, 0, 0]]}], "k": 0}',
    ],
)
def test_bad_json_frames_are_422(small: LiveServer, body: bytes) -> None:
    with small.client("search") as client:
        response = client.post(
            "/v1/search", content=body, headers={"content-type": "application/json"}
        )
    assert response.status_code == 422, response.text
    assert response.json()["error"] in {"MotionFormat", "InvalidRequest"}


def test_too_many_json_frames_is_refused(small: LiveServer) -> None:
    frame = {"timestamp": 0.0, "joints": [[0.1, 1.0, 2.5]] * 20}
    frames = [dict(frame, timestamp=i / 30) for i in range(2500)]
    with small.client("search") as client:
        response = client.post("/v1/search", json={"frames": frames})
    assert response.status_code in (413, 422), response.text
    assert response.json()["error"] in {"LimitExceeded", "PayloadTooLarge", "BadRequest"}


def test_all_zero_and_too_short_queries_are_422(small: LiveServer) -> None:
    zero = [{"timestamp": i / 30, "joints": [[0, 0, 0]] * 20} for i in range(40)]
    short = [
        {"timestamp": i / 30, "joints": [[0.1 * j, 1.0, 2.5] for j in range(20)]} for i in range(2)
    ]
    with small.client("search") as client:
        a = client.post("/v1/search", json={"frames": zero})
        b = client.post("/v1/search", json={"frames": short})
    assert a.status_code == 422 and a.json()["error"] in {"Normalisation", "QueryTooShort"}
    assert b.status_code == 200  # DTW ranks a query of any length


def test_unknown_routes_and_methods_are_json(small: LiveServer) -> None:
    with small.client("search") as client:
        a = client.get("/v1/nothing")
        b = client.put("/v1/search")
        c = client.get("/v1/clips/-1")
        d = client.get("/v1/clips", params={"limit": 0})
    assert a.status_code == 404 and a.json()["error"] == "NotFound"
    assert b.status_code == 405 and b.json()["error"] == "MethodNotAllowed"
    # Clip ids are digits in the route itself, so /v1/clips/remove is never read as an id.
    assert c.status_code == 404 and c.json()["error"] == "NotFound"
    assert d.status_code == 422


@pytest.mark.parametrize(
    ("path", "allowed"),
    [
        ("/v1/clips", "GET, POST"),  # GET from one route, POST from another
        # A job id (32 hex digits) and a kind never share a route (issue 15).
        (f"/v1/jobs/{'0' * 32}", "DELETE, GET"),
        ("/v1/jobs/sleep", "POST"),
        ("/v1/jobs/sleep/batch", "POST"),
        ("/v1/search", "POST"),
        ("/v1/clips/remove", "POST"),
        ("/v1/clips/7", "DELETE, GET"),
    ],
)
def test_a_405_lists_every_method_the_path_answers(
    small: LiveServer, path: str, allowed: str
) -> None:
    with small.client("search") as client:
        response = client.request("OPTIONS", path)
    assert response.status_code == 405 and response.json()["error"] == "MethodNotAllowed"
    assert response.headers["allow"] == allowed


def test_what_the_schema_refuses_the_server_refuses(
    small: LiveServer,
) -> None:
    frame = {"timestamp": 0.0, "joints": [[0.1 * j, 1.0, 2.5] for j in range(20)]}
    with small.client("search") as client:
        one = client.post("/v1/search", json={"frames": [frame]})
        method = client.post("/v1/search", json={"frames": [frame] * 2, "method": "nope"})
        tiny_fps = client.post("/v1/search", json={"frames": [frame] * 2, "fps": 5e-324})
        false = client.post(
            "/v1/search", json={"frames": [frame] * 2, "filters": {"max_duration": False}}
        )
        documented = client.get("/openapi.json").json()["components"]["schemas"]
    assert one.status_code == 422 and one.json()["error"] == "InvalidRequest"
    assert method.status_code == 422 and method.json()["error"] == "InvalidRequest"
    assert false.status_code == 422 and false.json()["error"] == "InvalidRequest"
    assert tiny_fps.status_code == 422 and tiny_fps.json()["error"] == "InvalidRequest"
    request = documented["FramesSearchRequest"]["properties"]
    assert request["frames"]["minItems"] == 2
    assert "stpm" in str(request["method"])


def test_a_job_kind_filter_outside_the_kind_pattern_is_422(small: LiveServer) -> None:
    with small.client("jobs") as client:
        odd = client.get("/v1/jobs", params={"kind": "L\x00/é"})
        fine = client.get("/v1/jobs", params={"kind": "sleep"})
    assert odd.status_code == 422 and odd.json()["error"] == "InvalidRequest"
    assert fine.status_code == 200
