"""One error hierarchy for the server, and the one handler that renders every error.

Every error response has the body ``{"error": "<Kind>", "detail": "..."}``. Domain errors
(:class:`motion.errors.MotionError` and the index bundle's subclasses) keep their own kind; the
table :data:`STATUS_BY_KIND` says which HTTP status each kind gets.
"""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from motion.errors import MotionError
from worker.jobs.errors import JobError

log = logging.getLogger("mocap.service")


class ServiceError(Exception):
    """Base of the errors the server raises on purpose; ``status`` is the HTTP status."""

    kind = "ServiceError"
    status = 400

    def __init__(self, detail: str, *, headers: dict[str, str] | None = None) -> None:
        super().__init__(detail)
        self.detail = detail
        self.headers = headers or {}


class UnauthorisedError(ServiceError):
    kind = "Unauthorised"
    status = 401


class ForbiddenError(ServiceError):
    kind = "Forbidden"
    status = 403


class NotFoundError(ServiceError):
    kind = "NotFound"
    status = 404


class PayloadTooLargeError(ServiceError):
    kind = "PayloadTooLarge"
    status = 413


class UnsupportedMediaTypeError(ServiceError):
    kind = "UnsupportedMediaType"
    status = 415


class BadRequestError(ServiceError):
    kind = "BadRequest"
    status = 400


class InvalidBodyError(ServiceError):
    kind = "ValidationError"
    status = 422


class RateLimitedError(ServiceError):
    kind = "RateLimited"
    status = 429


class NotReadyError(ServiceError):
    kind = "NotReady"
    status = 503


STATUS_BY_KIND: dict[str, int] = {
    "MotionFormatError": 422,
    "LimitExceeded": 413,
    "SkeletonMappingError": 422,
    "NormalisationError": 422,
    "QueryTooShort": 422,
    "ClipNotFound": 404,
    "DuplicateClip": 409,
    "BundleLocked": 503,
    "CorruptBundle": 503,
    "BundleError": 503,
    "JobNotFound": 404,
    "UnknownJobKind": 404,
    "InvalidJobParameters": 422,
    "JobNotFinished": 409,
    "IdempotencyConflict": 409,
    "JobResultUnavailable": 410,
    "JobNotCancellable": 409,
    "BatchTooLarge": 413,
    "InvalidCursor": 422,
}


def error_body(kind: str, detail: Any) -> dict[str, Any]:
    return {"error": kind, "detail": detail}


def _json(
    status: int, kind: str, detail: Any, headers: dict[str, str] | None = None
) -> JSONResponse:
    return JSONResponse(error_body(kind, detail), status_code=status, headers=headers)


def status_of(exc: Exception) -> tuple[int, str]:
    """The HTTP status and kind of any error the server may see."""
    if isinstance(exc, ServiceError):
        return exc.status, exc.kind
    kind = str(getattr(exc, "kind", type(exc).__name__))
    if isinstance(exc, MotionError):
        return STATUS_BY_KIND.get(kind, 422), kind
    if kind in STATUS_BY_KIND:
        return STATUS_BY_KIND[kind], kind
    return 500, "InternalError"


def install_error_handlers(app: FastAPI) -> None:
    """Render every error of the app as ``{"error", "detail"}``."""

    async def domain_error(request: Request, exc: Exception) -> JSONResponse:
        status, kind = status_of(exc)
        if status >= 500 and status != 503:
            log.exception("unhandled error on %s %s", request.method, request.url.path)
            return _json(500, "InternalError", "an unexpected error occurred; it was logged")
        headers = exc.headers if isinstance(exc, ServiceError) else None
        if kind == "BundleLocked":
            headers = {"Retry-After": "2"}
        return _json(
            status, kind, str(exc.detail if isinstance(exc, ServiceError) else exc), headers
        )

    async def validation_error(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, RequestValidationError)
        detail = [
            {"loc": list(e.get("loc", ())), "msg": str(e.get("msg", "")), "type": e.get("type")}
            for e in exc.errors()
        ]
        return _json(422, "ValidationError", detail)

    async def http_error(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, StarletteHTTPException)
        kind = {404: "NotFound", 405: "MethodNotAllowed", 400: "BadRequest"}.get(
            exc.status_code, "HTTPError"
        )
        return _json(exc.status_code, kind, exc.detail, dict(exc.headers or {}))

    app.add_exception_handler(ServiceError, domain_error)
    app.add_exception_handler(MotionError, domain_error)
    app.add_exception_handler(JobError, domain_error)
    app.add_exception_handler(RequestValidationError, validation_error)
    app.add_exception_handler(StarletteHTTPException, http_error)
    app.add_exception_handler(Exception, domain_error)
