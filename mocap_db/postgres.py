"""Scratch PostgreSQL databases, for the jobs benchmark and the tests that need a clean one."""

from __future__ import annotations

import secrets
from collections.abc import Callable

from mocap_db.engine import normalise_url


def temporary_pg_database(admin_url: str, prefix: str) -> tuple[str, Callable[[], None]]:
    """Create a database named ``<prefix><random>``; returns its URL and a function dropping it."""
    import psycopg

    admin = normalise_url(admin_url)
    name = f"{prefix}{secrets.token_hex(4)}"
    dsn = admin.set(drivername="postgresql").render_as_string(hide_password=False)
    with psycopg.connect(dsn, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')

    def drop() -> None:
        with psycopg.connect(dsn, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')

    url = admin.set(database=name).render_as_string(hide_password=False)
    return url, drop
