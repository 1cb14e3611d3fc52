"""Dependency aliases for routes: settings, the index, the database and key checks by scope."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Annotated

from fastapi import Depends, Request, Security
from fastapi.security import APIKeyHeader
from sqlalchemy.engine import Engine

from indexer.library_index import LibraryIndex
from mocap_common.settings import Settings
from service.api_keys import ApiKey
from service.errors import ForbiddenError, RateLimitedError
from service.index_holder import IndexHolder
from service.state import AppState

_key_header = APIKeyHeader(
    name="X-API-Key", auto_error=False, description="An API key (`mocap keys create`)"
)


def get_state(request: Request) -> AppState:
    state: AppState = request.app.state.mocap
    return state


StateDep = Annotated[AppState, Depends(get_state)]


def get_settings(state: StateDep) -> Settings:
    return state.settings


def get_engine(state: StateDep) -> Engine:
    return state.engine


def get_holder(state: StateDep) -> IndexHolder:
    return state.holder


def get_index(state: StateDep) -> Iterator[LibraryIndex]:
    with state.holder.use() as index:
        yield index


SettingsDep = Annotated[Settings, Depends(get_settings)]
EngineDep = Annotated[Engine, Depends(get_engine)]
HolderDep = Annotated[IndexHolder, Depends(get_holder)]
IndexDep = Annotated[LibraryIndex, Depends(get_index)]


def authorise(state: AppState, token: str | None, *scopes: str) -> ApiKey:
    """The key of a token, if it carries every one of ``scopes`` and is within its rate limit."""
    key = state.verifier.verify(token)
    missing = [scope for scope in scopes if scope not in key.scopes]
    if missing:
        lacks = " and ".join(repr(scope) for scope in missing)
        plural = "s" if len(missing) > 1 else ""
        raise ForbiddenError(
            f"this key lacks the {lacks} scope{plural} (it has: {', '.join(key.scopes)})"
        )
    wait = state.limiter.acquire(key.id)
    if wait > 0:
        raise RateLimitedError(
            f"rate limit of {state.settings.rate_limit_per_minute:g} requests a minute exceeded",
            headers={"Retry-After": state.limiter.retry_after(wait)},
        )
    return key


def require(*scopes: str) -> Callable[..., ApiKey]:
    """A dependency: the request's key, which must carry all of ``scopes``."""

    def dependency(state: StateDep, token: Annotated[str | None, Security(_key_header)]) -> ApiKey:
        return authorise(state, token, *scopes)

    dependency.__name__ = f"require_{'_'.join(scopes)}"
    return dependency


SearchKey = Annotated[ApiKey, Depends(require("search"))]
IngestKey = Annotated[ApiKey, Depends(require("ingest"))]
JobsKey = Annotated[ApiKey, Depends(require("jobs"))]
AdminKey = Annotated[ApiKey, Depends(require("admin"))]
SearchJobsKey = Annotated[ApiKey, Depends(require("search", "jobs"))]
"""Routes that search and submit a job in one request (``POST /v1/search/variants``)."""
