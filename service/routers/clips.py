"""The library's clips: list, metadata, original BVH, normalised motion, filmstrip, similar."""

from __future__ import annotations

import functools
import tempfile
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Response
from fastapi import Path as PathParam
from fastapi.responses import FileResponse
from starlette.concurrency import run_in_threadpool

from indexer.body import parse_body
from indexer.catalog import ClipRecord
from indexer.methods import Method
from motion.bvh_export import positions_to_bvh
from motion.formats.bvh import format_bvh
from motion.plot import plot_filmstrip
from motion.skeleton import BONES, JOINTS
from schemas.api import ClipFilterIn, ClipOut, ClipPage, MotionOut, SearchResponse
from service import search as search_service
from service.deps import IndexDep, SearchKey, SettingsDep
from service.errors import NotFoundError
from service.json_body import BoundedJSONRoute
from service.paths import path_roots, public_path
from service.routers.common import BodyQueryParam, SubsequenceParam, errors, filter_params

router = APIRouter(prefix="/v1/clips", tags=["clips"], route_class=BoundedJSONRoute)
ClipId = Annotated[int, PathParam(ge=0, le=2**62, description="Clip id")]
_plot_lock = threading.Lock()


def clip_out(record: ClipRecord, *, roots: Sequence[Path] = ()) -> ClipOut:
    """A catalog record as the API shows it (its source path made public)."""
    return ClipOut(
        id=record.id,
        label=record.label,
        tags=list(record.tags),
        source_path=public_path(record.source_path, roots=roots),
        content_hash=record.content_hash,
        skeleton=record.skeleton,
        fps=record.fps,
        frames=record.frames,
        duration_s=record.duration_s,
        added=record.added,
    )


@router.get("", response_model=ClipPage, responses=errors(503), summary="Clips, by page")
def list_clips(
    index: IndexDep,
    settings: SettingsDep,
    _key: SearchKey,
    filters: Annotated[ClipFilterIn, Depends(filter_params)],
    offset: Annotated[int, Query(ge=0, le=2**31)] = 0,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
) -> ClipPage:
    limit = min(limit, settings.max_page)
    where = search_service.clip_filter(filters)
    records = index.bundle.clips(
        label=filters.label,
        tags=filters.tags,
        source_contains=filters.source_contains,
        min_duration=filters.min_duration,
        max_duration=filters.max_duration,
        limit=limit,
        offset=offset,
    )
    total = int(index.bundle.ids_matching(where).size)
    roots = path_roots(settings)
    items = [clip_out(r, roots=roots) for r in records]
    return ClipPage(items=items, total=total, offset=offset, limit=limit)


@router.get(
    "/{clip_id:int}", response_model=ClipOut, responses=errors(404, 503), summary="One clip"
)
def get_clip(clip_id: ClipId, index: IndexDep, settings: SettingsDep, _key: SearchKey) -> ClipOut:
    return clip_out(index.bundle.clip(clip_id), roots=path_roots(settings))


def _source(record: ClipRecord) -> Path:
    path = Path(record.source_path)
    if not path.is_file():
        raise NotFoundError(f"clip {record.id}: its source file is no longer on the server")
    return path


@router.get(
    "/{clip_id:int}/bvh",
    response_class=Response,
    responses={
        200: {"content": {"text/plain": {"schema": {"type": "string"}}}, "description": "BVH"},
        **errors(404, 503),
    },
    summary="The clip as BVH: the original file, or converted from the common skeleton",
)
def get_bvh(clip_id: ClipId, index: IndexDep, _key: SearchKey) -> Response:
    record = index.bundle.clip(clip_id)
    path = _source(record)
    filename = f"{path.stem}.bvh"
    headers = {"Content-Disposition": f'attachment; filename="{filename}"'}
    if path.suffix.lower() == ".bvh":
        return FileResponse(path, media_type="text/plain", headers=headers)
    motion = search_service.load_clip_motion(record.source_path)
    text = format_bvh(positions_to_bvh(motion.world_positions, fps=motion.fps))
    return Response(text, media_type="text/plain", headers=headers)


@router.get(
    "/{clip_id:int}/motion",
    response_model=MotionOut,
    responses=errors(404, 503),
    summary="The normalised 20-joint motion, for viewers",
)
def get_motion(
    clip_id: ClipId,
    index: IndexDep,
    _key: SearchKey,
    stride: Annotated[int, Query(ge=1, le=1000, description="Every n-th frame")] = 1,
) -> MotionOut:
    record = index.bundle.clip(clip_id)
    motion = search_service.load_clip_motion(str(_source(record)))
    frames = motion.positions[::stride].round(3).tolist()
    return MotionOut(
        id=clip_id,
        fps=motion.fps / stride,
        joints=list(JOINTS),
        bones=[[int(a), int(b)] for a, b in BONES],
        frames=frames,
    )


@functools.lru_cache(maxsize=64)
def _filmstrip_png(source: str, content_hash: str, label: str, clip_id: int, panels: int) -> bytes:
    """Rendered once per clip content and panel count (rendering takes a second or more)."""
    del content_hash  # part of the cache key: a changed file is a new entry
    motion = search_service.load_clip_motion(source)
    with tempfile.TemporaryDirectory() as tmp, _plot_lock:
        out = plot_filmstrip(
            motion.positions,
            Path(tmp) / "filmstrip.png",
            fps=motion.fps,
            title=f"clip {clip_id} {label}".strip(),
            n_panels=panels,
        )
        return out.read_bytes()


@router.get(
    "/{clip_id:int}/filmstrip.png",
    response_class=Response,
    responses={
        200: {"content": {"image/png": {"schema": {"type": "string", "format": "binary"}}}},
        **errors(404, 503),
    },
    summary="A PNG filmstrip of the clip",
)
async def get_filmstrip(
    clip_id: ClipId,
    index: IndexDep,
    _key: SearchKey,
    panels: Annotated[int, Query(ge=1, le=16)] = 8,
) -> Response:
    record = index.bundle.clip(clip_id)
    source = str(_source(record))
    png = await run_in_threadpool(
        _filmstrip_png, source, record.content_hash, record.label or "", record.id, panels
    )
    return Response(png, media_type="image/png")


@router.get(
    "/{clip_id:int}/similar",
    response_model=SearchResponse,
    responses=errors(400, 404, 503),
    summary="Query by example: the clips most like this one",
    description=(
        "The clip's own motion as the query, the clip itself left out. `body` restricts the "
        "matching to a part of the body, and `subsequence` searches inside the clips, as on "
        "`POST /v1/search`."
    ),
)
def similar(
    clip_id: ClipId,
    index: IndexDep,
    settings: SettingsDep,
    _key: SearchKey,
    filters: Annotated[ClipFilterIn, Depends(filter_params)],
    k: Annotated[int, Query(ge=1, le=1000)] = 20,
    method: Annotated[Method | None, Query(description="Ranking method")] = None,
    body_part: BodyQueryParam = None,
    subsequence: SubsequenceParam = False,
) -> dict[str, Any]:
    part = parse_body(body_part)  # a bad part is a 422 before the clip is read
    return search_service.search_similar(
        index=index,
        clip_id=clip_id,
        k=min(k, settings.max_k),
        method=method,
        filters=search_service.clip_filter(filters),
        roots=path_roots(settings),
        body=part,
        subsequence=subsequence,
    )
