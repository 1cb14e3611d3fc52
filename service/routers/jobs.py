"""Background jobs (scope ``jobs``): submit, batch, inspect, list, fetch results, cancel.

The routes are thin: every decision is in :mod:`worker.jobs.store`. A key sees its own jobs; a key
with the ``admin`` scope as well sees every job.

Every registered kind has its own routes, ``POST /v1/jobs/<kind>`` and
``POST /v1/jobs/<kind>/batch``, whose bodies are the kind's parameters model (so the OpenAPI
document names each kind and its parameters, with examples): :func:`make_router` builds them
from the task registry. Job ids are 32 lower-case hex digits, and only those match
``/v1/jobs/{job_id}``, so a kind's path and a job's never share a route. ``POST`` to an unknown
kind matches no route; the error handler then answers 404 ``UnknownJobKind``, as before
(:func:`unknown_kind`).
"""

from __future__ import annotations

import inspect
import io
import re
import zipfile
from collections.abc import Callable, Iterable
from typing import Annotated, Any

from fastapi import APIRouter, Body, Header, Query, Request, Response
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse
from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model
from starlette.concurrency import run_in_threadpool
from starlette.convertors import Convertor, register_url_convertor

from motion.formats import MOTION_SUFFIXES
from service import library_admin
from service.api_keys import ApiKey
from service.deps import JobsKey, StateDep
from service.errors import (
    ForbiddenError,
    NotFoundError,
)
from service.json_body import BoundedJSONRoute
from service.model_uploads import MODEL_SUFFIXES
from service.routers.common import errors, read_uploads, uploads_body
from service.state import AppState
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
from worker.jobs.errors import UnknownJobKindError
from worker.jobs.models import JobStatus
from worker.jobs.registry import TaskSpec, default_registry
from worker.jobs.results import result_dir, uploads_dir

_BYTES = "application/octet-stream"
_JOB_ID = "[0-9a-f]{32}"
_KIND_PATTERN = r"^[a-z0-9-]+$"


class _JobIdConvertor(Convertor[str]):
    """A job id in a route: what :func:`worker.jobs.store.new_job_id` makes (``uuid4().hex``)."""

    regex = _JOB_ID

    def convert(self, value: str) -> str:
        return value

    def to_string(self, value: str) -> str:
        return value


register_url_convertor("job_id", _JobIdConvertor())

JobId = Annotated[
    str,
    PathParam(
        min_length=32, max_length=32, pattern=f"^{_JOB_ID}$", description="A job id (32 hex digits)"
    ),
]
KindName = Annotated[str, Field(min_length=1, max_length=64, pattern=_KIND_PATTERN)]
IdempotencyKey = Annotated[
    str | None,
    Header(
        alias="Idempotency-Key",
        min_length=1,
        max_length=200,
        description="The same key again (same kind and parameters) returns the same job",
    ),
]


class JobSubmitted(BaseModel):
    job: JobInfo
    created: bool = Field(description="False when the idempotency key named an existing job")


class BatchSubmitted(BaseModel):
    jobs: list[JobSubmitted]


class JobList(BaseModel):
    items: list[JobInfo]
    next_cursor: str | None


class UploadsStored(BaseModel):
    files: list[str] = Field(
        description="Paths to name in job parameters (`uploads`, `upload`, `model`)"
    )


def _owner(key: ApiKey) -> str | None:
    return None if "admin" in key.scopes else key.id


def _check_paths(kind: str, parameters: Iterable[dict[str, Any]], key: ApiKey) -> None:
    server_paths = any(p.get("paths") for p in parameters)
    if kind == "index-add" and server_paths and "admin" not in key.scopes:
        raise ForbiddenError("index-add with server-side 'paths' needs the admin scope; upload")


def _submit(
    kind: str,
    state: AppState,
    key: ApiKey,
    parameters: dict[str, Any],
    idempotency_key: str | None,
) -> JSONResponse:
    _check_paths(kind, [parameters], key)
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


def _submit_many(
    kind: str, state: AppState, key: ApiKey, items: list[tuple[dict[str, Any], str | None]]
) -> BatchSubmitted:
    _check_paths(kind, [p for p, _ in items], key)
    specs = [JobSpec(kind, parameters, idempotency_key) for parameters, idempotency_key in items]
    submissions = submit_batch(
        engine=state.engine,
        specs=specs,
        owner_key_id=key.id,
        enqueuer=state.enqueuer,
    )
    return BatchSubmitted(jobs=[JobSubmitted(job=s.job, created=s.created) for s in submissions])


class JobKindRoute(BoundedJSONRoute):
    """The route class of a kind's routes: a body its parameters model refuses is answered as
    before the kinds had routes of their own, 422 ``InvalidJobParameters`` (pydantic's errors,
    without the ``body`` prefix), not FastAPI's ``InvalidRequest``."""

    def get_route_handler(self) -> Callable[[Request], Any]:
        handler = super().get_route_handler()
        spec: TaskSpec | None = getattr(self.endpoint, "job_spec", None)
        batch = bool(getattr(self.endpoint, "job_batch", False))
        if spec is None:
            return handler

        async def translated(request: Request) -> Response:
            try:
                response: Response = await handler(request)
            except RequestValidationError as exc:
                _raise_parameter_error(spec, exc, batch=batch)
                raise
            return response

        return translated


def _raise_parameter_error(spec: TaskSpec, exc: RequestValidationError, *, batch: bool) -> None:
    """Raise :class:`InvalidJobParametersError` when ``exc`` is about the job parameters."""
    body = exc.body
    if not isinstance(body, dict):
        return
    if not batch:
        if all(tuple(e.get("loc", ()))[:1] == ("body",) for e in exc.errors()):
            spec.validate(body)
        return
    jobs = body.get("jobs")
    if not isinstance(jobs, list):
        return
    for error in exc.errors():
        loc = tuple(error.get("loc", ()))
        if len(loc) >= 4 and loc[:2] == ("body", "jobs") and loc[3] == "parameters":
            index = loc[2]
            if isinstance(index, int) and 0 <= index < len(jobs) and isinstance(jobs[index], dict):
                spec.validate(jobs[index].get("parameters", {}), index=index)


def _title(spec: TaskSpec) -> str:
    name = spec.parameters.__name__.removesuffix("Parameters")
    return name or "".join(part.title() for part in spec.kind.split("-"))


def _examples(spec: TaskSpec) -> list[dict[str, Any]]:
    extra = spec.parameters.model_config.get("json_schema_extra")
    found = extra.get("examples") if isinstance(extra, dict) else None
    return [e for e in found if isinstance(e, dict)] if isinstance(found, list) else []


def _validates_empty(model: type[BaseModel]) -> bool:
    try:
        model.model_validate({})
    except ValidationError:
        return False
    return True


def _batch_model(spec: TaskSpec) -> type[BaseModel]:
    """``{"jobs": [{"parameters": <the kind's model>, "idempotency_key": ...}, ...]}``."""
    title = _title(spec)
    model = spec.parameters
    parameters: Any = (
        (model, Field(default_factory=model)) if _validates_empty(model) else (model, ...)
    )
    item = create_model(
        f"{title}BatchItem",
        __config__=ConfigDict(extra="forbid"),
        __doc__=f"One `{spec.kind}` job of a batch.",
        parameters=parameters,
        idempotency_key=(Annotated[str | None, Field(min_length=1, max_length=200)], None),
    )
    first = _examples(spec)[:1]
    examples: list[Any] = [{"jobs": [{"parameters": e} for e in first]}] if first else []
    return create_model(
        f"{title}BatchRequest",
        __config__=ConfigDict(extra="forbid", json_schema_extra={"examples": examples}),
        __doc__=f"Many `{spec.kind}` jobs in one request (all or none).",
        jobs=(list[item], Field(min_length=1, max_length=1000)),
    )


def _openapi_examples(spec: TaskSpec) -> dict[str, Any]:
    return {
        f"example-{n}": {"summary": f"{spec.kind} #{n}", "value": value}
        for n, value in enumerate(_examples(spec), 1)
    }


def _kind_routes(router: APIRouter, spec: TaskSpec) -> None:
    """``POST /jobs/<kind>`` and ``POST /jobs/<kind>/batch`` with the kind's model as body."""
    kind = spec.kind
    body_model = spec.parameters
    batch_model = _batch_model(spec)
    about = f" {spec.description}" if spec.description else ""
    limits = (
        f"\n\nTime limit {spec.time_limit_s:g} s per attempt, at most {spec.max_attempts} "
        "attempts. Poll `GET /v1/jobs/{job_id}`; fetch `GET /v1/jobs/{job_id}/result`."
    )

    def submit(
        state: StateDep, key: JobsKey, parameters: Any, idempotency_key: IdempotencyKey = None
    ) -> JSONResponse:
        return _submit(kind, state, key, parameters.model_dump(mode="json"), idempotency_key)

    def submit_many(state: StateDep, key: JobsKey, body: Any) -> BatchSubmitted:
        items = [(i.parameters.model_dump(mode="json"), i.idempotency_key) for i in body.jobs]
        return _submit_many(kind, state, key, items)

    body_param = Annotated[body_model, Body(openapi_examples=_openapi_examples(spec))]  # type: ignore[valid-type]
    _retype(submit, parameters=body_param)
    _retype(submit_many, body=batch_model)
    for endpoint, batch in ((submit, False), (submit_many, True)):
        setattr(endpoint, "job_spec", spec)  # noqa: B010 - read back by JobKindRoute
        setattr(endpoint, "job_batch", batch)  # noqa: B010
    slug = kind.replace("-", "_")
    router.add_api_route(
        f"/jobs/{kind}",
        submit,
        methods=["POST"],
        response_model=JobSubmitted,
        status_code=201,
        responses={
            200: {"model": JobSubmitted, "description": "An existing job (same Idempotency-Key)"},
            **errors(409),
        },
        summary=f"Submit a `{kind}` job",
        description=f"Queue a `{kind}` job.{about}{limits}",
        operation_id=f"submit_{slug}_job",
        route_class_override=JobKindRoute,
    )
    router.add_api_route(
        f"/jobs/{kind}/batch",
        submit_many,
        methods=["POST"],
        response_model=BatchSubmitted,
        status_code=201,
        responses=errors(409, 413),
        summary=f"Submit many `{kind}` jobs in one request (all or none)",
        operation_id=f"submit_{slug}_jobs",
        route_class_override=JobKindRoute,
    )


def _retype(func: Callable[..., Any], **annotations: Any) -> None:
    """Give ``func``'s parameters the annotations FastAPI reads (types known at run time only)."""
    signature = inspect.signature(func)
    params = [
        p.replace(annotation=annotations[p.name]) if p.name in annotations else p
        for p in signature.parameters.values()
    ]
    func.__signature__ = signature.replace(parameters=params)  # type: ignore[attr-defined]


_KIND_PATH = re.compile(r"^/v1/jobs/(?P<kind>[^/]+)(?:/batch)?/?$")


def unknown_kind(request: Request) -> UnknownJobKindError | None:
    """What a 404 on ``POST /v1/jobs/<kind>`` (or ``.../batch``) is: a kind without routes.

    Only the registered kinds have routes, so an unknown one matches none; the error handler
    asks this to answer 404 ``UnknownJobKind`` (naming the known kinds) rather than a bare
    ``NotFound``. No catch-all route is needed, so no path answers a method its schema lacks.
    """
    match = _KIND_PATH.match(request.url.path)
    if request.method != "POST" or match is None:
        return None
    return UnknownJobKindError(match["kind"][:64], default_registry().kinds())


def kinds_router(specs: Iterable[TaskSpec] | None = None) -> APIRouter:
    """The submission routes: two per kind of ``specs`` (default: the registered kinds)."""
    kinds = APIRouter(prefix="/v1", tags=["jobs"], route_class=BoundedJSONRoute)
    for spec in default_registry() if specs is None else specs:
        if re.fullmatch(_JOB_ID, spec.kind) or not re.fullmatch(_KIND_PATTERN[1:-1], spec.kind):
            raise ValueError(f"job kind {spec.kind!r} cannot have a route")
        _kind_routes(kinds, spec)
    return kinds


router = APIRouter(prefix="/v1", tags=["jobs"], route_class=BoundedJSONRoute)
"""Listing, inspecting, cancelling jobs, their results, and uploads (the same for every kind)."""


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


@router.get(
    "/jobs/{job_id:job_id}", response_model=JobInfo, responses=errors(404), summary="One job"
)
def job(job_id: JobId, state: StateDep, key: JobsKey) -> JobInfo:
    return get_job(engine=state.engine, job_id=job_id, owner_key_id=_owner(key))


@router.delete(
    "/jobs/{job_id:job_id}",
    response_model=JobInfo,
    responses=errors(404, 409),
    summary="Cancel a queued or running job",
)
def cancel(job_id: JobId, state: StateDep, key: JobsKey) -> JobInfo:
    return cancel_job(engine=state.engine, job_id=job_id, owner_key_id=_owner(key))


@router.get(
    "/jobs/{job_id:job_id}/result",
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
    openapi_extra=uploads_body(),
    summary="Store motion files and model files for jobs to use (name them in job parameters)",
    description=(
        "Motion files (each at most `MOCAP_MAX_UPLOAD_BYTES`, within the frame and joint limits) "
        "and model files: `.npz` model bundles, each at most `MOCAP_MAX_MODEL_UPLOAD_BYTES`, "
        "that load as a model of a known format and version (a correction model for the "
        "`correction` kind's `model`, a synthesis model, ...); anything else is refused with 422 "
        "`ModelUpload` naming the problem. Nothing is stored unless every file passes. The "
        "answer lists each file as `<sha256>/<name>`, the path job parameters take."
    ),
)
async def upload(request: Request, state: StateDep, _key: JobsKey) -> UploadsStored:
    settings = state.settings
    items = await read_uploads(request, settings, models=True)
    root = uploads_dir(settings.data_dir)
    allowed = MOTION_SUFFIXES | MODEL_SUFFIXES

    def store() -> list[str]:
        out = []
        for item in items:
            path = library_admin.store_upload(
                item, data_dir=settings.data_dir, folder=root, suffixes=allowed
            )
            out.append(path.relative_to(root).as_posix())
        return out

    return UploadsStored(files=await run_in_threadpool(store))
