"""``POST /v1/search/variants``: “more like this”, a search whose best results of one skeleton
train a ``synthesis`` job (:mod:`service.search_variants`). Needs the ``search`` and ``jobs``
scopes."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Header, Query, Request
from fastapi.responses import JSONResponse
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool

from indexer.methods import Method
from schemas.api import ClipFilterIn
from service import search as search_service
from service import search_variants as variants
from service.deps import IndexDep, SearchJobsKey, SettingsDep, StateDep
from service.errors import InvalidRequestError, UnsupportedMediaTypeError
from service.json_body import BoundedJSONRoute
from service.paths import path_roots
from service.routers.common import BodyQueryParam, errors, filter_params
from service.routers.search import _upload, _validation_detail

router = APIRouter(prefix="/v1", tags=["search"], route_class=BoundedJSONRoute)

VARIANTS_BODY: dict[str, Any] = {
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
                            "description": "The query: a BVH, TRC, Kinect JSON-lines or AMC file",
                        },
                        "skeleton": {
                            "type": "string",
                            "format": "binary",
                            "description": "The ASF skeleton of an AMC `file` (required with one)",
                        },
                    },
                }
            },
            "application/json": {"schema": {"$ref": "#/components/schemas/VariantsRequest"}},
        },
    }
}

IdempotencyKey = Annotated[
    str | None,
    Header(
        alias="Idempotency-Key",
        min_length=1,
        max_length=200,
        description="The same key again (with the same chosen clips and settings) returns the "
        "same job",
    ),
]


def options_params(
    k: Annotated[
        int, Query(ge=variants.MIN_K, le=variants.MAX_K, description="Most examples to train on")
    ] = variants.DEFAULT_K,
    candidates: Annotated[
        int | None,
        Query(
            ge=variants.MIN_K,
            le=variants.MAX_CANDIDATES,
            description="Search results grouped by skeleton (default 4 k; at least k)",
        ),
    ] = None,
    method: Annotated[Method | None, Query(description="Ranking method")] = None,
    group: Annotated[
        variants.SkeletonGroup,
        Query(description="`largest`: the skeleton most candidates share; `best`: the best hit's"),
    ] = "largest",
    variants_: Annotated[
        int, Query(alias="variants", ge=1, le=200, description="Variants to write")
    ] = 5,
    seconds: Annotated[
        float, Query(gt=0.0, le=120.0, description="Length of each variant (s)")
    ] = 5.0,
    seed: Annotated[int, Query(ge=0, le=2**32 - 1)] = 0,
    loop: Annotated[bool, Query(description="Each variant's end joins its start")] = False,
    body_part: BodyQueryParam = None,
    subsequence: Annotated[
        bool,
        Query(
            description="Not taken here: `true` is a 422 `SubsequenceVariants` (the job trains "
            "on whole clips; a subsequence hit is a stretch of one)"
        ),
    ] = False,
) -> variants.VariantsOptions:
    return variants.VariantsOptions(
        k=k,
        candidates=candidates,
        method=method,
        group=group,
        variants=variants_,
        seconds=seconds,
        seed=seed,
        loop=loop,
        body=body_part,
        subsequence=subsequence,
    )


@router.post(
    "/search/variants",
    response_model=variants.VariantsSubmitted,
    status_code=202,
    responses={
        200: {
            "model": variants.VariantsSubmitted,
            "description": "An existing job (same Idempotency-Key and parameters)",
        },
        **errors(400, 404, 409, 413, 415, 503),
    },
    openapi_extra=VARIANTS_BODY,
    summary="More like this: variants trained on the query's closest clips of one skeleton",
    description=(
        "Search the library with the query (multipart `file` — BVH, TRC, Kinect JSON lines, or "
        "AMC with `skeleton` —, or JSON `VariantsRequest` with a library `clip_id` or Kinect "
        "`frames`), group the best `candidates` results by skeleton, and submit a `synthesis` "
        "job trained on the best `k` clips of one skeleton (`group`). 202 with the job (poll "
        "`status_url`, fetch `result_url`), the chosen clips with their scores and the "
        "candidates passed over with the reason. Fewer than two clips of one skeleton: 422 "
        "`TooFewExamples`. `body` searches on a part of the body (`right-arm`, …; the job "
        "trains on the chosen clips' whole bodies); `subsequence=true` is a 422 "
        "`SubsequenceVariants` (the job trains on whole clips). Query parameters apply to both "
        "forms; a JSON body's own fields take precedence. Needs the `search` and `jobs` scopes."
    ),
)
async def search_variants(
    request: Request,
    index: IndexDep,
    settings: SettingsDep,
    state: StateDep,
    key: SearchJobsKey,
    filters: Annotated[ClipFilterIn, Depends(filter_params)],
    options: Annotated[variants.VariantsOptions, Depends(options_params)],
    idempotency_key: IdempotencyKey = None,
) -> JSONResponse:
    limits = search_service.query_limits(settings)
    roots = path_roots(settings)
    content_type = request.headers.get("content-type", "").split(";")[0].strip().lower()
    plan: variants.Plan
    if content_type == "multipart/form-data":
        options.check()  # a bad candidates/k pair or body is refused before the upload is read
        data, filename, skeleton = await _upload(request, settings.max_upload_bytes)
        state.metrics.queries.labels("upload").inc()
        plan = await run_in_threadpool(
            variants.plan_for_upload,
            index=index,
            data=data,
            filename=filename,
            skeleton=skeleton,
            options=options,
            filters=search_service.clip_filter(filters),
            limits=limits,
            roots=roots,
        )
    elif content_type == "application/json":
        raw = search_service.parse_json(await request.body(), name="body")
        try:
            body = variants.VariantsRequest.model_validate(raw)
        except ValidationError as exc:
            raise InvalidRequestError(_validation_detail(exc)) from exc
        chosen = body.model_fields_set & set(variants.VariantsOptions.model_fields)
        if body.body is None:  # a null body leaves the query parameter's, as on /v1/search
            chosen.discard("body")
        options = options.model_copy(update={name: getattr(body, name) for name in chosen})
        options.check()
        chosen_filters = search_service.clip_filter(
            body.filters if body.filters is not None else filters
        )
        if body.clip_id is not None:
            plan = await run_in_threadpool(
                variants.plan_for_clip,
                index=index,
                clip_id=body.clip_id,
                options=options,
                filters=chosen_filters,
                roots=roots,
            )
        else:
            assert body.frames is not None
            state.metrics.queries.labels("frames").inc()
            plan = await run_in_threadpool(
                variants.plan_for_frames,
                index=index,
                records=[f.model_dump() for f in body.frames],
                fps=body.fps,
                options=options,
                filters=chosen_filters,
                limits=limits,
                roots=roots,
            )
    else:
        raise UnsupportedMediaTypeError(
            f"content type {content_type or '(none)'}: send multipart/form-data or application/json"
        )
    out = await run_in_threadpool(
        variants.submit_variants,
        engine=state.engine,
        plan=plan,
        options=options,
        owner_key_id=key.id,
        idempotency_key=idempotency_key,
        enqueuer=state.enqueuer,
        roots=roots,
    )
    status = 202 if out["created"] else 200
    return JSONResponse(out, status_code=status, headers={"Location": out["status_url"]})
