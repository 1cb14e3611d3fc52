"""The app factory: ``create_app(settings)`` builds the FastAPI app and its lifespan resources."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi_offline import FastAPIOffline
from sqlalchemy.engine import Engine
from starlette.concurrency import run_in_threadpool

from indexer.band_dtw import warm_up as warm_up_dtw
from mocap_common.settings import Settings
from mocap_db import make_engine
from mocap_db.migrations import upgrade_database
from motion.pipeline import warm_up as warm_up_reading
from schemas.api import FramesSearchRequest
from service import log_redaction
from service.api_keys import KeyVerifier
from service.body_limit import BodySizeLimitMiddleware
from service.errors import install_error_handlers
from service.index_holder import IndexHolder
from service.metrics import Metrics, MetricsMiddleware
from service.rate_limit import RateLimiter
from service.routers import (
    clips,
    health,
    jobs,
    library,
    search,
    search_variants,
    stream,
    viewer,
)
from service.search_variants import VariantsRequest
from service.state import AppState
from worker.jobs.runtime import start_jobs_runtime

log = logging.getLogger("mocap.service")

DOCS_ASSETS = "/docs-assets"
"""Where the JS, CSS and icon of /docs and /redoc are served (no key needed, like the pages)."""

DESCRIPTION = """
Find the clips of a motion library that move like a query (a BVH/TRC upload, Kinect frames,
or a clip of the library); manage the library. Every route but `/healthz` and `/readyz` needs an
API key in the `X-API-Key` header (`mocap keys create`). Errors have the body
`{"error": "<Kind>", "detail": "..."}`.

Background jobs: each kind has its own route, `POST /v1/jobs/<kind>`, whose body is that kind's
parameters (`index-add`, `synthesis`, `correction`, and the diagnostics `noop` and `sleep`);
files they need are uploaded first with `POST /v1/uploads`. Poll `GET /v1/jobs/{job_id}` and
fetch `GET /v1/jobs/{job_id}/result` once it has succeeded. `POST /v1/search/variants` ("more
like this") searches and submits a `synthesis` job on the best results of one skeleton at once.
"""


def _warm_up() -> None:
    """numba's kernels of the DTW stages and of reading (BVH frames, FK, retargeting)."""
    warm_up_dtw()
    warm_up_reading()


def prepare_database(url: str) -> Engine:
    """Bring the schema to the latest migration and return an engine."""
    upgrade_database(url)
    return make_engine(url)


def _openapi(app: FastAPI) -> dict[str, Any]:
    if app.openapi_schema is None:
        schema = get_openapi(
            title=app.title,
            version=app.version,
            description=app.description,
            routes=app.routes,
        )
        components = schema.setdefault("components", {}).setdefault("schemas", {})
        # JSON bodies the routes read themselves (beside multipart), named by openapi_extra
        for model in (FramesSearchRequest, VariantsRequest):
            extra = model.model_json_schema(ref_template="#/components/schemas/{model}")
            for name, sub in extra.pop("$defs", {}).items():
                components.setdefault(name, sub)
            components[model.__name__] = extra
        app.openapi_schema = schema
    return app.openapi_schema


async def _watch_index(holder: IndexHolder, interval_s: float) -> None:
    """Reload the bundle when another process has swapped a new one into place."""
    while True:
        await asyncio.sleep(interval_s)
        if holder.changed_on_disk():
            try:
                await run_in_threadpool(holder.reload)
                log.info(
                    "index reloaded from %s (generation %d)", holder.index_dir, holder.generation
                )
            except Exception as exc:
                log.warning("index reload failed: %s", exc)


def create_app(settings: Settings | None = None) -> FastAPI:
    """The server app; resources (index, database, metrics) are built when it starts."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        log_redaction.install()
        engine = prepare_database(settings.database_url)
        holder = IndexHolder(settings.index_dir)
        if not holder.try_load():
            log.warning("no index loaded from %s: %s", settings.index_dir, holder.last_error)
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        state = AppState(
            settings=settings,
            engine=engine,
            holder=holder,
            metrics=metrics,
            verifier=KeyVerifier(engine),
            limiter=RateLimiter(settings.rate_limit_per_minute, settings.rate_limit_burst),
        )
        if settings.correction_model is not None:
            from worker.correction.model import CorrectionModel

            state.corrector_factory = CorrectionModel.load(settings.correction_model).corrector
        runtime = start_jobs_runtime(
            database_url=settings.database_url,
            data_dir=settings.data_dir,
            index_dir=settings.index_dir,
            broker_url=settings.jobs.broker_url,
            local_worker=settings.jobs.local_worker,
            namespace=settings.jobs.broker_namespace,
            queue_name=settings.jobs.jobs_queue,
        )
        state.enqueuer = runtime.enqueuer
        app.state.mocap = state
        # numba compiles the DTW and the reading kernels on first use: do it now, beside the
        # first requests
        threading.Thread(target=_warm_up, name="numba-warm-up", daemon=True).start()
        watcher = asyncio.create_task(_watch_index(holder, settings.index_reload_s))
        try:
            yield
        finally:
            watcher.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watcher
            await run_in_threadpool(runtime.close)
            holder.close()
            engine.dispose()

    metrics = Metrics()
    # Swagger UI (/docs) and ReDoc (/redoc) from the assets fastapi-offline ships, served under
    # DOCS_ASSETS: no CDN, so they work without a network.
    app = FastAPIOffline(
        title="mocap-service",
        version="1",
        description=DESCRIPTION,
        lifespan=lifespan,
        static_url=DOCS_ASSETS,
    )
    install_error_handlers(app, not_found=jobs.unknown_kind)
    for router in (
        health.router,
        search.router,
        search_variants.router,
        clips.router,
        library.router,
        jobs.kinds_router(),
        jobs.router,
        stream.router,
    ):
        app.include_router(router)
    viewer.install(app)  # the browser viewer, /viewer/ (docs/viewer.md)
    app.add_middleware(MetricsMiddleware, metrics=metrics)
    slack = 64 * 1024  # multipart framing around the files
    app.add_middleware(
        BodySizeLimitMiddleware,
        max_bytes=settings.max_upload_bytes + slack,
        path_limits={
            "/v1/uploads": max(settings.max_upload_bytes, settings.max_model_upload_bytes) + slack
        },
    )
    app.openapi = lambda: _openapi(app)  # type: ignore[method-assign]
    return app
