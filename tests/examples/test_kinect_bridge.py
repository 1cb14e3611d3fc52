"""The Kinect bridge example against a tiny local websockets server that plays the service.

The fake server records every message with its arrival time, runs a
:class:`~motion.gestures.GestureRecogniser` on the frames, reports claps as gesture events and
answers ``results`` after the second clap, as the real ``/v1/stream`` does for a
capture-by-clap query.
"""

from __future__ import annotations

import asyncio
import io
import json
import sys
import time
from collections import Counter
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest
from websockets.asyncio.server import ServerConnection, serve

from examples.kinect_bridge import (
    CLAP_GAP_S,
    Recording,
    ReplayOptions,
    build_frames,
    load_recording,
    main,
    replay,
    with_api_key,
)
from motion import skeleton
from motion.clip import PointMotion
from motion.errors import MotionError
from motion.formats.kinect_jsonl import write_kinect_jsonl
from motion.formats.msr_action3d import MSR_JOINTS
from motion.gestures import GestureRecogniser, synthesise_clap
from motion.mapping import table_by_name
from tests.motion.gestures.performer import standing_pose

ROOT = Path(__file__).resolve().parents[2]
BRIDGE = ROOT / "examples" / "kinect_bridge.py"
JSONL_FRAMES, JSONL_FPS = 30, 30.0
MSR_FRAMES = 9


# --- recordings -------------------------------------------------------------------------------


def swaying(n: int, fps: float, start: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A standing performer swaying a little (2 cm at 0.5 Hz), and its timestamps."""
    t = start + np.arange(n) / fps
    frames = np.repeat(standing_pose()[None], n, axis=0)
    frames[:, :, 0] += 0.02 * np.sin(2 * np.pi * 0.5 * t)[:, None]
    return frames, t


@pytest.fixture
def jsonl_file(tmp_path: Path) -> Path:
    frames, t = swaying(JSONL_FRAMES, JSONL_FPS, start=12.0)  # any origin: replay starts at 0
    tracking = np.full(frames.shape[:2], 2, dtype=np.int8)
    tracking[5, skeleton.INDEX["FootLeft"]] = 0
    motion = PointMotion(
        names=list(skeleton.JOINTS),
        positions=frames,
        fps=JSONL_FPS,
        tracking=tracking,
        skeleton="kinect_v1",
        units="m",
        meta={"timestamps": t},
    )
    return write_kinect_jsonl(motion, tmp_path / "standing.jsonl")


@pytest.fixture
def msr_file(tmp_path: Path) -> Path:
    """An MSR Action3D file (MSR's joint order, x y z c rows, 15 fps)."""
    frames, _ = swaying(MSR_FRAMES, 15.0)
    table = table_by_name("msr_action3d")
    common_of = {alts[0][0]: name for name, alts in table.joints.items()}
    order = [skeleton.INDEX[common_of[m]] for m in MSR_JOINTS]
    rows = [f"{x:.6f} {y:.6f} {z:.6f} 1" for frame in frames for x, y, z in frame[order]]
    path = tmp_path / "a05_s01_e01_skeleton3D.txt"
    path.write_text("\n".join(rows) + "\n")
    return path


# --- a fake /v1/stream ------------------------------------------------------------------------


@dataclass
class FakeStream:
    """Records what arrives; emits gestures, capture state and results like the service."""

    fps: float = 30.0
    close_with: int | None = None
    send_results: bool = True
    correct: bool = False
    """Answer every frame with a ``corrected`` message, those before the results only after
    them (as a server whose corrector lags behind its search can)."""
    received: list[tuple[float, bool, dict[str, Any]]] = field(default_factory=list)
    paths: list[str] = field(default_factory=list)
    claps: int = 0

    async def handler(self, ws: ServerConnection) -> None:
        assert ws.request is not None
        self.paths.append(ws.request.path)
        recogniser = GestureRecogniser(self.fps)
        await ws.send(json.dumps({"type": "ready", "joints": 20, "correction": self.correct}))
        held: list[str] = []
        frames = 0
        async for data in ws:
            binary = isinstance(data, bytes)
            message = msgpack.unpackb(data) if binary else json.loads(data)
            self.received.append((time.monotonic(), binary, message))
            if self.close_with is not None:
                await ws.close(self.close_with, "policy")
                return
            if message["type"] != "frame":
                continue
            if self.correct:
                corrected = {"type": "corrected", "frame": frames, "joints": message["joints"]}
                frames += 1
                if self.claps < 2:
                    held.append(json.dumps(corrected))
                else:
                    await ws.send(json.dumps(corrected))
            for event in recogniser.update(
                np.asarray(message["joints"]), message["tracking"], message["timestamp"]
            ):
                await ws.send(json.dumps(event.to_message()))
                if event.name != "clap":
                    continue
                self.claps += 1
                state = "started" if self.claps == 1 else "stopped"
                await ws.send(json.dumps({"type": "capture", "state": state, "frames": 0}))
                if self.claps == 2 and self.send_results:
                    reply = {
                        "type": "results",
                        "hits": [{"clip": "x", "score": 1.0}],
                        "timings": {},
                    }
                    await ws.send(msgpack.packb(reply))  # binary: the bridge decodes both
                if self.claps == 2 and held:
                    await asyncio.sleep(0.3)
                    for text in held:
                        await ws.send(text)
                    held.clear()

    def frames(self) -> list[dict[str, Any]]:
        return [m for _, _, m in self.received if m["type"] == "frame"]

    def frame_times(self) -> list[float]:
        return [t for t, _, m in self.received if m["type"] == "frame"]


def with_server(stream: FakeStream, body: Callable[[str], Awaitable[Any]]) -> Any:
    async def go() -> Any:
        async with serve(stream.handler, "127.0.0.1", 0, max_queue=None) as server:
            port = next(iter(server.sockets)).getsockname()[1]
            return await body(f"ws://127.0.0.1:{port}/v1/stream")

    return asyncio.run(go())


def replay_to(
    stream: FakeStream, frames: list[dict[str, Any]], **options: Any
) -> tuple[int, list[dict[str, Any]], float]:
    """Replay through the fake server; returns status, printed messages, wall time."""
    out = io.StringIO()

    async def body(url: str) -> tuple[int, float]:
        start = time.monotonic()
        status = await replay(frames, ReplayOptions(url=url, **options), out)
        return status, time.monotonic() - start

    status, elapsed = with_server(stream, body)
    printed = [json.loads(line) for line in out.getvalue().splitlines()]
    return status, printed, elapsed


# --- tests ------------------------------------------------------------------------------------


def test_realtime_json_frames_arrive_in_order_at_the_recording_rate(jsonl_file: Path) -> None:
    rec = load_recording(jsonl_file)
    frames = build_frames([rec])
    stream = FakeStream()
    status, printed, _ = replay_to(stream, frames, api_key="secret key", drain_s=0.2)
    assert status == 0
    got = stream.frames()
    assert len(got) == JSONL_FRAMES
    np.testing.assert_allclose(
        [m["timestamp"] for m in got], np.arange(JSONL_FRAMES) / JSONL_FPS, atol=1e-6
    )
    np.testing.assert_allclose(np.array([m["joints"] for m in got]), rec.positions, atol=1e-9)
    assert got[5]["tracking"][skeleton.INDEX["FootLeft"]] == 0
    assert not any(binary for _, binary, _ in stream.received)
    duration = (JSONL_FRAMES - 1) / JSONL_FPS
    times = stream.frame_times()
    assert 0.8 * duration <= times[-1] - times[0] <= duration + 0.5
    assert stream.paths == ["/v1/stream?api_key=secret+key"]
    assert printed[0]["type"] == "ready"


def test_no_realtime_is_fast_and_speed_scales_the_pacing(jsonl_file: Path) -> None:
    frames = build_frames([load_recording(jsonl_file)])
    duration = (JSONL_FRAMES - 1) / JSONL_FPS
    fast = FakeStream()
    assert replay_to(fast, frames, realtime=False, drain_s=0.1)[0] == 0
    times = fast.frame_times()
    assert len(times) == JSONL_FRAMES and times[-1] - times[0] < 0.25 * duration
    double = FakeStream()
    assert replay_to(double, frames, speed=2.0, drain_s=0.1)[0] == 0
    times = double.frame_times()
    assert 0.8 * duration / 2 <= times[-1] - times[0] <= duration / 2 + 0.3


def test_msgpack_sends_the_same_dicts_as_binary(jsonl_file: Path, msr_file: Path) -> None:
    frames = build_frames([load_recording(jsonl_file), load_recording(msr_file)])
    stream = FakeStream()
    assert replay_to(stream, frames, use_msgpack=True, realtime=False, drain_s=0.1)[0] == 0
    assert all(binary for _, binary, _ in stream.received)
    assert stream.frames() == frames


def test_files_play_one_after_another_with_continuous_timestamps(
    jsonl_file: Path, msr_file: Path
) -> None:
    frames = build_frames([load_recording(jsonl_file), load_recording(msr_file)])
    assert len(frames) == JSONL_FRAMES + MSR_FRAMES
    stamps = np.array([m["timestamp"] for m in frames])
    np.testing.assert_allclose(np.diff(stamps[:JSONL_FRAMES]), 1 / JSONL_FPS, atol=1e-6)
    assert stamps[JSONL_FRAMES] - stamps[JSONL_FRAMES - 1] == pytest.approx(1 / JSONL_FPS, abs=1e-6)
    np.testing.assert_allclose(np.diff(stamps[JSONL_FRAMES:]), 1 / 15, atol=1e-6)
    # The MSR frames arrive in Kinect v1 order, in metres, like the JSON-lines ones.
    np.testing.assert_allclose(
        frames[JSONL_FRAMES]["joints"], swaying(MSR_FRAMES, 15.0)[0][0], atol=1e-5
    )


def test_clap_around_makes_a_capture_by_clap_query(jsonl_file: Path, msr_file: Path) -> None:
    frames = build_frames([load_recording(jsonl_file), load_recording(msr_file)], clap_around=True)
    stream = FakeStream()
    status, printed, _ = replay_to(stream, frames, realtime=False, until_results=True, timeout_s=10)
    assert status == 0
    received = stream.frames()
    assert received == frames
    stamps = [m["timestamp"] for m in received]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    # A recogniser fed the received frames finds exactly the two synthetic claps.
    recogniser = GestureRecogniser(30.0)
    claps = [
        e
        for m in received
        for e in recogniser.update(np.asarray(m["joints"]), m["tracking"], m["timestamp"])
        if e.name == "clap"
    ]
    assert len(claps) == 2
    first = load_recording(jsonl_file)
    n_head = len(synthesise_clap(first.positions[0], first.fps, lead_s=0.3, tail_s=CLAP_GAP_S))
    np.testing.assert_allclose(received[n_head]["joints"], first.positions[0], atol=1e-9)
    recording_start, recording_end = stamps[n_head], stamps[n_head + JSONL_FRAMES + MSR_FRAMES - 1]
    assert claps[0].timestamp < recording_start - 1.0
    assert claps[1].timestamp > recording_end + 1.0
    kinds = [m["type"] for m in printed]
    assert kinds[0] == "ready" and kinds[-1] == "results"
    assert kinds.count("gesture") == 2 and kinds.count("capture") == 2
    assert printed[-1]["hits"] == [{"clip": "x", "score": 1.0}]


@pytest.mark.parametrize("until_results", [False, True])
def test_every_corrected_frame_is_read_when_results_come_first(
    jsonl_file: Path, until_results: bool
) -> None:
    """Issue 15: with results before the last ``corrected`` frames, ``--drain`` (and
    ``--until-results``) still read every one of them."""
    frames = build_frames([load_recording(jsonl_file)], clap_around=True)
    stream = FakeStream(correct=True)
    status, printed, _ = replay_to(
        stream,
        frames,
        realtime=False,
        until_results=until_results,
        drain_s=5.0 if not until_results else 60.0,
        timeout_s=30.0,
    )
    assert status == 0
    kinds = [m["type"] for m in printed]
    assert kinds.count("results") == 1
    corrected = [m["frame"] for m in printed if m["type"] == "corrected"]
    assert sorted(corrected) == list(range(len(frames)))
    assert kinds.index("results") < len(kinds) - len(frames)  # most came after the results


def test_until_results_times_out_without_results(jsonl_file: Path) -> None:
    frames = build_frames([load_recording(jsonl_file)], clap_around=True)
    stream = FakeStream(send_results=False)
    status, printed, elapsed = replay_to(
        stream, frames, realtime=False, until_results=True, timeout_s=0.5
    )
    # It waited out the timeout and then gave up: the upper bound only tells "gave up" from
    # "waited for ever" (60x the timeout), so a loaded machine cannot fail it.
    assert status == 1 and 0.4 <= elapsed < 30.0
    assert [m["type"] for m in printed].count("gesture") == 2


def test_a_server_error_close_is_reported(jsonl_file: Path) -> None:
    frames = build_frames([load_recording(jsonl_file)])
    status, _, _ = replay_to(FakeStream(close_with=1008), frames, realtime=False)
    assert status == 3


def test_cannot_connect() -> None:
    frames = build_frames(
        [Recording("x", standing_pose()[None], np.full((1, 20), 2, np.int8), np.zeros(1), 30.0)]
    )
    opts = ReplayOptions(url="ws://127.0.0.1:9/v1/stream", timeout_s=2.0)
    assert asyncio.run(replay(frames, opts, io.StringIO())) == 3


def test_manual_capture_and_search_settings(jsonl_file: Path) -> None:
    frames = build_frames([load_recording(jsonl_file)])
    stream = FakeStream()
    assert replay_to(stream, frames, realtime=False, manual_capture=True, k=7, drain_s=0.1)[0] == 0
    kinds = [m["type"] for _, _, m in stream.received]
    assert kinds[:2] == ["search", "capture"] and kinds[-1] == "capture"
    assert stream.received[0][2] == {"type": "search", "k": 7}
    assert stream.received[1][2] == {"type": "capture", "action": "start"}
    assert stream.received[-1][2] == {"type": "capture", "action": "stop"}
    assert kinds.count("frame") == JSONL_FRAMES


def test_non_finite_joints_are_sent_untracked() -> None:
    pose = standing_pose()
    pose[3] = np.nan
    rec = Recording("x", pose[None], np.full((1, 20), 2, np.int8), np.zeros(1), 30.0)
    (frame,) = build_frames([rec])
    assert frame["joints"][3] == [0.0, 0.0, 0.0] and frame["tracking"][3] == 0
    json.dumps(frame, allow_nan=False)


def test_with_api_key() -> None:
    assert with_api_key("ws://h/v1/stream", None) == "ws://h/v1/stream"
    assert (
        with_api_key("ws://h/v1/stream?x=1&api_key=old", "new")
        == "ws://h/v1/stream?x=1&api_key=new"
    )


def test_command_line(jsonl_file: Path, msr_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The script as a subprocess: msgpack, clap-around, --until-results, --k, --api-key."""
    stream = FakeStream()

    async def body(url: str) -> tuple[int, bytes, bytes]:
        proc = await asyncio.create_subprocess_exec(
            sys.executable, str(BRIDGE), str(msr_file), str(jsonl_file), "--url", url,
            "--api-key", "K", "--msgpack", "--no-realtime", "--clap-around", "--until-results",
            "--k", "5", "--timeout", "20",
            stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE, cwd=ROOT,
        )  # fmt: skip
        out, err = await asyncio.wait_for(proc.communicate(), timeout=60)
        assert proc.returncode is not None
        return proc.returncode, out, err

    code, out, err = with_server(stream, body)
    assert code == 0, err.decode()
    lines = [json.loads(line) for line in out.decode().splitlines()]
    assert [m["type"] for m in lines][-1] == "results"
    assert stream.paths == ["/v1/stream?api_key=K"]
    assert stream.received[0][2] == {"type": "search", "k": 5}
    assert stream.claps == 2
    assert b"sent" in err
    # Bad input: exit status 2, nothing sent.
    assert main([str(jsonl_file.with_suffix(".missing.jsonl"))]) == 2
    assert "error" in capsys.readouterr().err


@pytest.mark.data
def test_clap_around_on_every_msr_recording(shared_data: Path) -> None:
    """Bracketing each real MSR Action3D recording with synthetic claps gives the recogniser
    exactly those two claps, unless the recording claps itself. Measured: 522 of the 536
    non-clap recordings give exactly 2 (the other 14 a third: their own false clap, see the
    gesture data tests), and 29 of the 30 a10 "hand clap" recordings 3 or more; the one file
    whose frames are all zero (a13_s09_e02: tracking lost throughout) is refused."""
    folder = shared_data / "msr-action3d" / "skeleton_real3d"
    counts: dict[str, Counter[int]] = {"a10": Counter(), "other": Counter()}
    refused = []
    for path in sorted(folder.glob("a*_s*_e*_skeleton3D.txt")):
        recording = load_recording(path)
        try:
            frames = build_frames([recording], clap_around=True)
        except MotionError:
            refused.append(path.name)
            continue
        recogniser = GestureRecogniser(recording.fps)
        claps = sum(
            e.name == "clap"
            for m in frames
            for e in recogniser.update(np.asarray(m["joints"]), m["tracking"], m["timestamp"])
        )
        counts["a10" if path.name.startswith("a10_") else "other"][claps] += 1
    assert refused == ["a13_s09_e02_skeleton3D.txt"]
    other = counts["other"]
    assert other[2] / other.total() >= 0.95, other
    assert all(n >= 2 for n in other), other  # the synthetic claps are never lost
    assert sum(v for n, v in counts["a10"].items() if n >= 3) >= 27, counts["a10"]
