"""Live servers for the tests: uvicorn in a thread or ``mocap serve`` as a process, on loopback."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import uvicorn

from mocap_common.settings import Settings, load_settings
from motion.pipeline import read_normalised
from service.api_keys import create_key
from service.app import create_app, prepare_database


@dataclass
class LiveServer:
    url: str
    ws_url: str
    settings: Settings
    library: Path
    keys: dict[str, str] = field(default_factory=dict)
    server: uvicorn.Server | None = None
    app: Any = None
    thread: threading.Thread | None = None

    def headers(self, scope: str = "all") -> dict[str, str]:
        return {"X-API-Key": self.keys[scope]}

    def client(self, scope: str = "all", **kwargs: Any) -> httpx.Client:
        return httpx.Client(base_url=self.url, headers=self.headers(scope), timeout=30, **kwargs)


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def start_server(settings: Settings, library: Path, **config: Any) -> LiveServer:
    """Start uvicorn in a thread, create one key per scope (and one with all), wait until up."""
    engine = prepare_database(settings.database_url)
    keys = {}
    for scope in ("search", "ingest", "jobs", "admin"):
        keys[scope] = create_key(engine=engine, name=f"test-{scope}", scopes=[scope])[1]
    keys["all"] = create_key(
        engine=engine, name="test-all", scopes=["search", "ingest", "jobs", "admin"]
    )[1]
    engine.dispose()
    app = create_app(settings)
    port = free_port()
    server = uvicorn.Server(
        uvicorn.Config(
            app,
            host="127.0.0.1",
            port=port,
            log_level="warning",
            ws_max_size=settings.ws_max_message_bytes,
            **config,
        )
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        if time.monotonic() > deadline or not thread.is_alive():
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.05)
    return LiveServer(
        url=f"http://127.0.0.1:{port}",
        ws_url=f"ws://127.0.0.1:{port}",
        settings=settings,
        library=library,
        keys=keys,
        server=server,
        app=app,
        thread=thread,
    )


def stop_server(live: LiveServer) -> None:
    assert live.server is not None
    live.server.should_exit = True
    if live.thread is not None:
        live.thread.join(timeout=15)


def make_settings(root: Path, index: Path, **overrides: Any) -> Settings:
    values: dict[str, Any] = {
        "index_dir": index,
        "database_url": f"sqlite:///{root / 'mocap.db'}",
        "data_dir": root / "data",
        "local_worker": False,
        "rate_limit_per_minute": 100_000.0,
        "rate_limit_burst": 10_000,
    }
    values.update(overrides)
    return load_settings(**values)


@contextmanager
def serving(
    sample_library: tuple[Path, Path], root: Path, **overrides: Any
) -> Iterator[LiveServer]:
    """A server over its own copy of the sample index in ``root``, with settings overridden."""
    lib, index = sample_library
    shutil.copytree(index, root / "index")
    server = start_server(make_settings(root, root / "index", **overrides), lib)
    try:
        yield server
    finally:
        stop_server(server)


def kinect_records(path: Path, *, offset_s: float = 0.0) -> list[dict[str, Any]]:
    """A library clip as Kinect frame records: camera-space metres, 2.5 m from the sensor."""
    motion = read_normalised(path, mode="clip")
    metres = motion.world_positions / 100.0
    metres = metres * np.array([-1.0, 1.0, -1.0]) + np.array([0.0, 0.0, 2.5])
    return [
        {
            "timestamp": round(offset_s + i / motion.fps, 6),
            "joints": frame.round(5).tolist(),
            "tracking": [2] * 20,
        }
        for i, frame in enumerate(metres)
    ]


TERMINAL = {"succeeded", "failed", "dead", "cancelled"}


class ServerProcess:
    def __init__(self, root: Path, index: Path, env: dict[str, str]) -> None:
        self.root = root
        self.index = index
        self.env = {**os.environ, **env}
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        engine = prepare_database(self.env["MOCAP_DATABASE_URL"])
        self.key = create_key(engine=engine, name="t", scopes=["search", "jobs", "admin"])[1]
        engine.dispose()
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self, *, log_level: str = "warning", log: Path | None = None) -> None:
        """Run ``mocap serve``; its output goes to ``log`` when given."""
        cmd = [sys.executable, "-m", "mocap_cli", "serve", "--index", str(self.index)]
        cmd += ["--port", str(self.port), "--log-level", log_level]
        out = log.open("wb") if log is not None else None
        self.proc = subprocess.Popen(
            cmd, env=self.env, cwd=self.root, stdout=out, stderr=subprocess.STDOUT if out else None
        )
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(f"{self.url}/healthz", timeout=1).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            assert self.proc.poll() is None and time.monotonic() < deadline, "server did not start"
            time.sleep(0.2)

    def stop(self, sig: int = signal.SIGTERM) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.url, headers={"X-API-Key": self.key}, timeout=30)


def wait_for_jobs(
    client: httpx.Client, ids: list[str], timeout: float = 120
) -> list[dict[str, Any]]:
    deadline = time.monotonic() + timeout
    while True:
        jobs = [client.get(f"/v1/jobs/{i}").json() for i in ids]
        if all(j["status"] in TERMINAL for j in jobs):
            return jobs
        assert time.monotonic() < deadline, jobs
        time.sleep(0.3)


def process_env(root: Path, **extra: str) -> dict[str, str]:
    return {
        "MOCAP_DATABASE_URL": f"sqlite:///{root / 'mocap.db'}",
        "MOCAP_DATA_DIR": str(root / "data"),
        "MOCAP_INDEX_DIR": str(root / "index"),
        "MOCAP_RATE_LIMIT_PER_MINUTE": "100000",
        "MOCAP_INDEX_RELOAD_S": "0.5",
        **extra,
    }
