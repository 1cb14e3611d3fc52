"""One websocket stream from a Kinect bridge, as a transport-free state machine.

:class:`StreamSession` takes decoded client messages one at a time and returns the messages to
send back: gesture events, capture state changes, corrected frames, warnings. When a capture
ends it returns a :class:`SearchRequest`; the websocket route runs the search off the event
loop and sends the results. The protocol is documented in ``docs/stream.md``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from indexer.body import WHOLE, Body, BodyError, parse_body
from indexer.subsequence_search import SUBSEQUENCE_METHODS
from motion.errors import MotionError, MotionFormatError
from motion.formats.kinect_jsonl import parse_floor, validate_frame
from motion.gestures import GestureRecogniser
from service.errors import error_body

Message = dict[str, Any]

CLAP_TRIM_S = 0.4
"""Seconds dropped from the end of a capture stopped by a clap whose start is unknown."""
MIN_CAPTURE_FRAMES = 8


class FrameCorrector(Protocol):
    """What the stream needs of a posture corrector (see ``worker.correction``)."""

    def correct_frame(self, positions: Any, tracking: Any, timestamp: float) -> Any: ...


@dataclass(frozen=True)
class SearchRequest:
    """A finished capture to search with."""

    records: list[Message]
    k: int
    method: str | None
    reason: str
    floor: list[float] | None = None
    """The floor clip plane of ``hello``, when the client sent one (frames may carry their own)."""
    body: Body = WHOLE
    """The part of the body to match (the ``search`` message's ``body``)."""
    subsequence: bool = False
    """Search inside the library's clips (hits with ``start_s`` / ``end_s``)."""


@dataclass
class StreamSession:
    """The state of one stream.

    Parameters
    ----------
    max_capture_frames : int
        A capture that reaches this many frames stops by itself (the client is told).
    fps : float
        The sensor rate, until the client says otherwise (``hello``) or timestamps show it.
    corrector : FrameCorrector, optional
        When given, every frame is corrected and sent back.
    """

    max_capture_frames: int
    fps: float = 30.0
    corrector: FrameCorrector | None = None
    k: int = 10
    method: str | None = None
    body: Body = WHOLE
    subsequence: bool = False
    name: str = "stream"
    skeleton: str | None = None
    floor: list[float] | None = None
    frames: int = 0
    capturing: bool = False
    capture: list[Message] = field(default_factory=list)
    last_timestamp: float | None = None
    recogniser: GestureRecogniser = field(init=False)
    frame_seconds: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.recogniser = GestureRecogniser(fps=self.fps)

    def handle(self, message: Any) -> tuple[list[Message], SearchRequest | None]:
        """Process one client message; returns the replies and, maybe, a search to run."""
        if not isinstance(message, dict):
            return [_error("BadMessage", "a message must be a JSON object")], None
        kind = message.get("type")
        if kind == "frame":
            return self._frame(message)
        if kind == "capture":
            action = message.get("action")
            if action == "start":
                return self._start("client"), None
            if action == "stop":
                return self._stop("client", trim_s=0.0)
            return [_error("BadMessage", "capture action must be 'start' or 'stop'")], None
        if kind == "search":
            return self._settings(message), None
        if kind == "hello":
            return self._hello(message), None
        if kind == "stats":
            return [self.stats()], None
        return [_error("BadMessage", f"unknown message type {kind!r:.40}")], None

    def stats(self) -> Message:
        """Frames seen and the server time per frame (recent frames), in milliseconds."""
        times = np.asarray(self.frame_seconds[-2048:], dtype=np.float64) * 1e3
        return {
            "type": "stats",
            "frames": self.frames,
            "capturing": self.capturing,
            "frame_ms_p50": float(np.percentile(times, 50)) if times.size else None,
            "frame_ms_p99": float(np.percentile(times, 99)) if times.size else None,
            "frame_ms_max": float(times.max()) if times.size else None,
        }

    def _hello(self, message: Message) -> list[Message]:
        body = self.body
        if "body" in message:  # checked first: a bad body changes nothing
            try:
                body = parse_body(message["body"])
            except BodyError as exc:
                return [_error(exc.kind, str(exc))]
        subsequence = message.get("subsequence", self.subsequence)
        if problem := _subsequence_problem(subsequence, self.method):
            return [problem]
        fps = message.get("fps")
        if fps is not None:
            if not isinstance(fps, int | float) or isinstance(fps, bool) or not 1 <= fps <= 240:
                return [_error("BadMessage", "fps must be a number within 1..240")]
            self.fps = float(fps)
            self.recogniser = GestureRecogniser(fps=self.fps)
        skeleton = message.get("skeleton")
        if skeleton is not None:
            if skeleton not in ("kinect_v1", "kinect_v2"):
                return [_error("BadMessage", "skeleton must be 'kinect_v1' or 'kinect_v2'")]
            self.skeleton = str(skeleton)
        if "floor" in message:
            try:
                self.floor = parse_floor(message["floor"], _format_error, 1)
            except MotionFormatError as exc:
                return [_error("BadMessage", exc.reason)]
        self.body, self.subsequence = body, bool(subsequence)
        return [
            {
                "type": "hello",
                "fps": self.fps,
                "skeleton": self.skeleton,
                "floor": self.floor,
                "body": self.body.name,
                "subsequence": self.subsequence,
            }
        ]

    def _settings(self, message: Message) -> list[Message]:
        k = message.get("k", self.k)
        if not isinstance(k, int) or isinstance(k, bool) or not 1 <= k <= 1000:
            return [_error("BadMessage", "k must be an integer within 1..1000")]
        method = message.get("method", self.method)
        if method is not None and not isinstance(method, str):
            return [_error("BadMessage", "method must be a string")]
        body = self.body
        if "body" in message:
            try:
                body = parse_body(message["body"])
            except BodyError as exc:
                return [_error(exc.kind, str(exc))]
        subsequence = message.get("subsequence", self.subsequence)
        if problem := _subsequence_problem(subsequence, method):
            return [problem]
        self.k, self.method, self.body = k, method, body
        self.subsequence = bool(subsequence)
        return [
            {
                "type": "search",
                "k": self.k,
                "method": self.method,
                "body": self.body.name,
                "subsequence": self.subsequence,
            }
        ]

    def _frame(self, message: Message) -> tuple[list[Message], SearchRequest | None]:
        start = time.perf_counter()
        record = {key: value for key, value in message.items() if key != "type"}
        try:
            timestamp, joints, tracking = validate_frame(
                record,
                index=self.frames + 1,
                name=self.name,
                skeleton=self.skeleton,
                previous_timestamp=self.last_timestamp,
            )
        except MotionError as exc:
            return [_error(exc.kind, str(exc))], None
        if self.skeleton is None:
            self.skeleton = "kinect_v1" if len(joints) == 20 else "kinect_v2"
        self.frames += 1
        self.last_timestamp = timestamp
        out: list[Message] = []
        positions = np.asarray(joints, dtype=np.float64)
        states = np.asarray(tracking, dtype=np.int8)
        search: SearchRequest | None = None
        events = self.recogniser.update(positions, states, timestamp)
        if self.capturing:
            self.capture.append(record)
        if self.corrector is not None:
            out.append(self._corrected(positions[:20], states[:20], timestamp))
        for event in events:
            out.append(
                {
                    "type": "gesture",
                    "name": event.name,
                    "timestamp": event.timestamp,
                    "frame": self.frames - 1,
                    "value": event.value,
                    "detail": dict(event.detail),
                }
            )
            if event.name == "clap":
                if self.capturing:
                    began = event.detail.get("apart_timestamp")
                    trim = timestamp - float(began) if began is not None else CLAP_TRIM_S
                    replies, search = self._stop("clap", trim_s=max(trim, 0.0))
                    out.extend(replies)
                else:
                    out.extend(self._start("clap"))
        if self.capturing and len(self.capture) >= self.max_capture_frames:
            out.append(
                {
                    "type": "warning",
                    "code": "capture_limit",
                    "detail": f"a capture is at most {self.max_capture_frames} frames; "
                    "it was stopped and searched",
                }
            )
            replies, search = self._stop("limit", trim_s=0.0)
            out.extend(replies)
        self.frame_seconds.append(time.perf_counter() - start)
        if len(self.frame_seconds) > 4096:
            del self.frame_seconds[:2048]
        return out, search

    def _corrected(self, positions: Any, tracking: Any, timestamp: float) -> Message:
        assert self.corrector is not None
        result = self.corrector.correct_frame(positions, tracking, timestamp)
        joints = np.asarray(result.positions, dtype=np.float64)
        reconstructed = np.flatnonzero(np.asarray(result.reconstructed, dtype=bool))
        return {
            "type": "corrected",
            "frame": self.frames - 1,
            "timestamp": timestamp,
            "joints": joints.round(5).tolist(),
            "reconstructed": [int(j) for j in reconstructed],
            "confidence": np.round(
                np.asarray(
                    result.confidence if result.confidence is not None else result.reliability
                ),
                3,
            ).tolist(),
        }

    def _start(self, reason: str) -> list[Message]:
        if self.capturing:
            return [{"type": "warning", "code": "already_capturing", "detail": "capture is on"}]
        self.capturing = True
        self.capture = []
        return [{"type": "capture", "state": "started", "reason": reason, "frames": 0}]

    def _stop(self, reason: str, *, trim_s: float) -> tuple[list[Message], SearchRequest | None]:
        if not self.capturing:
            return [
                {"type": "warning", "code": "not_capturing", "detail": "no capture is on"}
            ], None
        self.capturing = False
        records, self.capture = self.capture, []
        if trim_s > 0 and records:
            end = float(records[-1]["timestamp"]) - trim_s
            kept = [r for r in records if float(r["timestamp"]) <= end]
            records = kept
        stopped: Message = {
            "type": "capture",
            "state": "stopped",
            "reason": reason,
            "frames": len(records),
        }
        if len(records) < MIN_CAPTURE_FRAMES:
            warning = {
                "type": "warning",
                "code": "capture_too_short",
                "detail": f"{len(records)} frames captured; at least {MIN_CAPTURE_FRAMES} "
                "are needed for a search",
            }
            return [stopped, warning], None
        return [stopped], SearchRequest(
            records, self.k, self.method, reason, self.floor, self.body, self.subsequence
        )


def _subsequence_problem(value: Any, method: str | None) -> Message | None:
    """The error message for a bad ``subsequence`` setting (with ``method``), else None."""
    if not isinstance(value, bool):
        return _error("BadMessage", "subsequence must be true or false")
    if value and method is not None and method not in SUBSEQUENCE_METHODS:
        return _error(
            "SubsequenceMethod",
            f"method {method!r} compares whole clips only; subsequence search needs "
            f"{' or '.join(SUBSEQUENCE_METHODS)}",
        )
    return None


def _format_error(reason: str, line: int) -> MotionFormatError:
    return MotionFormatError(reason, file="hello", line=line)


def _error(kind: str, detail: str) -> Message:
    return {"type": "error", **error_body(kind, detail)}


CorrectorFactory = Callable[[], FrameCorrector]
