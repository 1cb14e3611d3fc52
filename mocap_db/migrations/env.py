"""Alembic environment: online migrations on the connection ``upgrade_database`` passes in."""

from __future__ import annotations

from alembic import context
from sqlalchemy.engine import Connection

from mocap_db import Base, make_engine
from service.models import ApiKeyRecord
from worker.jobs.models import JobRecord

# Every table, imported by name so that Base.metadata holds them all (autogenerate compares it).
TABLES = (ApiKeyRecord.__table__, JobRecord.__table__)

# Any constant: serialises concurrent migrations on PostgreSQL.
_PG_MIGRATION_LOCK = 72_650_419

config = context.config
target_metadata = Base.metadata


def _run(connection: Connection) -> None:
    context.configure(
        connection=connection,
        target_metadata=target_metadata,
        render_as_batch=connection.dialect.name == "sqlite",
        compare_type=True,
    )
    with context.begin_transaction():
        if connection.dialect.name == "postgresql":
            connection.exec_driver_sql(f"SELECT pg_advisory_xact_lock({_PG_MIGRATION_LOCK})")
        context.run_migrations()


def run_migrations_online() -> None:
    connection = config.attributes.get("connection")
    if connection is not None:
        _run(connection)
        return
    url = config.get_main_option("sqlalchemy.url")
    if not url:
        raise RuntimeError("no connection given and no sqlalchemy.url set")
    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            _run(conn)
            conn.commit()
    finally:
        engine.dispose()


if context.is_offline_mode():
    raise RuntimeError("offline (SQL script) migrations are not supported")
run_migrations_online()
