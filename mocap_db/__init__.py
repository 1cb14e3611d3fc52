"""The service's database, shared by the server and the workers: base, engines, migrations.

The tables live with their code (``service/models.py``: API keys; ``worker/jobs/models.py``:
jobs); the schema is changed only by the Alembic migrations in ``mocap_db/migrations``.
"""

from mocap_db.engine import (
    SQLITE_BUSY_TIMEOUT_MS,
    Base,
    UTCDateTime,
    is_sqlite,
    make_engine,
    make_session_factory,
    normalise_url,
    read_only,
    utcnow,
)

__all__ = [
    "SQLITE_BUSY_TIMEOUT_MS",
    "Base",
    "UTCDateTime",
    "is_sqlite",
    "make_engine",
    "make_session_factory",
    "normalise_url",
    "read_only",
    "utcnow",
]
