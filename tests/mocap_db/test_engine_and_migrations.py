"""The engine factory and the migrations, on SQLite and PostgreSQL."""

from __future__ import annotations

import multiprocessing
import sqlite3
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import text
from sqlalchemy.orm import Session

from mocap_db import Base, make_engine, read_only, utcnow
from mocap_db.migrations import current_revision, head_revision, upgrade_database
from mocap_db.postgres import temporary_pg_database
from service.models import ApiKeyRecord
from tests.support.databases import PG_ADMIN_URL


def test_the_migrations_create_exactly_the_orm_tables(database_url: str) -> None:
    assert current_revision(database_url) == head_revision()
    upgrade_database(database_url)  # a second run is a no-op
    engine = make_engine(database_url)
    try:
        with engine.connect() as conn:
            diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    finally:
        engine.dispose()
    assert diff == []
    assert {"jobs", "api_keys"} <= set(Base.metadata.tables)


def test_api_key_times_come_back_aware(database_url: str) -> None:
    engine = make_engine(database_url)
    now = utcnow()
    with Session(engine) as session, session.begin():
        session.add(
            ApiKeyRecord(
                id="k" * 16,
                name="n",
                prefix="mk_kkkkkk",
                secret_hash="0" * 64,
                scopes="search,jobs",
                created_at=now,
            )
        )
    with Session(engine) as session:
        row = session.get(ApiKeyRecord, "k" * 16)
        assert row is not None and row.created_at == now and row.created_at.tzinfo is not None
    engine.dispose()


def test_sqlite_runs_in_wal_with_immediate_writers(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path}/w.db"
    upgrade_database(url)
    engine = make_engine(url)
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() == 30_000
    # A writer's transaction holds the write lock from its BEGIN, before it writes anything ...
    other = sqlite3.connect(tmp_path / "w.db", timeout=0.1, isolation_level=None)
    with engine.begin() as conn:
        conn.execute(text("SELECT 1"))
        with pytest.raises(sqlite3.OperationalError, match="locked"):
            other.execute("BEGIN IMMEDIATE")
        # ... while a reader (BEGIN DEFERRED) is not blocked by it.
        with read_only(engine).connect() as reader:
            assert reader.execute(text("SELECT count(*) FROM jobs")).scalar() == 0
    other.execute("BEGIN IMMEDIATE")
    other.execute("ROLLBACK")
    other.close()
    engine.dispose()


def test_concurrent_upgrades_of_a_fresh_database_do_not_collide(database_url: str) -> None:
    """The server and its workers all upgrade at start: processes racing on a fresh database."""
    if database_url.startswith("sqlite"):
        url = database_url.replace("jobs.db", "fresh.db")
        drop = None
    else:
        url, drop = temporary_pg_database(PG_ADMIN_URL, "mocap_test_fresh_")
    try:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=3, mp_context=ctx) as pool:
            for future in [pool.submit(upgrade_database, url) for _ in range(3)]:
                future.result(timeout=120)
        assert current_revision(url) == head_revision()
    finally:
        if drop is not None:
            drop()


def test_postgresql_urls_get_the_psycopg_driver() -> None:
    engine = make_engine("postgresql://postgres@127.0.0.1:5432/postgres")
    assert engine.dialect.driver == "psycopg"
    engine.dispose()
    with pytest.raises(ValueError):
        make_engine("sqlite://")
