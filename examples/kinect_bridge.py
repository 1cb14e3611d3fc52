"""Replay Kinect recordings to the server's websocket ``/v1/stream``, as a Kinect bridge would.

Each input file (Kinect JSON lines ``.jsonl``/``.ndjson``, or an MSR Action3D skeleton ``.txt``)
is sent frame by frame at its own frame rate, the files one after another with continuous
timestamps. Every message from the server is printed to stdout as one JSON line.

Examples
--------
Run it with the project's environment (``.venv/bin/python``, or ``python`` once ``.venv`` is
activated): it imports the project and ``msgpack``. Replay an MSR Action3D recording as a
capture-by-clap query and wait for the results::

    .venv/bin/python examples/kinect_bridge.py a05_s01_e01_skeleton3D.txt --clap-around \\
        --api-key KEY --until-results

Replay two recordings as fast as possible, as msgpack binary frames::

    .venv/bin/python examples/kinect_bridge.py walk.jsonl wave.jsonl --no-realtime --msgpack

After the last frame it reads on for ``--drain`` seconds (default 1), whatever arrives, results
included; with ``--until-results`` it stops once the results are in and, when the server
corrects frames, every frame sent has come back ``corrected`` (waiting at most ``--drain``
seconds for those).

Protocol (client → server): ``{"type": "frame", "timestamp": s, "joints": [[x, y, z], ...],
"tracking": [0|1|2, ...]}`` (the frame line of ``schemas/README.md`` plus ``"type"``), as JSON
text or the same dict as a msgpack binary message; ``{"type": "capture", "action": "start" |
"stop"}`` with ``--manual-capture``; ``{"type": "search", "k": k}`` with ``--k``. Joints are in
metres in Kinect camera space; MSR Action3D files already are (their joints are reordered to
the Kinect v1 order by :func:`motion.gestures.kinect_frames`). A joint that is not finite is
sent as ``[0, 0, 0]`` with tracking 0, since JSON has no NaN.

Exit status: 0 when done (with ``--until-results``: once a ``results`` message arrived), 1 when
``--until-results`` timed out, 2 when a file cannot be read, 3 when the connection failed or the
server closed it with an error code.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any
from urllib.parse import parse_qsl, urlencode, urlsplit, urlunsplit

import msgpack
import numpy as np
from numpy.typing import NDArray
from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidURI

from motion import skeleton
from motion.clip import FloatArray, PointMotion
from motion.errors import MotionError
from motion.formats import read_motion
from motion.gestures import kinect_frames, synthesise_clap

DEFAULT_URL = "ws://127.0.0.1:8000/v1/stream"
CLAP_GAP_S = 1.3
"""Stillness between a synthetic clap and the recording: longer than the recogniser's 1 s
refractory period, so that neither swallows a clap of the other."""


@dataclass
class Recording:
    """Frames of one file in camera-space metres.

    Attributes
    ----------
    name : str
    positions : ndarray of shape (n_frames, 20 or 25, 3)
    tracking : ndarray of shape (n_frames, 20 or 25) of int8
    timestamps : ndarray of shape (n_frames,)
        Seconds from the first frame.
    fps : float
    """

    name: str
    positions: FloatArray
    tracking: NDArray[np.int8]
    timestamps: FloatArray
    fps: float

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])


def load_recording(path: str | Path) -> Recording:
    """Read a Kinect JSON-lines or MSR Action3D file.

    Raises
    ------
    MotionError
        The file cannot be read or is not a Kinect/MSR skeleton recording.
    """
    motion = read_motion(Path(path))
    if not isinstance(motion, PointMotion):
        raise MotionError(f"{path}: not a Kinect or MSR Action3D recording")
    try:
        positions, tracking, timestamps = kinect_frames(motion)
    except ValueError as exc:
        raise MotionError(f"{path}: {exc}") from exc
    if positions.shape[0] == 0:
        raise MotionError(f"{path}: no frames")
    return Recording(str(path), positions, tracking, timestamps, float(motion.fps))


_KEY_JOINTS = tuple(
    skeleton.INDEX[name]
    for name in (
        "HipCenter", "ShoulderCenter", "Head", "ShoulderLeft", "ElbowLeft", "WristLeft",
        "HandLeft", "ShoulderRight", "ElbowRight", "WristRight", "HandRight",
    )
)  # fmt: skip
"""The joints a clap is made of and recognised from (same indices in Kinect v1 and v2)."""


def _clap_bases(rec: Recording) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Frames to clap from: the key joints tracked or inferred, finite and not at the origin;
    and among them the upright ones (head above the shoulder centre above the hip centre)."""
    key = rec.positions[:, _KEY_JOINTS]
    usable = (
        np.isfinite(key).all(axis=(1, 2))
        & (np.abs(key).sum(axis=2).min(axis=1) > 0)
        & (rec.tracking[:, _KEY_JOINTS] > 0).all(axis=1)
    )
    y = rec.positions[:, :, 1]
    hc, sc, head = (
        skeleton.INDEX["HipCenter"],
        skeleton.INDEX["ShoulderCenter"],
        skeleton.INDEX["Head"],
    )
    with np.errstate(invalid="ignore"):
        upright = usable & (y[:, head] > y[:, sc]) & (y[:, sc] - y[:, hc] > 0.2)
    return np.asarray(usable, dtype=np.bool_), np.asarray(upright, dtype=np.bool_)


def _base_pose(rec: Recording, last: bool) -> tuple[FloatArray, NDArray[np.int8]]:
    """The pose a synthetic clap starts from: the first (or last) upright usable frame, else
    the first (or last) usable one; the clap's own frames are tracked where this one is."""
    usable, upright = _clap_bases(rec)
    ok = np.flatnonzero(upright if upright.any() else usable)
    if ok.size == 0:
        raise MotionError(f"{rec.name}: no frame with the arms, head and torso tracked")
    i = int(ok[-1] if last else ok[0])
    tracking = rec.tracking[i].copy()
    tracking[list(_KEY_JOINTS)] = 2
    return np.asarray(rec.positions[i], dtype=np.float64), tracking


def _frame_message(
    timestamp: float, joints: FloatArray, tracking: NDArray[np.int8]
) -> dict[str, Any]:
    bad = np.asarray(~np.isfinite(joints).all(axis=1), dtype=np.bool_)
    if bad.any():
        joints = np.where(bad[:, None], 0.0, joints)
        tracking = np.where(bad, 0, tracking).astype(np.int8)
    return {
        "type": "frame",
        "timestamp": round(float(timestamp), 6),
        "joints": joints.tolist(),
        "tracking": tracking.astype(int).tolist(),
    }


def build_frames(
    recordings: Sequence[Recording], *, clap_around: bool = False
) -> list[dict[str, Any]]:
    """The frame messages of the recordings played one after another.

    Timestamps are continuous: each recording starts one frame step (1 / its fps) after the
    previous one ended, the first at 0. With ``clap_around``, a synthetic clap
    (:func:`motion.gestures.synthesise_clap`) performed from the first usable pose comes before
    everything, and another from the last usable pose after everything, each kept
    ``CLAP_GAP_S`` apart from the recordings by a still pose.

    Raises
    ------
    ValueError
        No recordings, or recordings of different joint counts.
    MotionError
        ``clap_around`` and a recording at the ends has no fully tracked frame.
    """
    if not recordings:
        raise ValueError("no recordings")
    joints = {r.positions.shape[1] for r in recordings}
    if len(joints) != 1:
        raise ValueError(f"recordings mix joint counts {sorted(joints)}")
    segments: list[tuple[FloatArray, NDArray[np.int8], FloatArray, float]] = []
    if clap_around:
        first = recordings[0]
        pose, tracking = _base_pose(first, last=False)
        clap = synthesise_clap(pose, first.fps, lead_s=0.3, tail_s=CLAP_GAP_S)
        segments.append(_synthetic(clap, tracking, first.fps))
    segments += [(r.positions, r.tracking, r.timestamps, r.fps) for r in recordings]
    if clap_around:
        final = recordings[-1]
        pose, tracking = _base_pose(final, last=True)
        clap = synthesise_clap(pose, final.fps, lead_s=CLAP_GAP_S, tail_s=0.3)
        segments.append(_synthetic(clap, tracking, final.fps))
    messages: list[dict[str, Any]] = []
    offset = 0.0
    for positions, tracking, stamps, fps in segments:
        local = stamps - stamps[0]
        for i in range(positions.shape[0]):
            messages.append(_frame_message(offset + local[i], positions[i], tracking[i]))
        offset += float(local[-1]) + 1.0 / fps
    return messages


def _synthetic(
    frames: FloatArray, tracking: NDArray[np.int8], fps: float
) -> tuple[FloatArray, NDArray[np.int8], FloatArray, float]:
    states = np.repeat(tracking[None], frames.shape[0], axis=0)
    return frames, states, np.arange(frames.shape[0]) / fps, fps


def encode(message: dict[str, Any], *, use_msgpack: bool) -> str | bytes:
    """JSON text, or the same dict as a msgpack binary message."""
    if use_msgpack:
        return bytes(msgpack.packb(message, use_bin_type=True))
    return json.dumps(message, separators=(",", ":"))


def decode(data: str | bytes) -> Any:
    """A server message: JSON text, or msgpack (else JSON) in a binary message."""
    if isinstance(data, bytes):
        try:
            return msgpack.unpackb(data, raw=False)
        except (ValueError, msgpack.UnpackException):
            return json.loads(data)
    return json.loads(data)


def with_api_key(url: str, api_key: str | None) -> str:
    """``url`` with ``api_key`` set as a query parameter (replacing one already there)."""
    if not api_key:
        return url
    parts = urlsplit(url)
    query = [(k, v) for k, v in parse_qsl(parts.query, keep_blank_values=True) if k != "api_key"]
    query.append(("api_key", api_key))
    return urlunsplit(parts._replace(query=urlencode(query)))


@dataclass
class ReplayOptions:
    """How to replay (the command-line options)."""

    url: str = DEFAULT_URL
    api_key: str | None = None
    use_msgpack: bool = False
    speed: float = 1.0
    realtime: bool = True
    until_results: bool = False
    manual_capture: bool = False
    k: int | None = None
    drain_s: float = 1.0
    timeout_s: float = 60.0
    max_size: int | None = 2**20


class _Printer:
    """Prints each server message as a JSON line; remembers whether results arrived, and how
    many frames came back corrected (when the server corrects them: ``ready.correction``)."""

    def __init__(self, out: IO[str]) -> None:
        self.out = out
        self.results = asyncio.Event()
        self.count = 0
        self.correcting = False
        self.corrected = 0
        self.expected: int | None = None
        self.all_corrected = asyncio.Event()

    def expect(self, frames: int) -> None:
        """``frames`` were sent: once as many came back corrected, :attr:`all_corrected` is set."""
        self.expected = frames
        self._check()

    def _check(self) -> None:
        if self.expected is not None and self.corrected >= self.expected:
            self.all_corrected.set()

    def show(self, data: str | bytes) -> None:
        try:
            message = decode(data)
        except (ValueError, TypeError):
            text = data if isinstance(data, str) else data.hex()
            message = {"type": "undecodable", "data": text[:200]}
        self.count += 1
        print(json.dumps(message, default=str), file=self.out, flush=True)
        if not isinstance(message, dict):
            return
        kind = message.get("type")
        if kind == "results":
            self.results.set()
        elif kind == "ready":
            self.correcting = bool(message.get("correction"))
        elif kind == "corrected":
            self.corrected += 1
            self._check()


async def _receive(ws: ClientConnection, printer: _Printer) -> None:
    try:
        async for data in ws:
            printer.show(data)
    except ConnectionClosed:
        pass


def _closed_with_error(ws: ClientConnection) -> bool:
    """Whether the server closed the connection with an error code (then say so)."""
    code = ws.close_code
    if code is None or code in (1000, 1001):
        return False
    print(f"closed by the server: {code} {ws.close_reason or ''}".rstrip(), file=sys.stderr)
    return True


async def _settle(task: asyncio.Task[None], timeout: float = 1.0) -> None:
    """Let the receiving task finish (it ends when the connection closes), or cancel it."""
    done, _ = await asyncio.wait({task}, timeout=timeout)
    if not done:
        task.cancel()


async def _send_frames(
    ws: ClientConnection, frames: Sequence[dict[str, Any]], opts: ReplayOptions, printer: _Printer
) -> int:
    """Send the frames (paced unless ``opts.realtime`` is off); returns how many were sent."""
    loop = asyncio.get_running_loop()
    start = loop.time()
    t0 = float(frames[0]["timestamp"]) if frames else 0.0
    sent = 0
    for message in frames:
        if opts.until_results and printer.results.is_set():
            break
        if opts.realtime:
            due = start + (float(message["timestamp"]) - t0) / opts.speed
            delay = due - loop.time()
            if delay > 0:
                await asyncio.sleep(delay)
        await ws.send(encode(message, use_msgpack=opts.use_msgpack))
        sent += 1
    return sent


async def replay(
    frames: Sequence[dict[str, Any]], opts: ReplayOptions, out: IO[str] | None = None
) -> int:
    """Connect, send the frames (paced by their timestamps unless ``opts.realtime`` is off),
    print what the server says, and return the exit status (see the module docstring).

    Parameters
    ----------
    frames : sequence of dict
        Frame messages, e.g. from :func:`build_frames`.
    opts : ReplayOptions
    out : text stream, optional
        Where server messages go, one JSON line each (default stdout).
    """
    if not (math.isfinite(opts.speed) and opts.speed > 0):
        raise ValueError(f"speed must be a positive number, got {opts.speed!r}")
    printer = _Printer(out or sys.stdout)
    url = with_api_key(opts.url, opts.api_key)
    try:
        async with connect(
            url, max_size=opts.max_size, open_timeout=opts.timeout_s, close_timeout=2.0
        ) as ws:
            receiver = asyncio.create_task(_receive(ws, printer))
            try:
                await _converse(ws, frames, opts, printer, receiver)
            except ConnectionClosed:
                await _settle(receiver)
            finally:
                if not receiver.done():
                    await ws.close()
                    await _settle(receiver)
            if _closed_with_error(ws):
                return 3
    except (OSError, InvalidHandshake, InvalidURI, TimeoutError) as exc:
        print(f"cannot connect to {opts.url}: {exc}", file=sys.stderr)
        return 3
    if opts.until_results and not printer.results.is_set():
        print(f"no results after {opts.timeout_s} s", file=sys.stderr)
        return 1
    return 0


async def _converse(
    ws: ClientConnection,
    frames: Sequence[dict[str, Any]],
    opts: ReplayOptions,
    printer: _Printer,
    receiver: asyncio.Task[None],
) -> None:
    """Settings, frames (with capture start/stop around them), then keep reading until the
    server closes the connection or:

    * with ``until_results``: a ``results`` message arrived (or ``timeout_s`` passed), and then,
      when the server corrects frames, every frame sent came back ``corrected`` (at most
      ``drain_s`` more);
    * otherwise: ``drain_s`` passed. A ``results`` message does not end the drain, so the
      ``corrected`` frames that follow it are still read.
    """

    async def send(message: dict[str, Any]) -> None:
        await ws.send(encode(message, use_msgpack=opts.use_msgpack))

    if opts.k is not None:
        await send({"type": "search", "k": opts.k})
    if opts.manual_capture:
        await send({"type": "capture", "action": "start"})
    sent = await _send_frames(ws, frames, opts, printer)
    printer.expect(sent)
    if opts.manual_capture:
        await send({"type": "capture", "action": "stop"})
    if not opts.until_results:
        await asyncio.wait({receiver}, timeout=opts.drain_s)
        return
    if not await _until(printer.results, receiver, opts.timeout_s):
        return
    if printer.correcting:
        await _until(printer.all_corrected, receiver, opts.drain_s)


async def _until(event: asyncio.Event, receiver: asyncio.Task[None], timeout: float) -> bool:
    """Wait for ``event`` (at most ``timeout``); ``False`` when the connection closed first."""
    waiter = asyncio.create_task(event.wait())
    try:
        await asyncio.wait({waiter, receiver}, timeout=timeout, return_when=asyncio.FIRST_COMPLETED)
    finally:
        waiter.cancel()
    return not receiver.done()


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="kinect_bridge.py",
        description="Replay Kinect recordings (JSON lines or MSR Action3D) to /v1/stream.",
    )
    parser.add_argument("files", nargs="+", type=Path, help="recordings, replayed in order")
    parser.add_argument("--url", default=DEFAULT_URL, help=f"websocket URL (default {DEFAULT_URL})")
    parser.add_argument("--api-key", help="API key, sent as the api_key query parameter")
    parser.add_argument("--msgpack", action="store_true", help="send msgpack binary frames")
    parser.add_argument("--speed", type=float, default=1.0, help="replay speed factor (default 1)")
    parser.add_argument("--no-realtime", action="store_true", help="send as fast as possible")
    parser.add_argument(
        "--clap-around", action="store_true", help="put a synthetic clap before and after"
    )
    parser.add_argument(
        "--until-results", action="store_true", help="exit once a results message arrived"
    )
    parser.add_argument(
        "--manual-capture", action="store_true", help="send capture start/stop around the frames"
    )
    parser.add_argument("--k", type=int, help="send {'type': 'search', 'k': K} first")
    parser.add_argument(
        "--drain",
        type=float,
        default=1.0,
        help="seconds to keep reading after the last frame (with --until-results: the longest "
        "wait, once results arrived, for the last corrected frames)",
    )
    parser.add_argument(
        "--timeout", type=float, default=60.0, help="seconds to wait for results (--until-results)"
    )
    args = parser.parse_args(argv)
    if not (math.isfinite(args.speed) and args.speed > 0):
        parser.error("--speed must be a positive number")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    args = parse_args(argv)
    try:
        recordings = [load_recording(path) for path in args.files]
        frames = build_frames(recordings, clap_around=args.clap_around)
    except (MotionError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    opts = ReplayOptions(
        url=args.url,
        api_key=args.api_key,
        use_msgpack=args.msgpack,
        speed=args.speed,
        realtime=not args.no_realtime,
        until_results=args.until_results,
        manual_capture=args.manual_capture,
        k=args.k,
        drain_s=args.drain,
        timeout_s=args.timeout,
    )
    started = time.monotonic()
    status = asyncio.run(replay(frames, opts))
    duration = frames[-1]["timestamp"] - frames[0]["timestamp"] if frames else 0.0
    print(
        f"sent {len(frames)} frames ({duration:.2f} s of recording) in "
        f"{time.monotonic() - started:.2f} s",
        file=sys.stderr,
    )
    return status


if __name__ == "__main__":
    sys.exit(main())
