"""The browser viewer (docs/viewer.md): its page, three.js from ``node_modules``, and two helpers.

* ``GET /`` redirects to ``/viewer/``; ``GET /viewer/{file}`` serves the page's own files from
  ``service/viewer/`` and ``GET /viewer/vendor/three/{file}`` three.js as ``npm ci`` installed it
  (no CDN, no vendored copy). No key is needed for these: they hold no data (like ``/docs``);
  the page asks for a key and sends it with every API call.
* ``POST /viewer/motion`` (``search`` scope): an uploaded BVH, TRC or Kinect recording as the
  normalised 20-joint motion, so the page can draw a query or a synthesised variant.
* ``/viewer/live/bridge``: the stream of ``/v1/stream`` itself (same protocol, key and limits),
  with every message in and out copied to the pages watching ``/viewer/live/watch``.

None of these is in the OpenAPI document: they serve the viewer, not API clients.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from pathlib import Path
from typing import Any

import msgpack
from fastapi import APIRouter, FastAPI, Request, WebSocket
from fastapi.responses import FileResponse, RedirectResponse
from pydantic import BaseModel, Field
from starlette.concurrency import run_in_threadpool
from starlette.types import Message, Receive, Send

from motion.limits import ReadLimits
from motion.skeleton import BONES, JOINTS
from service import search as search_service
from service.deps import SearchKey, SettingsDep, authorise
from service.errors import (
    NotFoundError,
    NotReadyError,
    ServiceError,
    UnsupportedMediaTypeError,
)
from service.routers import stream as stream_router
from service.routers.search import _upload

PAGE_DIR = Path(__file__).resolve().parent.parent / "viewer"
"""The page's HTML, JavaScript and CSS."""
MODULES_DIR = Path(__file__).resolve().parents[2] / "node_modules"
"""Where ``npm ci`` installs ``package.json``'s dependencies (three.js) in a checkout; an
installed package (the image) is told by ``MOCAP_NODE_MODULES``."""
THREE_PARTS = ("build", "examples/jsm")
"""The parts of the three package the page may load."""
WATCH_QUEUE = 512
"""Messages a watching page may owe before the oldest are dropped for it."""

router = APIRouter(tags=["viewer"], include_in_schema=False)


class ViewerMotion(BaseModel):
    """An uploaded motion, normalised (centimetres, Y up, facing +Z), for drawing."""

    name: str
    fps: float
    joints: list[str]
    bones: list[list[int]] = Field(description="[parent, child] joint indices")
    frames: list[list[list[float]]] = Field(description="frames × 20 joints × [x, y, z]")


def _inside(root: Path, relative: str) -> Path:
    """``root / relative`` if it is a file within ``root``, else ``NotFound``."""
    target = (root / relative).resolve()
    if not target.is_relative_to(root.resolve()) or not target.is_file():
        raise NotFoundError(f"no viewer file {relative!r}")
    return target


def _media_type(path: Path) -> str | None:
    if path.suffix == ".js":
        return "text/javascript"
    return None


@router.get("/")
def root() -> RedirectResponse:
    return RedirectResponse("/viewer/", status_code=307)


@router.get("/viewer")
def viewer_bare() -> RedirectResponse:
    return RedirectResponse("/viewer/", status_code=307)


@router.get("/viewer/")
def viewer_page() -> FileResponse:
    return FileResponse(PAGE_DIR / "index.html", media_type="text/html")


@router.get("/viewer/vendor/three/{path:path}")
def three_file(path: str, settings: SettingsDep) -> FileResponse:
    package = (settings.node_modules or MODULES_DIR) / "three"
    if not (package / "package.json").is_file():
        raise NotReadyError("three.js is not installed: run `npm ci` (or `make setup`) first")
    if not any(path.startswith(f"{part}/") for part in THREE_PARTS):
        raise NotFoundError(f"no viewer file 'vendor/three/{path}'")
    target = _inside(package, path)
    return FileResponse(target, media_type=_media_type(target))


@router.get("/viewer/skeleton.json")
def skeleton() -> dict[str, Any]:
    """The common skeleton's joints and bones (the Kinect v1 order too)."""
    return {"joints": list(JOINTS), "bones": [[int(a), int(b)] for a, b in BONES]}


@router.get("/viewer/{path:path}")
def page_file(path: str) -> FileResponse:
    target = _inside(PAGE_DIR, path)
    return FileResponse(target, media_type=_media_type(target))


def _motion_out(
    data: bytes, filename: str, skeleton: search_service.NamedBytes | None, limits: ReadLimits
) -> ViewerMotion:
    motion, _asf = search_service.motion_from_upload(
        data, filename=filename, limits=limits, skeleton=skeleton
    )
    return ViewerMotion(
        name=filename,
        fps=motion.fps,
        joints=list(JOINTS),
        bones=[[int(a), int(b)] for a, b in BONES],
        frames=motion.positions.round(2).tolist(),
    )


@router.post("/viewer/motion", response_model=ViewerMotion)
async def upload_motion(request: Request, settings: SettingsDep, _key: SearchKey) -> ViewerMotion:
    """An uploaded motion file (multipart ``file``) as the normalised 20-joint motion."""
    content_type = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if content_type != "multipart/form-data":
        raise UnsupportedMediaTypeError(
            f"content type {content_type or '(none)'}: send multipart/form-data with a 'file'"
        )
    data, filename, skeleton_part = await _upload(request, settings.max_upload_bytes)
    limits = search_service.query_limits(settings)
    return await run_in_threadpool(_motion_out, data, filename, skeleton_part, limits)


class LiveHub:
    """The pages watching the live stream; each has a bounded queue (oldest dropped)."""

    def __init__(self) -> None:
        self.watchers: set[asyncio.Queue[str]] = set()

    def publish(self, direction: str, raw: str | bytes | None) -> None:
        if not self.watchers or raw is None:
            return
        try:
            message = msgpack.unpackb(raw, raw=False) if isinstance(raw, bytes) else json.loads(raw)
        except Exception:
            return
        if not isinstance(message, dict):
            return
        text = json.dumps({"direction": direction, "message": message}, separators=(",", ":"))
        for queue in self.watchers:
            if queue.full():
                with contextlib.suppress(asyncio.QueueEmpty):
                    queue.get_nowait()
            queue.put_nowait(text)


def _hub(websocket: WebSocket) -> LiveHub:
    hub: LiveHub = websocket.app.state.viewer_hub
    return hub


@router.websocket("/viewer/live/bridge")
async def live_bridge(websocket: WebSocket) -> None:
    """``/v1/stream`` for a bridge, its messages copied to the watching pages."""
    hub = _hub(websocket)
    receive: Receive = websocket._receive
    send: Send = websocket._send

    async def tee_receive() -> Message:
        message = await receive()
        if message["type"] == "websocket.receive":
            hub.publish("in", message.get("text") or message.get("bytes"))
        return message

    async def tee_send(message: Message) -> None:
        if message["type"] == "websocket.send":
            hub.publish("out", message.get("text") or message.get("bytes"))
        await send(message)

    await stream_router.stream(WebSocket(websocket.scope, tee_receive, tee_send))


@router.websocket("/viewer/live/watch")
async def live_watch(websocket: WebSocket) -> None:
    """Every message of the bridges' streams, as ``{"direction": "in"|"out", "message"}``."""
    state = websocket.app.state.mocap
    token = websocket.query_params.get("api_key") or websocket.headers.get("x-api-key")
    await websocket.accept()
    try:
        authorise(state, token, "search")
    except ServiceError as exc:
        await websocket.close(code=stream_router._close_code(exc), reason=exc.detail[:120])
        return
    hub = _hub(websocket)
    queue: asyncio.Queue[str] = asyncio.Queue(maxsize=WATCH_QUEUE)
    hub.watchers.add(queue)

    async def forward() -> None:
        await websocket.send_text(json.dumps({"direction": "hub", "message": {"type": "ready"}}))
        while True:
            await websocket.send_text(await queue.get())

    async def drain() -> None:
        while (await websocket.receive())["type"] != "websocket.disconnect":
            pass

    tasks = [asyncio.create_task(forward()), asyncio.create_task(drain())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        hub.watchers.discard(queue)
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)


def install(app: FastAPI) -> None:
    """Serve the viewer from ``app``."""
    app.state.viewer_hub = LiveHub()
    app.include_router(router)
