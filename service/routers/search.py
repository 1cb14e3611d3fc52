"""``POST /v1/search``: rank the library's clips by similarity to an uploaded or streamed query."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Query, Request
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile

from indexer.body import Body, parse_body
from indexer.methods import Method
from schemas.api import ClipFilterIn, FramesSearchRequest, SearchResponse
from service import search as search_service
from service.deps import IndexDep, SearchKey, SettingsDep, StateDep
from service.errors import BadRequestError, InvalidRequestError, UnsupportedMediaTypeError
from service.json_body import BoundedJSONRoute
from service.paths import path_roots
from service.routers.common import BodyQueryParam, SubsequenceParam, errors, filter_params

router = APIRouter(prefix="/v1", tags=["search"], route_class=BoundedJSONRoute)

SEARCH_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file"],
                    "properties": {
                        "file": {
                            "type": "string",
                            "format": "binary",
                            "description": "A BVH, TRC, Kinect JSON-lines or AMC file",
                        },
                        "skeleton": {
                            "type": "string",
                            "format": "binary",
                            "description": (
                                "The ASF skeleton of an AMC `file` (required with one: without "
                                "it the search is a 422 `MotionFormat`); ignored for other formats"
                            ),
                        },
                    },
                }
            },
            "application/json": {"schema": {"$ref": "#/components/schemas/FramesSearchRequest"}},
        },
    }
}


async def _upload(
    request: Request, max_bytes: int
) -> tuple[bytes, str, search_service.NamedBytes | None]:
    """The ``file`` part (data, file name) and the optional ``skeleton`` part of the body."""
    form = await request.form(max_files=2, max_fields=4, max_part_size=max_bytes)
    try:
        file = form.get("file")
        if not isinstance(file, UploadFile):
            raise BadRequestError("the multipart body needs a file part named 'file'")
        data = await file.read()
        part = form.get("skeleton")
        skeleton: search_service.NamedBytes | None = None
        if isinstance(part, UploadFile):
            skeleton = (await part.read(), part.filename or "skeleton.asf")
        elif isinstance(part, str):  # sent as a form field rather than a file
            skeleton = (part.encode("utf-8"), "skeleton.asf")
        return data, file.filename or "upload", skeleton
    finally:
        await form.close()


@router.post(
    "/search",
    response_model=SearchResponse,
    responses=errors(400, 413, 415, 503),
    openapi_extra=SEARCH_BODY,
    summary="Clips that move like the query",
    description=(
        "Send a motion file as multipart (`file`, and for an AMC file its ASF skeleton as "
        "`skeleton`) or Kinect frames as JSON "
        "(`FramesSearchRequest`). `score` is a distance: lower is more similar. Query "
        "parameters apply to both; a JSON body's own `k`, `method`, `filters` and `body` take "
        "precedence. `body` restricts the matching to a part of the body (`arms`, `right-arm`, "
        "…)."
    ),
)
async def search(
    request: Request,
    index: IndexDep,
    settings: SettingsDep,
    state: StateDep,
    _key: SearchKey,
    filters: Annotated[ClipFilterIn, Depends(filter_params)],
    k: Annotated[int, Query(ge=1, le=1000, description="Results to return")] = 20,
    method: Annotated[Method | None, Query(description="Ranking method")] = None,
    body_part: BodyQueryParam = None,
    subsequence: SubsequenceParam = False,
) -> dict[str, Any]:
    part = parse_body(body_part)  # a bad part is a 422 before the upload is read
    limits = search_service.query_limits(settings)
    k = min(k, settings.max_k)
    content_type = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if content_type == "multipart/form-data":
        data, filename, skeleton = await _upload(request, settings.max_upload_bytes)
        state.metrics.queries.labels("upload").inc()
        return await run_in_threadpool(
            search_service.search_upload,
            index=index,
            data=data,
            filename=filename,
            skeleton=skeleton,
            k=k,
            method=method,
            filters=search_service.clip_filter(filters),
            limits=limits,
            roots=path_roots(settings),
            body=part,
            subsequence=subsequence,
        )
    if content_type == "application/json":
        raw = search_service.parse_json(await request.body(), name="body")
        try:
            body = FramesSearchRequest.model_validate(raw)
        except ValidationError as exc:
            raise InvalidRequestError(_validation_detail(exc)) from exc
        state.metrics.queries.labels("frames").inc()
        records = [f.model_dump() for f in body.frames]
        chosen_filters = body.filters if body.filters is not None else filters
        if body.body is not None:  # the body's own part wins, as its k, method and filters do
            part = parse_body(body.body)
        return await run_in_threadpool(
            _search_frames,
            index=index,
            records=records,
            fps=body.fps,
            k=min(body.k, settings.max_k) if "k" in body.model_fields_set else k,
            method=body.method or method,
            filters=chosen_filters,
            limits=limits,
            roots=path_roots(settings),
            body=part,
            subsequence=subsequence if body.subsequence is None else body.subsequence,
        )
    raise UnsupportedMediaTypeError(
        f"content type {content_type or '(none)'}: send multipart/form-data or application/json"
    )


def _search_frames(
    *,
    index: Any,
    records: list[dict[str, Any]],
    fps: float | None,
    k: int,
    method: Method | None,
    filters: ClipFilterIn,
    limits: Any,
    roots: Sequence[Path],
    body: Body,
    subsequence: bool,
) -> dict[str, Any]:
    motion = search_service.motion_from_frames(records, fps=fps, limits=limits, name="body")
    return search_service.run_search(
        index=index,
        motion=motion,
        k=k,
        method=method,
        filters=search_service.clip_filter(filters),
        query={"name": "frames"},
        roots=roots,
        body=body,
        subsequence=subsequence,
    )


def _validation_detail(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors()[:5]:
        loc = ".".join(str(p) for p in err.get("loc", ()))
        parts.append(f"{loc}: {err.get('msg')}")
    more = exc.error_count() - len(parts)
    return "; ".join(parts) + (f" (and {more} more)" if more > 0 else "")
