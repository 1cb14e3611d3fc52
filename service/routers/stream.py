"""``/v1/stream``: the websocket a Kinect bridge streams skeletons to (protocol: docs/stream.md).

Three tasks per connection: a reader that decodes messages into a bounded queue (a frame that
finds the queue full is dropped and counted, and the client is told), a processor that runs the
:class:`~service.stream.StreamSession`, and a sender that writes replies from a bounded queue
(corrected frames are dropped when a client reads too slowly; other replies are not). So a slow
client never grows the server's memory.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from collections.abc import Mapping
from typing import Any

import msgpack
from fastapi import APIRouter, WebSocket
from starlette.concurrency import run_in_threadpool
from starlette.websockets import WebSocketDisconnect, WebSocketState

from motion.errors import MotionError
from service import search as search_service
from service.deps import authorise
from service.errors import (
    RateLimitedError,
    ServiceError,
    UnauthorisedError,
    error_body,
    status_of,
)
from service.json_body import MAX_JSON_DEPTH, BoundedJSONRoute, value_depth
from service.paths import path_roots
from service.state import AppState
from service.stream import Message, SearchRequest, StreamSession

log = logging.getLogger("mocap.service.stream")
router = APIRouter(tags=["stream"], route_class=BoundedJSONRoute)

CLOSE_NORMAL = 1000
CLOSE_GOING_AWAY = 1001
CLOSE_POLICY = 1008
CLOSE_TOO_BIG = 1009
CLOSE_INTERNAL = 1011
CLOSE_TRY_LATER = 1013
CLOSE_UNAUTHORISED = 4401
CLOSE_FORBIDDEN = 4403
CLOSE_RATE_LIMITED = 4429
_IMPORTANT_BACKLOG = 64  # replies other than corrected frames a non-reading client may owe


_CLOSE_WAIT_S = 2.0
"""Longest wait for a stream's tasks and its close frame once it ends."""


class _CloseError(Exception):
    def __init__(self, code: int, reason: str) -> None:
        super().__init__(reason)
        self.code = code
        self.reason = reason


def _decode(message: Mapping[str, Any], limit: int) -> tuple[Any, bool]:
    text, data = message.get("text"), message.get("bytes")
    size = len(text.encode()) if text is not None else len(data or b"")
    if size > limit:
        raise _CloseError(CLOSE_TOO_BIG, f"message of {size} bytes; the limit is {limit}")
    if text is not None:
        try:
            return search_service.parse_json(text.encode(), name="stream"), False
        except MotionError as exc:
            return {"type": "invalid", "detail": str(exc)}, False
    try:
        value = msgpack.unpackb(data or b"", raw=False, strict_map_key=True)
    except Exception as exc:
        return {"type": "invalid", "detail": f"not valid msgpack: {type(exc).__name__}"}, True
    if (depth := value_depth(value)) > MAX_JSON_DEPTH:
        detail = f"nested {depth} levels deep; the limit is {MAX_JSON_DEPTH}"
        return {"type": "invalid", "detail": detail}, True
    return value, True


class _Connection:
    def __init__(self, websocket: WebSocket, state: AppState, session: StreamSession) -> None:
        self.ws = websocket
        self.state = state
        self.settings = state.settings
        self.session = session
        self.inbound: asyncio.Queue[Any] = asyncio.Queue(maxsize=self.settings.ws_queue_frames)
        self.outbound: asyncio.Queue[Message] = asyncio.Queue()
        self.corrected_queued = 0
        self.dropped_in = 0
        self.dropped_in_capture = 0
        self.dropped_out = 0
        self.binary = False
        self.searches: set[asyncio.Task[None]] = set()

    def send(self, message: Message) -> None:
        if message.get("type") == "corrected":
            if self.corrected_queued >= self.settings.ws_queue_frames:
                self.dropped_out += 1
                return
            self.corrected_queued += 1
        elif self.outbound.qsize() - self.corrected_queued >= _IMPORTANT_BACKLOG:
            raise _CloseError(CLOSE_POLICY, "the client is not reading its messages")
        self.outbound.put_nowait(message)

    async def reader(self) -> None:
        idle = self.settings.ws_idle_timeout_s
        while True:
            try:
                message = await asyncio.wait_for(self.ws.receive(), timeout=idle)
            except TimeoutError:
                raise _CloseError(CLOSE_NORMAL, f"no message for {idle:g} s") from None
            if message["type"] == "websocket.disconnect":
                return
            decoded, binary = _decode(message, self.settings.ws_max_message_bytes)
            self.binary = binary
            is_frame = isinstance(decoded, dict) and decoded.get("type") == "frame"
            if is_frame:
                self.state.metrics.ws_frames.inc()
                try:
                    self.inbound.put_nowait(decoded)
                except asyncio.QueueFull:
                    self.dropped_in += 1
                    self.dropped_in_capture += int(self.session.capturing)
                    self.state.metrics.ws_dropped.inc()
            else:
                await self.inbound.put(decoded)

    async def processor(self) -> None:
        while True:
            message = await self.inbound.get()
            if self.dropped_in:
                self.send(
                    {
                        "type": "warning",
                        "code": "frames_dropped",
                        "dropped": self.dropped_in,
                        "dropped_during_capture": self.dropped_in_capture,
                        "detail": "frames arrived faster than the server processed them",
                    }
                )
                self.dropped_in = self.dropped_in_capture = 0
            if isinstance(message, dict) and message.get("type") == "invalid":
                self.send({"type": "error", "error": "BadMessage", "detail": message["detail"]})
                continue
            start = time.perf_counter()
            replies, search = self.session.handle(message)
            if isinstance(message, dict) and message.get("type") == "frame":
                self.state.metrics.ws_frame_seconds.observe(time.perf_counter() - start)
            for reply in replies:
                self.send(reply)
            if search is not None:
                task = asyncio.create_task(self.search(search))
                self.searches.add(task)
                task.add_done_callback(self.searches.discard)

    async def search(self, request: SearchRequest) -> None:
        try:
            with self.state.holder.use() as index:
                body = await run_in_threadpool(_search, index, request, self.state)
            self.state.metrics.queries.labels("stream").inc()
            self.send({"type": "results", **body})
        except (MotionError, ServiceError) as exc:
            _status, kind = status_of(exc)
            detail = exc.detail if isinstance(exc, ServiceError) else str(exc)
            self.send({"type": "error", **error_body(kind, detail)})

    async def sender(self) -> None:
        while True:
            message = await self.outbound.get()
            if message.get("type") == "corrected":
                self.corrected_queued -= 1
            if self.dropped_out and message.get("type") != "corrected":
                await self._write(
                    {
                        "type": "warning",
                        "code": "corrected_frames_dropped",
                        "dropped": self.dropped_out,
                        "detail": "the client read more slowly than frames were corrected",
                    }
                )
                self.dropped_out = 0
            await self._write(message)

    async def _write(self, message: Message) -> None:
        # A client that stops reading blocks the send once the socket buffers are full: give up
        # on it rather than hold its slot (and the server's shutdown) for ever.
        timeout = self.settings.ws_send_timeout_s
        try:
            await asyncio.wait_for(self._send(message), timeout=timeout)
        except TimeoutError:
            reason = f"the client read nothing for {timeout:g} s"
            raise _CloseError(CLOSE_POLICY, reason) from None

    async def _send(self, message: Message) -> None:
        if self.binary:
            await self.ws.send_bytes(msgpack.packb(message, use_bin_type=True))
        else:
            await self.ws.send_text(json.dumps(message, separators=(",", ":")))


def _search(index: Any, request: SearchRequest, state: AppState) -> dict[str, Any]:
    limits = search_service.query_limits(state.settings)
    motion = search_service.motion_from_frames(
        request.records, fps=None, limits=limits, name="capture", floor=request.floor
    )
    return search_service.run_search(
        index=index,
        motion=motion,
        k=request.k,
        method=request.method,
        body=request.body,
        subsequence=request.subsequence,
        query={"name": "capture", "reason": request.reason},
        roots=path_roots(state.settings),
    )


def _close_code(exc: ServiceError) -> int:
    if isinstance(exc, UnauthorisedError):
        return CLOSE_UNAUTHORISED
    if isinstance(exc, RateLimitedError):
        return CLOSE_RATE_LIMITED
    return CLOSE_FORBIDDEN


@router.websocket("/v1/stream")
async def stream(websocket: WebSocket) -> None:
    """Kinect frames in; gestures, capture events, search results and corrected frames out."""
    state: AppState = websocket.app.state.mocap
    settings = state.settings
    token = websocket.query_params.get("api_key") or websocket.headers.get("x-api-key")
    await websocket.accept()
    try:
        authorise(state, token, "search")
    except ServiceError as exc:
        await websocket.close(code=_close_code(exc), reason=exc.detail[:120])
        return
    if state.stream_connections >= settings.ws_max_connections:
        await websocket.close(code=CLOSE_TRY_LATER, reason="too many streams; try again later")
        return
    state.stream_connections += 1
    state.metrics.ws_connections.inc()
    corrector = None
    factory = state.corrector_factory
    if factory is not None:
        corrector = factory()
    session = StreamSession(
        max_capture_frames=min(settings.max_query_frames, int(settings.ws_max_capture_s * 30)),
        corrector=corrector,
    )
    conn = _Connection(websocket, state, session)
    conn.send(
        {
            "type": "ready",
            "protocol": 1,
            "queue_frames": settings.ws_queue_frames,
            "max_message_bytes": settings.ws_max_message_bytes,
            "max_capture_frames": session.max_capture_frames,
            "correction": corrector is not None,
        }
    )
    tasks = [
        asyncio.create_task(conn.reader(), name="reader"),
        asyncio.create_task(conn.processor(), name="processor"),
        asyncio.create_task(conn.sender(), name="sender"),
    ]
    code, reason = CLOSE_NORMAL, ""
    try:
        done, _pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        for task in done:
            failure = task.exception()
            if isinstance(failure, _CloseError):
                code, reason = failure.code, failure.reason
            elif isinstance(failure, WebSocketDisconnect):
                code = -1
            elif failure is not None:
                log.error("stream failed", exc_info=failure)
                code, reason = CLOSE_INTERNAL, "internal error"
        if tasks[0] in done and tasks[0].exception() is None:
            code = -1  # the client closed the connection
    finally:
        # The slot is freed first, however the socket died; nothing below may block for long.
        state.stream_connections -= 1
        state.metrics.ws_connections.dec()
        pending = [*tasks, *conn.searches]
        for task in pending:
            task.cancel()
        await asyncio.wait(pending, timeout=_CLOSE_WAIT_S)
        if code != -1 and websocket.client_state == WebSocketState.CONNECTED:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(websocket.close(code=code, reason=reason), _CLOSE_WAIT_S)
