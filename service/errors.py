"""One error hierarchy for the server, and the one handler that renders every error.

Every error response has the body ``{"error": "<Kind>", "detail": "..."}``, where the kind is the
error class's name without ``Error`` (:mod:`mocap_common.errors`); kinds renamed by that rule
also carry ``"legacy_error"`` (release 0.1's string) for one release. The server's own errors
carry their status; the domain's (:class:`~motion.errors.MotionError`, the indexer's, the
jobs') get theirs from :data:`STATUS_BY_ERROR`, by class: the nearest listed ancestor wins.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from indexer.errors import (
    BundleError,
    BundleLockedError,
    ClipNotFoundError,
    DuplicateClipError,
    QueryTooShortError,
)
from mocap_common.errors import LEGACY_KINDS, DomainError
from motion.errors import LimitExceededError, MotionError
from worker.jobs.errors import (
    BatchTooLargeError,
    IdempotencyConflictError,
    InvalidCursorError,
    InvalidJobParametersError,
    JobError,
    JobNotCancellableError,
    JobNotFinishedError,
    JobNotFoundError,
    JobResultUnavailableError,
    UnknownJobKindError,
)

log = logging.getLogger("mocap.service")


class ServiceError(DomainError):
    """Base of the errors the server raises on purpose; ``status`` is the HTTP status."""

    status = 400

    def __init__(self, detail: str, *, headers: dict[str, str] | None = None) -> None:
        super().__init__(detail)
        self.detail = detail
        self.headers = headers or {}


class UnauthorisedError(ServiceError):
    status = 401


class ForbiddenError(ServiceError):
    status = 403


class NotFoundError(ServiceError):
    status = 404


class PayloadTooLargeError(ServiceError):
    status = 413


class UnsupportedMediaTypeError(ServiceError):
    status = 415


class BadRequestError(ServiceError):
    status = 400


class InvalidRequestError(ServiceError):
    """A request whose parameters or body fail validation."""

    status = 422


class TooFewExamplesError(ServiceError):
    """A “more like this” search whose results hold fewer than two clips of one skeleton that
    synthesis could train on (``POST /v1/search/variants``)."""

    status = 422


class SubsequenceVariantsError(ServiceError):
    """``subsequence`` on a “more like this” request (HTTP 422).

    The ``synthesis`` job trains on whole library clips (``clip_ids``), and a subsequence hit
    is a stretch of one (several hits may share a clip): training on the clips would learn
    from everything around the stretches, so the request is refused rather than answered with
    whole-clip examples.
    """

    status = 422


class RateLimitedError(ServiceError):
    status = 429


class NotReadyError(ServiceError):
    status = 503


class MethodNotAllowedError(ServiceError):
    status = 405


class HTTPStatusError(ServiceError):
    """Any other HTTP error raised by the framework (its own status)."""


class InternalError(ServiceError):
    """An unexpected failure; its detail is logged, never sent."""

    status = 500


STATUS_BY_ERROR: dict[type[DomainError], int] = {
    MotionError: 422,
    LimitExceededError: 413,
    QueryTooShortError: 422,
    BundleError: 503,
    ClipNotFoundError: 404,
    DuplicateClipError: 409,
    JobError: 500,  # the worker-side ones (lease lost, time limit) never reach a client
    JobNotFoundError: 404,
    UnknownJobKindError: 404,
    InvalidJobParametersError: 422,
    JobNotFinishedError: 409,
    IdempotencyConflictError: 409,
    JobResultUnavailableError: 410,
    JobNotCancellableError: 409,
    BatchTooLargeError: 413,
    InvalidCursorError: 422,
}
"""HTTP status of each domain error class; a class not listed takes its nearest listed base's."""


def status_for(cls: type[BaseException]) -> int:
    """The HTTP status of an error class (500 for anything that is not a domain error)."""
    if issubclass(cls, ServiceError):
        return cls.status
    for base in cls.__mro__:
        if base in STATUS_BY_ERROR:
            return STATUS_BY_ERROR[base]
    return InternalError.status


def error_body(kind: str, detail: Any) -> dict[str, Any]:
    body = {"error": kind, "detail": detail}
    if kind in LEGACY_KINDS:
        body["legacy_error"] = LEGACY_KINDS[kind]
    return body


def _json(
    status: int, kind: str, detail: Any, headers: dict[str, str] | None = None
) -> JSONResponse:
    return JSONResponse(error_body(kind, detail), status_code=status, headers=headers)


def status_of(exc: BaseException) -> tuple[int, str]:
    """The HTTP status and kind of any error the server may see."""
    status = status_for(type(exc))
    if isinstance(exc, DomainError) and (status < 500 or status == 503):
        return status, exc.kind
    return status, InternalError.kind


_METHODS = ("DELETE", "GET", "HEAD", "OPTIONS", "PATCH", "POST", "PUT")


def allowed_methods(request: Request) -> list[str]:
    """Every method some route of the app answers at this path.

    Starlette fills ``Allow`` from the first route whose path matched, so a path served by
    several routes (``GET`` here, ``POST`` there) would list only one of them. Each method is
    tried against every route instead, through the routes' public ``matches``.
    """
    routes = request.app.router.routes
    return [
        method
        for method in _METHODS
        if any(
            route.matches({**request.scope, "method": method})[0] is Match.FULL for route in routes
        )
    ]


def install_error_handlers(
    app: FastAPI, *, not_found: Callable[[Request], DomainError | None] | None = None
) -> None:
    """Render every error of the app as ``{"error", "detail"}``.

    ``not_found(request)``: a more telling error for a path no route matches (e.g. an unknown
    job kind), or ``None`` for the plain ``NotFound``.
    """

    async def domain_error(request: Request, exc: Exception) -> JSONResponse:
        status, kind = status_of(exc)
        if status >= 500 and status != 503:
            log.exception("unhandled error on %s %s", request.method, request.url.path)
            return _json(500, kind, "an unexpected error occurred; it was logged")
        headers = exc.headers if isinstance(exc, ServiceError) else None
        if isinstance(exc, BundleLockedError):
            headers = {"Retry-After": "2"}
        detail = str(exc.detail if isinstance(exc, ServiceError) else exc)
        if isinstance(exc, BundleError):
            detail = exc.reason  # without the bundle's path on the server (docs/server.md)
        return _json(status, kind, detail, headers)

    async def validation_error(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, RequestValidationError)
        detail = [
            {"loc": list(e.get("loc", ())), "msg": str(e.get("msg", "")), "type": e.get("type")}
            for e in exc.errors()
        ]
        return _json(422, InvalidRequestError.kind, detail)

    async def http_error(request: Request, exc: Exception) -> JSONResponse:
        assert isinstance(exc, StarletteHTTPException)
        by_status = {404: NotFoundError, 405: MethodNotAllowedError, 400: BadRequestError}
        kind = by_status.get(exc.status_code, HTTPStatusError).kind
        headers = dict(exc.headers or {})
        if exc.status_code == 404 and not_found is not None:
            better = not_found(request)
            if better is not None:
                return await domain_error(request, better)
        if exc.status_code == 405:
            headers["Allow"] = ", ".join(allowed_methods(request))
        return _json(exc.status_code, kind, exc.detail, headers)

    app.add_exception_handler(DomainError, domain_error)
    app.add_exception_handler(RequestValidationError, validation_error)
    app.add_exception_handler(StarletteHTTPException, http_error)
    app.add_exception_handler(Exception, domain_error)
