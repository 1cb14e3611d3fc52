"""The declarative ``Base``, the UTC time type and the engine factory (SQLite or PostgreSQL).

SQLite is the default (a file, nothing to install); PostgreSQL (psycopg 3) is used when the URL
says so. On SQLite every connection runs in WAL mode with a ``busy_timeout``, and transactions
are started by us, not by pysqlite (the event-listener recipe of SQLAlchemy's pysqlite
documentation): ``BEGIN IMMEDIATE`` by default, so that a writer takes the write lock at the
start of its transaction and waits for it (``busy_timeout``) instead of failing with
"database is locked" when it upgrades a read lock. Code that only reads can ask for
``BEGIN DEFERRED`` with :func:`read_only`, so readers never queue behind writers (WAL readers
see the last committed snapshot).
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from sqlalchemy import DateTime, Dialect, create_engine, event
from sqlalchemy.engine import URL, Connection, Engine, make_url
from sqlalchemy.orm import DeclarativeBase, Session, sessionmaker
from sqlalchemy.pool import ConnectionPoolEntry
from sqlalchemy.types import TypeDecorator

SQLITE_BUSY_TIMEOUT_MS = 30_000
"""How long a SQLite writer waits for the write lock before giving up."""

_BEGIN_OPTION = "sqlite_begin"
_BEGIN_MODES = frozenset({"DEFERRED", "IMMEDIATE", "EXCLUSIVE"})


class UTCDateTime(TypeDecorator[datetime]):
    """``DateTime(timezone=True)`` that always hands back aware UTC datetimes.

    PostgreSQL keeps the zone (``timestamptz``); SQLite has no zone, so values are stored as
    naive UTC and made aware again when read. Naive values given to it are taken as UTC.
    """

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        value = value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)
        return value.replace(tzinfo=None) if dialect.name == "sqlite" else value

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


def utcnow() -> datetime:
    """The current time, aware, in UTC (the only kind of time stored)."""
    return datetime.now(UTC)


class Base(DeclarativeBase):
    """The declarative base of every table (API keys: ``service/models.py``; jobs:
    ``worker/jobs/models.py``)."""


def normalise_url(url: str | URL) -> URL:
    """The URL with the driver made explicit: ``postgresql://`` becomes ``postgresql+psycopg://``."""
    parsed = make_url(url)
    if parsed.drivername in ("postgresql", "postgres"):
        parsed = parsed.set(drivername="postgresql+psycopg")
    return parsed


def is_sqlite(url: str | URL) -> bool:
    return make_url(url).get_backend_name() == "sqlite"


def _on_sqlite_connect(dbapi_connection: Any, _record: ConnectionPoolEntry) -> None:
    # Stop pysqlite from emitting BEGIN itself (and COMMIT before DDL): we emit our own.
    dbapi_connection.isolation_level = None
    cursor = dbapi_connection.cursor()
    try:
        # The timeout first: switching to WAL needs a lock another connection may hold.
        cursor.execute(f"PRAGMA busy_timeout = {SQLITE_BUSY_TIMEOUT_MS}")
        mode = cursor.execute("PRAGMA journal_mode").fetchone()[0]
        if str(mode).lower() != "wal":
            cursor.execute("PRAGMA journal_mode = WAL")
        cursor.execute("PRAGMA synchronous = NORMAL")
        cursor.execute("PRAGMA foreign_keys = ON")
    finally:
        cursor.close()


def _on_sqlite_begin(conn: Connection) -> None:
    mode = str(conn.get_execution_options().get(_BEGIN_OPTION, "IMMEDIATE")).upper()
    if mode not in _BEGIN_MODES:
        raise ValueError(f"unknown SQLite BEGIN mode {mode!r}")
    conn.exec_driver_sql(f"BEGIN {mode}")


def make_engine(url: str | URL, *, echo: bool = False) -> Engine:
    """An engine for ``url``: SQLite (WAL, busy timeout, ``BEGIN IMMEDIATE``) or PostgreSQL.

    A relative SQLite path is relative to the current directory, and its folder is created.
    ``sqlite://`` (in memory) is refused: the worker processes need a shared database.
    """
    parsed = normalise_url(url)
    if parsed.get_backend_name() == "sqlite":
        database = parsed.database
        if not database or database == ":memory:":
            raise ValueError("an in-memory SQLite database cannot be shared with workers")
        Path(database).expanduser().parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(
            parsed,
            echo=echo,
            connect_args={"timeout": SQLITE_BUSY_TIMEOUT_MS / 1000, "check_same_thread": False},
        )
        event.listen(engine, "connect", _on_sqlite_connect)
        event.listen(engine, "begin", _on_sqlite_begin)
        return engine
    return create_engine(parsed, echo=echo, pool_pre_ping=True)


def read_only(engine: Engine) -> Engine:
    """The same engine (and pool) with ``BEGIN DEFERRED`` on SQLite: for code that never writes.

    A deferred transaction that tries to write can fail with "database is locked" at once
    (SQLite does not wait when upgrading a read lock), so use it for reads only.
    """
    if engine.dialect.name != "sqlite":
        return engine
    return engine.execution_options(**{_BEGIN_OPTION: "DEFERRED"})


def make_session_factory(engine: Engine, *, for_reading: bool = False) -> sessionmaker[Session]:
    """Sessions bound to ``engine`` that keep their objects' values after commit."""
    bind = read_only(engine) if for_reading else engine
    return sessionmaker(bind=bind, expire_on_commit=False)
