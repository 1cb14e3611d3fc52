"""Refuse request bodies above a size limit while they stream in (chunked or not).

A pure ASGI middleware: a ``Content-Length`` above the limit is refused before the body is read;
otherwise the bytes are counted as they arrive, and the request is answered with 413 as soon as
the count passes the limit. The application then sees a disconnect and whatever it tries to send
is dropped, so the client gets exactly one response.
"""

from __future__ import annotations

import json
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send


def _too_large(limit: int) -> list[Message]:
    body = json.dumps(
        {"error": "PayloadTooLarge", "detail": f"the request body exceeds {limit} bytes"}
    ).encode()
    return [
        {
            "type": "http.response.start",
            "status": 413,
            "headers": [
                (b"content-type", b"application/json"),
                (b"content-length", str(len(body)).encode()),
                (b"connection", b"close"),
            ],
        },
        {"type": "http.response.body", "body": body},
    ]


class BodySizeLimitMiddleware:
    """Answer 413 to bodies larger than ``max_bytes`` (or than ``path_limits[path]`` on a path
    listed there, e.g. the uploads route, which takes model files)."""

    def __init__(
        self, app: ASGIApp, *, max_bytes: int, path_limits: dict[str, int] | None = None
    ) -> None:
        self.app = app
        self.max_bytes = max_bytes
        self.path_limits = dict(path_limits or {})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.path_limits.get(scope.get("path", ""), self.max_bytes)
        for name, value in scope.get("headers", []):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = -1
                if declared > limit:
                    await _refuse(send, limit)
                    return
        state: dict[str, Any] = {"received": 0, "refused": False, "started": False}

        async def limited_receive() -> Message:
            if state["refused"]:
                return {"type": "http.disconnect"}
            message = await receive()
            if message["type"] == "http.request":
                state["received"] += len(message.get("body", b""))
                if state["received"] > limit:
                    state["refused"] = True
                    if not state["started"]:
                        for out in _too_large(limit):
                            await send(out)
                        state["started"] = True
                    return {"type": "http.disconnect"}
            return message

        async def guarded_send(message: Message) -> None:
            if state["refused"]:
                return
            if message["type"] == "http.response.start":
                state["started"] = True
            await send(message)

        try:
            await self.app(scope, limited_receive, guarded_send)
        except Exception:
            if not state["refused"]:
                raise


async def _refuse(send: Send, limit: int) -> None:
    for out in _too_large(limit):
        await send(out)
