"""API keys with scopes, stored hashed: create, list, revoke, verify.

A key reads ``mk_<id>.<secret>``. The database keeps the id, a display prefix, the scopes and the
SHA-256 of the secret, never the secret itself; a secret of 32 random bytes needs no slow hash.
Verified keys are cached for ``cache_s`` seconds, so a revocation takes effect within that time.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime

from sqlalchemy import select
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session

from schemas.api import SCOPES
from service.errors import BadRequestError, NotFoundError, UnauthorisedError
from service.models import ApiKeyRecord

_PREFIX = "mk_"


@dataclass(frozen=True)
class ApiKey:
    """A key as the server sees it (without its secret)."""

    id: str
    name: str
    prefix: str
    scopes: tuple[str, ...]
    created_at: datetime
    revoked_at: datetime | None
    last_used_at: datetime | None

    @classmethod
    def from_record(cls, row: ApiKeyRecord) -> ApiKey:
        return cls(
            id=row.id,
            name=row.name,
            prefix=row.prefix,
            scopes=tuple(s for s in row.scopes.split(",") if s),
            created_at=row.created_at,
            revoked_at=row.revoked_at,
            last_used_at=row.last_used_at,
        )

    def as_dict(self) -> dict[str, object]:
        return {
            "id": self.id,
            "name": self.name,
            "prefix": self.prefix,
            "scopes": list(self.scopes),
            "created_at": self.created_at.isoformat(),
            "revoked_at": self.revoked_at.isoformat() if self.revoked_at else None,
            "last_used_at": self.last_used_at.isoformat() if self.last_used_at else None,
        }


def _hash(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def _check_scopes(scopes: Sequence[str]) -> tuple[str, ...]:
    unknown = sorted(set(scopes) - set(SCOPES))
    if unknown:
        raise BadRequestError(f"unknown scope(s) {', '.join(unknown)}; known: {', '.join(SCOPES)}")
    if not scopes:
        raise BadRequestError("a key needs at least one scope")
    return tuple(s for s in SCOPES if s in scopes)


def create_key(*, engine: Engine, name: str, scopes: Sequence[str]) -> tuple[ApiKey, str]:
    """Create a key; returns it and its token, which is shown once and never stored."""
    ordered = _check_scopes(scopes)
    if not name.strip() or len(name) > 200:
        raise BadRequestError("a key's name must be 1 to 200 characters")
    key_id = secrets.token_hex(8)
    secret = secrets.token_urlsafe(32)
    row = ApiKeyRecord(
        id=key_id,
        name=name,
        prefix=f"{_PREFIX}{key_id[:6]}",
        secret_hash=_hash(secret),
        scopes=",".join(ordered),
        created_at=datetime.now(UTC),
    )
    with Session(engine) as session, session.begin():
        session.add(row)
        session.flush()
        key = ApiKey.from_record(row)
    return key, f"{_PREFIX}{key_id}.{secret}"


def list_keys(*, engine: Engine, include_revoked: bool = False) -> list[ApiKey]:
    with Session(engine) as session:
        query = select(ApiKeyRecord).order_by(ApiKeyRecord.created_at)
        if not include_revoked:
            query = query.where(ApiKeyRecord.revoked_at.is_(None))
        return [ApiKey.from_record(r) for r in session.scalars(query)]


def revoke_key(*, engine: Engine, key_id: str) -> ApiKey:
    """Revoke a key by id (or by its display prefix ``mk_xxxxxx``)."""
    with Session(engine) as session, session.begin():
        row = session.get(ApiKeyRecord, key_id)
        if row is None:
            matches = list(
                session.scalars(select(ApiKeyRecord).where(ApiKeyRecord.prefix == key_id))
            )
            if len(matches) != 1:
                raise NotFoundError(f"no API key {key_id!r}")
            row = matches[0]
        if row.revoked_at is None:
            row.revoked_at = datetime.now(UTC)
        session.flush()
        return ApiKey.from_record(row)


class KeyVerifier:
    """Checks tokens against the database, with a short cache of verified keys."""

    def __init__(self, engine: Engine, *, cache_s: float = 5.0) -> None:
        self.engine = engine
        self.cache_s = cache_s
        self._cache: dict[str, tuple[float, ApiKey]] = {}
        self._lock = threading.Lock()

    def verify(self, token: str | None) -> ApiKey:
        """The key a token belongs to; :class:`UnauthorisedError` if none or revoked."""
        if not token:
            raise UnauthorisedError("an API key is required (header 'X-API-Key')")
        now = time.monotonic()
        with self._lock:
            hit = self._cache.get(token)
        if hit is not None and now - hit[0] < self.cache_s:
            return hit[1]
        key = self._lookup(token)
        with self._lock:
            if len(self._cache) > 10_000:
                self._cache.clear()
            self._cache[token] = (now, key)
        return key

    def _lookup(self, token: str) -> ApiKey:
        if not token.startswith(_PREFIX) or "." not in token or len(token) > 200:
            raise UnauthorisedError("malformed API key")
        key_id, _, secret = token[len(_PREFIX) :].partition(".")
        with Session(self.engine) as session, session.begin():
            row = session.get(ApiKeyRecord, key_id)
            if row is None or not hmac.compare_digest(row.secret_hash, _hash(secret)):
                raise UnauthorisedError("unknown API key")
            if row.revoked_at is not None:
                raise UnauthorisedError("this API key has been revoked")
            row.last_used_at = datetime.now(UTC)
            return ApiKey.from_record(row)
