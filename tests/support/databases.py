"""Database fixtures: SQLite files, and a PostgreSQL database made for this test session.

The PostgreSQL database (``mocap_test_<random>``) is created on the machine's server at
127.0.0.1:5432 and dropped at the end; each test that takes ``database_url`` starts on empty
tables.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import text
from sqlalchemy.engine import Engine

from mocap_db import make_engine
from mocap_db.migrations import upgrade_database
from mocap_db.postgres import temporary_pg_database

PG_ADMIN_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/postgres"


@pytest.fixture(scope="session")
def pg_url() -> Iterator[str]:
    url, drop = temporary_pg_database(PG_ADMIN_URL, "mocap_test_")
    try:
        upgrade_database(url)
        yield url
    finally:
        drop()


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path}/jobs.db"
        upgrade_database(url)
        yield url
        return
    url = request.getfixturevalue("pg_url")
    engine = make_engine(url)
    with engine.begin() as conn:
        conn.execute(text("TRUNCATE jobs, api_keys"))
    engine.dispose()
    yield url


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    url = f"sqlite:///{tmp_path}/jobs.db"
    upgrade_database(url)
    return url


@pytest.fixture
def engine(database_url: str) -> Iterator[Engine]:
    eng = make_engine(database_url)
    yield eng
    eng.dispose()
