"""Liveness, readiness and Prometheus metrics."""

from __future__ import annotations

from fastapi import APIRouter, Response
from fastapi.responses import JSONResponse
from sqlalchemy import text

from schemas.api import Health, Readiness
from service.deps import AdminKey, StateDep
from service.json_body import BoundedJSONRoute
from service.routers.common import errors

router = APIRouter(tags=["health"], route_class=BoundedJSONRoute)


@router.get("/healthz", response_model=Health, summary="The process is up")
def healthz() -> Health:
    return Health(status="ok")


@router.get(
    "/readyz",
    response_model=Readiness,
    responses={503: {"model": Readiness, "description": "Not ready: see `checks`"}},
    summary="The index is loaded and the database reachable",
)
def readyz(state: StateDep) -> JSONResponse:
    checks: dict[str, str] = {}
    # The holder's error names server paths: it is logged, not shown to unauthenticated callers.
    checks["index"] = "ok" if state.holder.loaded else "not loaded (see the server log)"
    try:
        with state.engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        checks["database"] = "ok"
    except Exception as exc:
        checks["database"] = f"unreachable: {type(exc).__name__}"
    ready = all(v == "ok" for v in checks.values())
    body = Readiness(status="ready" if ready else "not ready", checks=checks)
    return JSONResponse(body.model_dump(), status_code=200 if ready else 503)


@router.get(
    "/metrics",
    response_class=Response,
    responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}}}, **errors()},
    summary="Prometheus metrics (scope admin)",
)
def metrics(state: StateDep, _key: AdminKey) -> Response:
    if state.holder.loaded:
        with state.holder.use() as index:
            state.metrics.index_clips.set(len(index))
    state.metrics.index_generation.set(state.holder.generation)
    return Response(state.metrics.render(), media_type="text/plain; version=0.0.4")
