"""The one JSON decoder of the server: strict numbers, a nesting bound, for routes and the stream.

Python's ``json`` recurses once per nesting level, so ``[`` × 1,000 raises ``RecursionError``
(a 500, or a dead websocket). Bodies are checked for their depth first, by a linear scan that
skips strings, and refused with a :class:`json.JSONDecodeError` (FastAPI turns it into its 422
``json_invalid``; :func:`service.search.parse_json` into a ``MotionFormat`` 422).
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Coroutine
from typing import Any

from fastapi import Request, Response
from fastapi.routing import APIRoute

MAX_JSON_DEPTH = 64
"""Deepest nesting of arrays and objects any body or stream message may have."""

_TOKENS = re.compile(rb'"(?:[^"\\]|\\.)*"|[\[\]{}]', re.DOTALL)


def _reject_constant(token: str) -> float:
    raise ValueError(f"{token} is not a JSON number")


def json_depth(body: bytes) -> int:
    """The deepest nesting of arrays and objects in ``body`` (strings are skipped)."""
    depth = deepest = 0
    for match in _TOKENS.finditer(body):
        token = match.group()
        if token in (b"[", b"{"):
            depth += 1
            deepest = max(deepest, depth)
        elif token in (b"]", b"}"):
            depth -= 1
    return deepest


def value_depth(value: Any) -> int:
    """The nesting depth of decoded lists and dicts (iterative: safe on any depth)."""
    deepest = 0
    stack: list[tuple[Any, int]] = [(value, 0)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict):
            children: Any = item.values()
        elif isinstance(item, list | tuple):
            children = item
        else:
            continue
        deepest = max(deepest, depth + 1)
        stack.extend((child, depth + 1) for child in children)
    return deepest


def loads_bounded(body: bytes | str, *, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """Strict JSON (no ``NaN``/``Infinity``) nested at most ``max_depth`` deep.

    Raises
    ------
    json.JSONDecodeError
        Not JSON, or nested deeper than ``max_depth``.
    UnicodeDecodeError
        Bytes that are not UTF-8.
    """
    raw = body.encode() if isinstance(body, str) else body
    depth = json_depth(raw)
    if depth > max_depth:
        text = raw[:64].decode("utf-8", "replace")
        raise json.JSONDecodeError(f"nested {depth} levels deep; the limit is {max_depth}", text, 0)
    try:
        return json.loads(raw, parse_constant=_reject_constant)
    except RecursionError:  # unreachable after the depth check; kept as the last guard
        raise json.JSONDecodeError("nested too deep", "", 0) from None


class BoundedJSONRequest(Request):
    """A request whose ``json()`` is :func:`loads_bounded` (FastAPI's body parsing calls it)."""

    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            self._json = loads_bounded(await self.body())
        return self._json


class BoundedJSONRoute(APIRoute):
    """The route class of every router: JSON bodies are decoded by :func:`loads_bounded`."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def bounded(request: Request) -> Response:
            return await handler(BoundedJSONRequest(request.scope, request.receive))

        return bounded
