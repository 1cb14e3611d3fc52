"""Library admin: add clips by upload, remove clips, index info and reload."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query, Request
from pydantic import Field
from starlette.concurrency import run_in_threadpool

from schemas.api import AddClipsResponse, IndexInfo, RemoveClipsRequest, RemoveClipsResponse
from service import library_admin
from service.deps import AdminKey, HolderDep, IngestKey, SearchKey, SettingsDep, StateDep
from service.json_body import BoundedJSONRoute
from service.paths import path_roots, public_path, public_text
from service.routers.clips import ClipId, clip_out
from service.routers.common import errors, files_body, read_uploads

router = APIRouter(prefix="/v1", tags=["library"], route_class=BoundedJSONRoute)


@router.post(
    "/clips",
    response_model=AddClipsResponse,
    status_code=201,
    responses=errors(400, 409, 413, 415, 503),
    openapi_extra=files_body("BVH, TRC or Kinect JSON-lines files"),
    summary="Add clips to the library (scope ingest)",
)
async def add_clips(
    request: Request,
    state: StateDep,
    settings: SettingsDep,
    _key: IngestKey,
    label: Annotated[str | None, Query(max_length=200)] = None,
    tag: Annotated[
        list[Annotated[str, Field(min_length=1, max_length=100)]] | None, Query(max_length=20)
    ] = None,
) -> AddClipsResponse:
    uploads = await read_uploads(request, settings)
    roots = path_roots(settings)

    def work() -> AddClipsResponse:
        with state.ingest_lock:
            report = library_admin.add_uploads(
                holder=state.holder,
                uploads=uploads,
                data_dir=settings.data_dir,
                label=label,
                tags=tag or (),
            )
        with state.holder.use() as index:
            added = [clip_out(r, roots=roots) for r in index.bundle.records(report.added)]
        body = report.as_dict()
        return AddClipsResponse(
            added=added,
            duplicates=[
                {**d, "file": public_path(d["file"], roots=roots)} for d in body["duplicates"]
            ],
            skipped=[
                {
                    "file": public_path(s["file"], roots=roots),
                    "reason": public_text(s["reason"], path=s["file"], roots=roots),
                }
                for s in body["skipped"]
            ],
            seconds=body["seconds"],
        )

    return await run_in_threadpool(work)


def _remove(state: Any, ids: list[int]) -> RemoveClipsResponse:
    with state.ingest_lock:
        removed = library_admin.remove_clips(holder=state.holder, ids=ids)
    with state.holder.use() as index:
        return RemoveClipsResponse(removed=removed, clips=len(index))


@router.delete(
    "/clips/{clip_id:int}",
    response_model=RemoveClipsResponse,
    responses=errors(404, 503),
    summary="Remove a clip (scope ingest)",
)
async def remove_clip(clip_id: ClipId, state: StateDep, _key: IngestKey) -> RemoveClipsResponse:
    return await run_in_threadpool(_remove, state, [clip_id])


@router.post(
    "/clips/remove",
    response_model=RemoveClipsResponse,
    responses=errors(404, 503),
    summary="Remove several clips (scope ingest)",
)
async def remove_many(
    body: RemoveClipsRequest, state: StateDep, _key: IngestKey
) -> RemoveClipsResponse:
    return await run_in_threadpool(_remove, state, list(dict.fromkeys(body.ids)))


def index_info(holder: Any) -> IndexInfo:
    with holder.use() as index:
        manifest = index.bundle.manifest
        return IndexInfo(
            path=holder.index_dir.name,
            clips=len(index),
            method=index.bundle.method,
            created=manifest.get("created"),
            updated=manifest.get("updated"),
            generation=holder.generation,
        )


@router.get("/index", response_model=IndexInfo, responses=errors(503), summary="The loaded index")
def get_index_info(holder: HolderDep, _key: SearchKey) -> IndexInfo:
    return index_info(holder)


@router.post(
    "/index/reload",
    response_model=IndexInfo,
    responses=errors(503),
    summary="Load the bundle again (scope admin); requests in flight finish on the old one",
)
async def reload_index(holder: HolderDep, _key: AdminKey) -> IndexInfo:
    await run_in_threadpool(holder.reload)
    return index_info(holder)
