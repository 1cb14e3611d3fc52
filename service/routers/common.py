"""Pieces several routers share: documented error responses, filter and body parameters."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

from fastapi import Query, Request
from fastapi.concurrency import run_in_threadpool
from pydantic import Field
from starlette.datastructures import UploadFile

from indexer.body import BODY_NAMES
from mocap_common.settings import Settings
from motion.formats import MOTION_SUFFIXES
from schemas.api import ClipFilterIn, ErrorBody
from service.errors import BadRequestError, PayloadTooLargeError, UnsupportedMediaTypeError
from service.library_admin import Upload, check_limits, safe_name
from service.search import query_limits

BodyQueryParam = Annotated[
    str | None,
    Query(
        alias="body",
        max_length=1000,
        description=(
            "Match this part of the body only (docs/retrieval.md, partial-body search): "
            f"{', '.join(BODY_NAMES)}, or joint weights in [0, 1] such as "
            "`HandRight=1,ElbowRight=0.5` (joints of the common skeleton, and `root_velocity`). "
            "Default: the whole body. A bad value is a 422 (`UnknownBodyPart`, `UnknownJoint`, "
            "`BodyWeight`, `EmptyBody`, or `BodyMethod` with an STPM or bag-of-codes method)."
        ),
    ),
]
"""The ``body`` query parameter of the search routes."""

SubsequenceParam = Annotated[
    bool,
    Query(
        description=(
            "Search inside the clips (docs/retrieval.md, subsequence search): each hit is the "
            "best stretch of a clip, with `start_s` and `end_s`. With a whole-clip method "
            "(`stpm`, `stpm+band-dtw`, `bag-of-codes`) a 422 `SubsequenceMethod`."
        ),
    ),
]
"""The ``subsequence`` query parameter of the search routes."""


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` entries for the given error statuses (plus auth and limits)."""
    described = {
        400: "Bad request",
        401: "No API key, or an unknown or revoked one",
        403: "The key lacks the scope this route needs",
        404: "Not found",
        409: "Conflict",
        410: "Gone: the job ended without a result (cancelled, failed or dead)",
        413: "Too large (body size, frames or joints)",
        415: "Unsupported media type",
        422: "Malformed input: the detail names the problem (file and line when it has them)",
        429: "Rate limit exceeded; see Retry-After",
        503: "Not ready (no index loaded, or the index is being written)",
    }
    wanted = sorted({400, 401, 403, 422, 429, *codes})
    return {c: {"model": ErrorBody, "description": described[c]} for c in wanted}


def filter_params(
    label: Annotated[str | None, Query(max_length=200, description="Exact label")] = None,
    tag: Annotated[
        list[Annotated[str, Field(min_length=1, max_length=100)]] | None,
        Query(max_length=20, description="Clips carrying all these tags"),
    ] = None,
    source_contains: Annotated[str | None, Query(max_length=500)] = None,
    min_duration: Annotated[float | None, Query(ge=0, le=1e6, description="Seconds")] = None,
    max_duration: Annotated[float | None, Query(ge=0, le=1e6, description="Seconds")] = None,
) -> ClipFilterIn:
    return ClipFilterIn(
        label=label,
        tags=tag,
        source_contains=source_contains,
        min_duration=min_duration,
        max_duration=max_duration,
    )


def files_body(description: str) -> dict[str, Any]:
    """OpenAPI ``openapi_extra`` for a multipart body of motion files in parts named ``files``."""
    return {
        "requestBody": {
            "required": True,
            "content": {
                "multipart/form-data": {
                    "schema": {
                        "type": "object",
                        "required": ["files"],
                        "properties": {
                            "files": {
                                "type": "array",
                                "minItems": 1,
                                "items": {"type": "string", "format": "binary"},
                                "description": description,
                            }
                        },
                    }
                }
            },
        }
    }


def uploads_body() -> dict[str, Any]:
    """``openapi_extra`` of ``POST /v1/uploads``: motion files and model files."""
    return files_body(
        "Motion files (BVH, TRC, AMC, Kinect JSON lines, MSR Action3D) and model files (`.npz` "
        "bundles, e.g. a correction model for the `correction` kind's `model`)"
    )


async def read_uploads(
    request: Request, settings: Settings, *, models: bool = False
) -> list[Upload]:
    """The parts named ``files`` of a multipart body, their names checked before any is stored.

    With ``models``, model files (``.npz``) are taken too: each at most
    ``max_model_upload_bytes`` and loadable as a model bundle of a known format
    (:func:`service.model_uploads.check_model`); motion files stay within
    ``max_upload_bytes`` each.
    """
    from service.model_uploads import MODEL_SUFFIXES, check_model

    content_type = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if content_type != "multipart/form-data":
        raise UnsupportedMediaTypeError("send the files as multipart/form-data parts named 'files'")
    form = await request.form(
        max_files=settings.max_upload_files, max_fields=4, max_part_size=settings.max_upload_bytes
    )
    try:
        uploads = [
            Upload(part.filename or "upload.bvh", await part.read())
            for part in form.getlist("files")
            if isinstance(part, UploadFile)
        ]
    finally:
        await form.close()
    if not uploads:
        raise BadRequestError("no file parts named 'files' in the body")
    allowed = MOTION_SUFFIXES | MODEL_SUFFIXES if models else MOTION_SUFFIXES
    model_files: list[Upload] = []
    motions: list[Upload] = []
    for upload in uploads:
        safe_name(upload.filename, allowed)
        is_model = Path(upload.filename).suffix.lower() in MODEL_SUFFIXES
        limit = settings.max_model_upload_bytes if is_model else settings.max_upload_bytes
        if len(upload.data) > limit:
            what = "model files" if is_model else "motion files"
            raise PayloadTooLargeError(
                f"{upload.filename!r} has {len(upload.data)} bytes; {what} may have at most "
                f"{limit} (MOCAP_MAX_{'MODEL_' if is_model else ''}UPLOAD_BYTES)"
            )
        (model_files if is_model else motions).append(upload)

    def check() -> None:
        for model in model_files:
            check_model(
                model.data, Path(model.filename).name, max_bytes=settings.max_model_upload_bytes
            )
        # One frame limit for every motion the server takes: a file over it refuses the request
        # before anything is stored.
        check_limits(motions, limits=query_limits(settings))

    await run_in_threadpool(check)
    return uploads
