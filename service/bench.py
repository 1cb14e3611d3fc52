"""``mocap bench server``: the server's latency, throughput and stream costs, measured for real.

A sample library is generated, indexed and grown to N clips (perturbed copies, as ``mocap bench
query`` does); ``mocap serve`` runs in a subprocess on a free loopback port; then

1. the in-process baseline: read + search of each query file, no HTTP (the same process as the
   clients below, so the ratio shows what HTTP adds);
2. ``POST /v1/search`` with BVH uploads of a few seconds, one request at a time: p50 and p99;
3. ``concurrency`` clients posting as fast as they can for ``duration_s``: errors, throughput;
4. a websocket stream at 30 frames/s: the server's own time per frame (its ``stats`` reply);
5. a websocket client that sends at 30 frames/s but reads one message a second, with posture
   correction on (every frame is answered): the server process's resident memory over time.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import numpy as np

from indexer.bench_query import grow_bundle
from indexer.library_build import build_index
from indexer.library_index import LibraryIndex, load_clip, read_labels
from mocap_common.settings import Settings
from motion.pipeline import read_normalised
from motion.sample_data import generate_library
from service.api_keys import create_key
from service.app import prepare_database
from service.search import query_limits, search_upload

Progress = Callable[[str], None]


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _percentiles(values: list[float]) -> dict[str, float]:
    arr = np.asarray(values, dtype=np.float64)
    return {
        "p50_ms": round(float(np.percentile(arr, 50)), 2),
        "p99_ms": round(float(np.percentile(arr, 99)), 2),
        "mean_ms": round(float(arr.mean()), 2),
        "n": int(arr.size),
    }


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def kinect_records(path: Path) -> list[dict[str, Any]]:
    """A clip as Kinect frame records (camera-space metres, 2.5 m in front of the sensor)."""
    motion = read_normalised(path, mode="clip")
    metres = motion.world_positions / 100.0 * np.array([-1.0, 1.0, -1.0]) + [0.0, 0.0, 2.5]
    step = max(1, round(motion.fps / 30.0))
    return [
        {"timestamp": i / 30.0, "joints": f.round(4).tolist(), "tracking": None}
        for i, f in enumerate(metres[::step])
    ]


class _Server:
    def __init__(self, work: Path, index: Path, correction_model: Path | None) -> None:
        self.port = _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        env = dict(os.environ)
        env.update(
            {
                "MOCAP_DATABASE_URL": f"sqlite:///{work / 'mocap.db'}",
                "MOCAP_DATA_DIR": str(work / "data"),
                "MOCAP_RATE_LIMIT_PER_MINUTE": "1e9",
                "MOCAP_RATE_LIMIT_BURST": "1000000000",
                "MOCAP_LOCAL_WORKER": "false",
                "MOCAP_WS_MAX_CONNECTIONS": "256",
            }
        )
        if correction_model is not None:
            env["MOCAP_CORRECTION_MODEL"] = str(correction_model)
        engine = prepare_database(env["MOCAP_DATABASE_URL"])
        self.key = create_key(engine=engine, name="bench", scopes=["search", "admin"])[1]
        engine.dispose()
        self.process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "mocap_cli",
                "serve",
                "--index",
                str(index),
                "--port",
                str(self.port),
                "--log-level",
                "warning",
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(f"{self.url}/readyz", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if self.process.poll() is not None or time.monotonic() > deadline:
                err = self.process.stderr.read().decode() if self.process.stderr else ""
                raise RuntimeError(f"the server did not start: {err[-2000:]}")
            time.sleep(0.2)

    def stop(self) -> None:
        self.process.terminate()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()


def _baseline(index: Path, bodies: list[tuple[str, bytes]], rounds: int) -> dict[str, float]:
    """What the server does for one upload, called directly: read, normalise, search."""
    times = []
    limits = query_limits(Settings())
    with LibraryIndex(index) as library:
        for i in range(rounds + 5):
            name, data = bodies[i % len(bodies)]
            start = time.perf_counter()
            search_upload(
                index=library,
                data=data,
                filename=name,
                k=20,
                method=None,
                filters=None,
                limits=limits,
            )
            if i >= 5:
                times.append((time.perf_counter() - start) * 1e3)
    return _percentiles(times)


def _sequential(server: _Server, bodies: list[tuple[str, bytes]], rounds: int) -> dict[str, float]:
    times = []
    headers = {"X-API-Key": server.key}
    with httpx.Client(base_url=server.url, headers=headers, timeout=30) as client:
        for i in range(rounds + 5):
            name, data = bodies[i % len(bodies)]
            start = time.perf_counter()
            response = client.post("/v1/search", params={"k": 20}, files={"file": (name, data)})
            elapsed = (time.perf_counter() - start) * 1e3
            response.raise_for_status()
            if i >= 5:
                times.append(elapsed)
    return _percentiles(times)


async def _load(
    server: _Server, bodies: list[tuple[str, bytes]], clients: int, seconds: float
) -> dict[str, Any]:
    times: list[float] = []
    errors: dict[str, int] = {}
    limits = httpx.Limits(max_connections=clients, max_keepalive_connections=clients)
    headers = {"X-API-Key": server.key}
    async with httpx.AsyncClient(
        base_url=server.url, headers=headers, timeout=60, limits=limits
    ) as client:
        end = time.perf_counter() + seconds

        async def one(worker: int) -> None:
            i = worker
            while time.perf_counter() < end:
                name, data = bodies[i % len(bodies)]
                i += clients
                start = time.perf_counter()
                try:
                    r = await client.post(
                        "/v1/search", params={"k": 20}, files={"file": (name, data)}
                    )
                    if r.status_code != 200:
                        errors[str(r.status_code)] = errors.get(str(r.status_code), 0) + 1
                        continue
                except httpx.HTTPError as exc:
                    errors[type(exc).__name__] = errors.get(type(exc).__name__, 0) + 1
                    continue
                times.append((time.perf_counter() - start) * 1e3)

        started = time.perf_counter()
        await asyncio.gather(*(one(w) for w in range(clients)))
        wall = time.perf_counter() - started
    return {
        "clients": clients,
        "seconds": round(wall, 1),
        "requests": len(times) + sum(errors.values()),
        "errors": errors,
        "throughput_rps": round(len(times) / wall, 1),
        "latency": _percentiles(times) if times else None,
    }


async def _stream(server: _Server, records: list[dict[str, Any]], seconds: float) -> dict[str, Any]:
    from websockets.asyncio.client import connect

    url = f"ws://127.0.0.1:{server.port}/v1/stream?api_key={server.key}"
    n = int(seconds * 30)
    async with connect(url) as ws:
        json.loads(await ws.recv())
        replies = 0

        async def drain() -> None:
            nonlocal replies
            async for _ in ws:
                replies += 1

        reader = asyncio.create_task(drain())
        start = time.perf_counter()
        for i in range(n):
            frame = dict(records[i % len(records)], timestamp=i / 30.0)
            await ws.send(json.dumps({"type": "frame", **frame}))
            await asyncio.sleep(max(0.0, start + (i + 1) / 30.0 - time.perf_counter()))
        reader.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await reader
        await ws.send(json.dumps({"type": "stats"}))
        async with asyncio.timeout(10):
            while True:
                message = json.loads(await ws.recv())
                if message["type"] == "stats":
                    return {"frames": n, "server": message, "replies_read": replies}


async def _slow_reader(
    server: _Server, records: list[dict[str, Any]], seconds: float
) -> dict[str, Any]:
    from websockets.asyncio.client import connect

    url = f"ws://127.0.0.1:{server.port}/v1/stream?api_key={server.key}"
    rss: list[tuple[float, float]] = []
    async with connect(url, max_queue=4) as ws:
        json.loads(await ws.recv())
        read = 0

        async def slow() -> None:
            nonlocal read
            while True:
                await ws.recv()
                read += 1
                await asyncio.sleep(1.0)

        reader = asyncio.create_task(slow())
        start = time.perf_counter()
        n = int(seconds * 30)
        for i in range(n):
            frame = dict(records[i % len(records)], timestamp=i / 30.0)
            await ws.send(json.dumps({"type": "frame", **frame}))
            if i % 30 == 0:
                rss.append((time.perf_counter() - start, _rss_mb(server.process.pid)))
            await asyncio.sleep(max(0.0, start + (i + 1) / 30.0 - time.perf_counter()))
        reader.cancel()
    t = np.array([x for x, _ in rss])
    mb = np.array([y for _, y in rss])
    half = len(mb) // 2
    slope = float(np.polyfit(t[half:], mb[half:], 1)[0] * 60) if half >= 2 else float("nan")
    return {
        "frames_sent": n,
        "messages_read": read,
        "rss_mb_first": round(float(mb[0]), 1),
        "rss_mb_last": round(float(mb[-1]), 1),
        "rss_mb_max": round(float(mb.max()), 1),
        "rss_mb_per_min_second_half": round(slope, 2),
    }


def bench_server(
    *,
    n_clips: int = 3000,
    requests: int = 300,
    clients: int = 50,
    duration_s: float = 60.0,
    ws_seconds: float = 20.0,
    slow_seconds: float = 60.0,
    correction_model: Path | None = None,
    seed: int = 0,
    say: Progress = print,
) -> dict[str, Any]:
    """Run every measurement; returns the JSON-able report."""
    with tempfile.TemporaryDirectory(prefix="mocap-bench-server-") as tmp:
        work = Path(tmp)
        say("generating and indexing the sample library")
        generate_library(work / "lib", clips_per_class=6, seed=seed)
        labels = read_labels(work / "lib" / "labels.csv", "label")
        build_index([work / "lib"], work / "base", labels=labels, progress=False)
        say(f"growing the library to {n_clips} clips")
        with LibraryIndex(work / "base") as base:
            grow_bundle(base, work / "index", n_clips, seed, progress=False)
        queries = sorted((work / "lib").glob("*.bvh"))
        bodies = [(p.name, p.read_bytes()) for p in queries]
        durations = [load_clip(p).frames / load_clip(p).fps for p in queries[:8]]
        records = kinect_records(work / "lib" / "walk_00.bvh")
        report: dict[str, Any] = {
            "machine": {"cores": os.cpu_count()},
            "load_average_at_start": [round(x, 2) for x in os.getloadavg()],
            "library_clips": n_clips,
            "query_files": len(queries),
            "query_seconds_median": round(float(np.median(durations)), 2),
        }
        say("baseline: read + search in process")
        report["in_process"] = _baseline(work / "index", bodies, requests)
        server = _Server(work, work / "index", correction_model)
        try:
            say("POST /v1/search, one at a time")
            report["http_sequential"] = _sequential(server, bodies, requests)
            report["http_over_in_process_p50"] = round(
                report["http_sequential"]["p50_ms"] / report["in_process"]["p50_ms"], 2
            )
            say(f"{clients} concurrent clients for {duration_s:g} s")
            report["http_concurrent"] = asyncio.run(_load(server, bodies, clients, duration_s))
            say(f"websocket at 30 frames/s for {ws_seconds:g} s")
            report["stream_30fps"] = asyncio.run(_stream(server, records, ws_seconds))
            report["stream_30fps"]["correction"] = correction_model is not None
            if slow_seconds > 0:
                say(f"slow reader (1 message/s) for {slow_seconds:g} s")
                report["slow_reader"] = asyncio.run(_slow_reader(server, records, slow_seconds))
                report["slow_reader"]["correction"] = correction_model is not None
        finally:
            server.stop()
    return report
