"""A real uvicorn server on a free loopback port, over a generated sample library."""

from __future__ import annotations

import shutil
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
import uvicorn

from indexer.library_index import build_index, read_labels
from motion.pipeline import read_normalised
from motion.sample_data import generate_library
from service.api_keys import create_key
from service.app import create_app, prepare_database
from service.settings import Settings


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


@pytest.fixture(scope="session")
def sample_library(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Generated clips (4 per class) and an index bundle built over them."""
    root = Path(tmp_path_factory.mktemp("service-lib"))
    generate_library(root / "lib", clips_per_class=4, seed=11)
    labels = read_labels(root / "lib" / "labels.csv", "label")
    build_index([root / "lib"], root / "index", labels=labels, progress=False)
    return root / "lib", root / "index"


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
    return Settings(**values)


@pytest.fixture(scope="module")
def live(
    sample_library: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory
) -> Iterator[LiveServer]:
    """A server over its own copy of the sample index (tests may add and remove clips)."""
    lib, index = sample_library
    root = Path(tmp_path_factory.mktemp("server"))
    shutil.copytree(index, root / "index")
    server = start_server(make_settings(root, root / "index"), lib)
    yield server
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
