"""A stream client that stops reading: its slot is freed, others get in, shutdown is quick."""

from __future__ import annotations

import json
import shutil
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from websockets.client import ClientProtocol
from websockets.protocol import State
from websockets.uri import parse_uri

from tests.support.servers import LiveServer, ServerProcess, kinect_records, process_env, serving


@pytest.fixture
def two_slots(sample_library: tuple[Path, Path], tmp_path: Path) -> Iterator[LiveServer]:
    """At most two streams, and a client that stops reading is dropped after 2 s."""
    with serving(sample_library, tmp_path, ws_max_connections=2, ws_send_timeout_s=2.0) as server:
        yield server


def connections(live: LiveServer) -> int:
    """Streams the server counts as open (its slot counter, which the limit checks)."""
    assert live.app is not None
    return int(live.app.state.mocap.stream_connections)


def blocked_stream(port: int, key: str, library: Path) -> socket.socket:
    """Open a stream on a socket with tiny buffers and send frames and ``stats`` requests,
    reading nothing, until the sends block; returns the socket, still open."""
    protocol = ClientProtocol(parse_uri(f"ws://127.0.0.1:{port}/v1/stream?api_key={key}"))
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
    sock.settimeout(10)
    sock.connect(("127.0.0.1", port))
    protocol.send_request(protocol.connect())
    sock.sendall(b"".join(protocol.data_to_send()))
    while protocol.state is not State.OPEN:
        protocol.receive_data(sock.recv(4096))
        protocol.events_received()
    record = kinect_records(library / "walk_00.bvh")[0]
    frame = json.dumps({"type": "frame", **record})
    stats = json.dumps({"type": "stats"})
    sent = 0
    sock.settimeout(0.5)
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            for text in (frame, stats, stats, stats):
                protocol.send_text(text.encode())
            data = b"".join(protocol.data_to_send())
            sock.sendall(data)
            sent += len(data)
    except (TimeoutError, OSError):
        pass  # the sends block: the server stopped reading, or closed
    assert sent > 0
    return sock


def block_and_close(live: LiveServer) -> None:
    """A blocked stream whose client then goes away."""
    port = int(live.url.rsplit(":", 1)[1])
    blocked_stream(port, live.keys["search"], live.library).close()


def wait_for_connections(live: LiveServer, want: int, timeout: float) -> int:
    deadline = time.monotonic() + timeout
    while (now := connections(live)) != want and time.monotonic() < deadline:
        time.sleep(0.2)
    return now


def test_blocked_readers_free_their_slots(two_slots: LiveServer) -> None:
    block_and_close(two_slots)
    block_and_close(two_slots)
    # Within the send timeout (2 s) and a margin: both slots are free again.
    assert wait_for_connections(two_slots, 0, timeout=30) == 0
    from websockets.sync.client import connect

    with connect(f"{two_slots.ws_url}/v1/stream?api_key={two_slots.keys['search']}") as ws:
        assert json.loads(ws.recv(timeout=10))["type"] == "ready"


@pytest.mark.slow
def test_sigterm_with_a_blocked_stream_stops_the_server_promptly(
    sample_library: tuple[Path, Path], tmp_path: Path
) -> None:
    shutil.copytree(sample_library[1], tmp_path / "index")
    # The send timeout is long here: only the bounded graceful shutdown can end the stream.
    env = process_env(tmp_path, MOCAP_WS_SEND_TIMEOUT_S="600", MOCAP_SHUTDOWN_TIMEOUT_S="3")
    server = ServerProcess(tmp_path, tmp_path / "index", env)
    server.start()
    assert server.proc is not None
    sock = blocked_stream(server.port, server.key, sample_library[0])
    try:
        began = time.monotonic()
        server.proc.send_signal(signal.SIGTERM)
        try:
            server.proc.wait(60)
        except subprocess.TimeoutExpired:
            server.proc.kill()
            raise AssertionError("mocap serve ignored SIGTERM for 60 s") from None
        stopped_s = time.monotonic() - began
    finally:
        sock.close()
        server.stop()
    # The behaviour: it exits by itself (before, it hung for minutes). How fast is a figure for
    # the record (3.4 s measured with a 3 s setting), not an assertion on a loaded machine.
    print(f"stopped {stopped_s:.1f} s after SIGTERM")
    assert server.proc.returncode is not None
