"""Background jobs (scope ``jobs``): submit, batch, inspect, list, fetch results, cancel.

The routes are thin: every decision is in :mod:`worker.jobs.store`. A key sees its own jobs; a key
with the ``admin`` scope as well sees every job.
"""

from __future__ import annotations

import io
import zipfile
from typing import Annotated, Any

from fastapi import APIRouter, Body, Header, Query, Request, Response
from fastapi import Path as PathParam
from fastapi.responses import FileResponse, JSONResponse
from pydantic import BaseModel, ConfigDict, Field
from starlette.concurrency import run_in_threadpool

from service import library_admin
from service.api_keys import ApiKey
from service.deps import JobsKey, StateDep
from service.errors import (
    ForbiddenError,
    NotFoundError,
)
from service.json_body import BoundedJSONRoute
from service.routers.common import errors, files_body, read_uploads
from worker.jobs import (
    JobFilter,
    JobInfo,
    JobSpec,
    Paging,
    cancel_job,
    get_job,
    list_jobs,
    result_files,
    submit_batch,
    submit_job,
)
from worker.jobs.models import JobStatus
from worker.jobs.results import result_dir, uploads_dir

_BYTES = "application/octet-stream"

router = APIRouter(prefix="/v1", tags=["jobs"], route_class=BoundedJSONRoute)
JobId = Annotated[str, PathParam(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_-]+$")]
_KIND_PATTERN = r"^[a-z0-9-]+$"
KindName = Annotated[str, Field(min_length=1, max_length=64, pattern=_KIND_PATTERN)]
Kind = Annotated[str, PathParam(min_length=1, max_length=64, pattern=_KIND_PATTERN)]


class JobSubmitted(BaseModel):
    job: JobInfo
    created: bool = Field(description="False when the idempotency key named an existing job")


class BatchItem(BaseModel):
    model_config = ConfigDict(extra="forbid")

    parameters: dict[str, Any] = Field(default_factory=dict)
    idempotency_key: Annotated[str | None, Field(min_length=1, max_length=200)] = None


class BatchRequest(BaseModel):
    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [{"jobs": [{"parameters": {"uploads": ["ab12/clip.bvh"]}}]}]
        },
    )

    jobs: list[BatchItem] = Field(min_length=1, max_length=1000)


class BatchSubmitted(BaseModel):
    jobs: list[JobSubmitted]


class JobList(BaseModel):
    items: list[JobInfo]
    next_cursor: str | None


class UploadsStored(BaseModel):
    files: list[str] = Field(description="Paths to name in job parameters (`uploads`)")


def _owner(key: ApiKey) -> str | None:
    return None if "admin" in key.scopes else key.id


@router.post(
    "/jobs/{kind}",
    response_model=JobSubmitted,
    status_code=201,
    responses={200: {"model": JobSubmitted, "description": "An existing job"}, **errors(404, 409)},
    summary="Submit a job; the same Idempotency-Key again returns the same job",
)
def submit(
    kind: Kind,
    state: StateDep,
    key: JobsKey,
    parameters: Annotated[dict[str, Any], Body(examples=[{"uploads": ["ab12/clip.bvh"]}])],
    idempotency_key: Annotated[
        str | None, Header(alias="Idempotency-Key", min_length=1, max_length=200)
    ] = None,
) -> JSONResponse:
    if kind == "index-add" and parameters.get("paths") and "admin" not in key.scopes:
        raise ForbiddenError("index-add with server-side 'paths' needs the admin scope; upload")
    submission = submit_job(
        engine=state.engine,
        kind=kind,
        parameters=parameters,
        idempotency_key=idempotency_key,
        owner_key_id=key.id,
        enqueuer=state.enqueuer,
    )
    body = JobSubmitted(job=submission.job, created=submission.created)
    return JSONResponse(
        body.model_dump(mode="json"), status_code=201 if submission.created else 200
    )


@router.post(
    "/jobs/{kind}/batch",
    response_model=BatchSubmitted,
    status_code=201,
    responses=errors(404, 409, 413),
    summary="Submit many jobs of one kind in one request (all or none)",
)
def submit_many(kind: Kind, body: BatchRequest, state: StateDep, key: JobsKey) -> BatchSubmitted:
    server_paths = any(item.parameters.get("paths") for item in body.jobs)
    if kind == "index-add" and server_paths and "admin" not in key.scopes:
        raise ForbiddenError("index-add with server-side 'paths' needs the admin scope")
    specs = [JobSpec(kind, item.parameters, item.idempotency_key) for item in body.jobs]
    submissions = submit_batch(
        engine=state.engine,
        specs=specs,
        owner_key_id=key.id,
        enqueuer=state.enqueuer,
    )
    return BatchSubmitted(jobs=[JobSubmitted(job=s.job, created=s.created) for s in submissions])


@router.get("/jobs", response_model=JobList, responses=errors(), summary="Jobs, newest first")
def jobs(
    state: StateDep,
    key: JobsKey,
    status: Annotated[list[JobStatus] | None, Query(max_length=6)] = None,
    kind: Annotated[list[KindName] | None, Query(max_length=20)] = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 50,
    cursor: Annotated[str | None, Query(max_length=200)] = None,
) -> JobList:
    page = list_jobs(
        engine=state.engine,
        filters=JobFilter(statuses=status or (), kinds=kind or (), owner_key_id=_owner(key)),
        paging=Paging(limit=limit, cursor=cursor),
    )
    return JobList(items=page.items, next_cursor=page.next_cursor)


@router.get("/jobs/{job_id}", response_model=JobInfo, responses=errors(404), summary="One job")
def job(job_id: JobId, state: StateDep, key: JobsKey) -> JobInfo:
    return get_job(engine=state.engine, job_id=job_id, owner_key_id=_owner(key))


@router.delete(
    "/jobs/{job_id}",
    response_model=JobInfo,
    responses=errors(404, 409),
    summary="Cancel a queued or running job",
)
def cancel(job_id: JobId, state: StateDep, key: JobsKey) -> JobInfo:
    return cancel_job(engine=state.engine, job_id=job_id, owner_key_id=_owner(key))


@router.get(
    "/jobs/{job_id}/result",
    response_class=Response,
    responses={
        200: {
            "description": (
                "One file (`?file=NAME`, or the only file of the result) as bytes; else a zip "
                "of every file"
            ),
            "content": {
                "application/octet-stream": {"schema": {"type": "string", "format": "binary"}},
                "application/zip": {"schema": {"type": "string", "format": "binary"}},
            },
        },
        **errors(404, 409, 410),
    },
    summary="A finished job's result: ?file=NAME for one file, else a zip of every file",
)
def result(
    job_id: JobId,
    state: StateDep,
    key: JobsKey,
    file: Annotated[str | None, Query(max_length=300)] = None,
) -> Response:
    files = result_files(
        engine=state.engine,
        data_dir=state.settings.data_dir,
        job_id=job_id,
        owner_key_id=_owner(key),
    )
    root = result_dir(state.settings.data_dir, job_id)
    if file is not None:
        for path in files:
            if path.relative_to(root).as_posix() == file:
                return FileResponse(path, filename=path.name, media_type=_BYTES)
        raise NotFoundError(f"job {job_id} has no result file {file!r}")
    if not files:
        raise NotFoundError(f"job {job_id} succeeded without result files")
    if len(files) == 1:
        return FileResponse(files[0], filename=files[0].name, media_type=_BYTES)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in files:
            archive.write(path, path.relative_to(root).as_posix())
    return Response(
        buffer.getvalue(),
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="{job_id}.zip"'},
    )


@router.post(
    "/uploads",
    response_model=UploadsStored,
    status_code=201,
    responses=errors(400, 413, 415),
    openapi_extra=files_body("Motion files for jobs"),
    summary="Store motion files for jobs to use (name them in a job's `uploads`)",
)
async def upload(request: Request, state: StateDep, _key: JobsKey) -> UploadsStored:
    settings = state.settings
    items = await read_uploads(request, settings)
    root = uploads_dir(settings.data_dir)

    def store() -> list[str]:
        out = []
        for item in items:
            path = library_admin.store_upload(item, data_dir=settings.data_dir, folder=root)
            out.append(path.relative_to(root).as_posix())
        return out

    return UploadsStored(files=await run_in_threadpool(store))
