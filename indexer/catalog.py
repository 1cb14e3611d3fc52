"""The clip catalog of an index bundle: SQLAlchemy models, records, filters and an in-memory store.

The catalog lives in memory while a bundle is open or being written, and on disk as the bytes of
an SQLite database file (``sqlite3`` serialize/deserialize). A reader therefore never touches the
file again after it has verified its checksum, and a writer produces the file in one write.
"""

from __future__ import annotations

import sqlite3
import threading
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sqlalchemy import (
    JSON,
    ColumnElement,
    DateTime,
    Engine,
    Float,
    Integer,
    String,
    create_engine,
    delete,
    exists,
    func,
    insert,
    select,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column
from sqlalchemy.pool import StaticPool

from indexer.errors import CatalogFormatError

SCHEMA_VERSION = 1
"""Stored in SQLite's ``user_version``; a catalog of another schema is refused."""

IdArray = NDArray[np.int64]


class Base(DeclarativeBase):
    """Declarative base of the catalog tables."""


class ClipRow(Base):
    """One clip of the library (table ``clips``)."""

    __tablename__ = "clips"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=False)
    source_path: Mapped[str] = mapped_column(String, nullable=False)
    content_hash: Mapped[str] = mapped_column(String(64), nullable=False, unique=True, index=True)
    label: Mapped[str | None] = mapped_column(String, nullable=True, index=True)
    tags: Mapped[list[str]] = mapped_column(JSON, nullable=False)
    skeleton: Mapped[str] = mapped_column(String, nullable=False)
    fps: Mapped[float] = mapped_column(Float, nullable=False)
    frames: Mapped[int] = mapped_column(Integer, nullable=False)
    duration_s: Mapped[float] = mapped_column(Float, nullable=False, index=True)
    added: Mapped[datetime] = mapped_column(DateTime, nullable=False)


@dataclass(frozen=True, slots=True)
class ClipRecord:
    """A catalog row as an immutable value.

    Attributes
    ----------
    id : int
        Assigned by the bundle, never reused.
    source_path : str
    content_hash : str
        SHA-256 of the source file's bytes (lower-case hex).
    label : str or None
    tags : tuple of str
    skeleton : str
        Name of the mapping table the clip was read with.
    fps : float
    frames : int
    duration_s : float
        ``frames / fps``.
    added : datetime
        When the clip entered the bundle (UTC, timezone-aware).
    """

    id: int
    source_path: str
    content_hash: str
    label: str | None
    tags: tuple[str, ...]
    skeleton: str
    fps: float
    frames: int
    duration_s: float
    added: datetime

    @classmethod
    def from_row(cls, row: ClipRow) -> ClipRecord:
        return cls(
            id=row.id,
            source_path=row.source_path,
            content_hash=row.content_hash,
            label=row.label,
            tags=tuple(row.tags),
            skeleton=row.skeleton,
            fps=row.fps,
            frames=row.frames,
            duration_s=row.duration_s,
            added=row.added.replace(tzinfo=UTC),
        )

    def as_row(self) -> dict[str, Any]:
        """The column values for an insert (``added`` stored as naive UTC)."""
        return {
            "id": self.id,
            "source_path": self.source_path,
            "content_hash": self.content_hash,
            "label": self.label,
            "tags": list(self.tags),
            "skeleton": self.skeleton,
            "fps": self.fps,
            "frames": self.frames,
            "duration_s": self.duration_s,
            "added": self.added.astimezone(UTC).replace(tzinfo=None),
        }


@dataclass(frozen=True, slots=True)
class ClipFilter:
    """Metadata criteria; a clip must meet every criterion that is set.

    Parameters
    ----------
    label : str, optional
        Exact label.
    tags : sequence of str, optional
        The clip must carry all of these tags.
    source_contains : str, optional
        Case-sensitive substring of the source path.
    min_duration, max_duration : float, optional
        Inclusive bounds on the duration in seconds.
    """

    label: str | None = None
    tags: Sequence[str] | None = None
    source_contains: str | None = None
    min_duration: float | None = None
    max_duration: float | None = None

    def clauses(self) -> list[ColumnElement[bool]]:
        """The SQL ``WHERE`` terms of this filter."""
        terms: list[ColumnElement[bool]] = []
        if self.label is not None:
            terms.append(ClipRow.label == self.label)
        for tag in dict.fromkeys(self.tags or ()):
            terms.append(_has_tag(tag))
        if self.source_contains is not None:
            terms.append(func.instr(ClipRow.source_path, self.source_contains) > 0)
        if self.min_duration is not None:
            terms.append(ClipRow.duration_s >= self.min_duration)
        if self.max_duration is not None:
            terms.append(ClipRow.duration_s <= self.max_duration)
        return terms


def _has_tag(tag: str) -> ColumnElement[bool]:
    values = func.json_each(ClipRow.tags).table_valued("value")
    return exists(select(values.c.value).where(values.c.value == tag))


class Catalog:
    """An in-memory SQLite catalog behind SQLAlchemy, safe to share between threads.

    Parameters
    ----------
    image : bytes, optional
        A database file image (from :meth:`to_bytes`); an empty catalog when omitted.
    read_only : bool
        Refuse writes (``PRAGMA query_only``).

    Raises
    ------
    CatalogFormatError
        When ``image`` is not an SQLite database with the expected schema.
    """

    def __init__(self, image: bytes | None = None, *, read_only: bool = False) -> None:
        self._lock = threading.RLock()
        self._conn = sqlite3.connect(":memory:", check_same_thread=False)
        try:
            if image is None:
                self._engine = self._make_engine()
                Base.metadata.create_all(self._engine)
                self._conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            else:
                self._conn.deserialize(image)
                self._check_schema()
                self._engine = self._make_engine()
            if read_only:
                self._conn.execute("PRAGMA query_only = ON")
        except sqlite3.DatabaseError as exc:
            self._conn.close()
            raise CatalogFormatError(f"not an SQLite catalog ({exc})") from exc
        except CatalogFormatError:
            self._conn.close()
            raise

    def _make_engine(self) -> Engine:
        conn = self._conn
        return create_engine("sqlite://", creator=lambda: conn, poolclass=StaticPool)

    def _check_schema(self) -> None:
        version = self._conn.execute("PRAGMA user_version").fetchone()[0]
        if version != SCHEMA_VERSION:
            raise CatalogFormatError(
                f"catalog schema version {version}, this reader knows {SCHEMA_VERSION}"
            )
        found = {row[1] for row in self._conn.execute("PRAGMA table_info(clips)")}
        wanted = set(ClipRow.__table__.columns.keys())
        if not wanted <= found:
            raise CatalogFormatError(f"table clips lacks columns {sorted(wanted - found)}")
        if self._conn.execute("PRAGMA quick_check").fetchone()[0] != "ok":
            raise CatalogFormatError("SQLite quick_check failed")

    @contextmanager
    def _session(self) -> Iterator[Session]:
        with self._lock, Session(self._engine) as session:
            yield session

    def close(self) -> None:
        with self._lock:
            self._engine.dispose()
            self._conn.close()

    def to_bytes(self) -> bytes:
        """The database file image."""
        with self._lock:
            return self._conn.serialize()

    def insert(self, records: Iterable[ClipRecord]) -> None:
        rows = [r.as_row() for r in records]
        if rows:
            with self._session() as session:
                session.execute(insert(ClipRow), rows)
                session.commit()

    def delete(self, ids: Iterable[int]) -> None:
        chosen = [int(i) for i in ids]
        if chosen:
            with self._session() as session:
                session.execute(delete(ClipRow).where(ClipRow.id.in_(chosen)))
                session.commit()

    def vacuum(self) -> None:
        """Reclaim the space of deleted rows."""
        with self._lock:
            self._conn.execute("VACUUM")

    def count(self) -> int:
        with self._session() as session:
            return int(session.scalar(select(func.count()).select_from(ClipRow)) or 0)

    def get(self, clip_id: int) -> ClipRecord | None:
        with self._session() as session:
            row = session.get(ClipRow, int(clip_id))
            return None if row is None else ClipRecord.from_row(row)

    def get_many(self, ids: Iterable[int]) -> dict[int, ClipRecord]:
        """The records of the given ids that exist, by id."""
        chosen = [int(i) for i in ids]
        with self._session() as session:
            rows = session.scalars(select(ClipRow).where(ClipRow.id.in_(chosen)))
            return {row.id: ClipRecord.from_row(row) for row in rows}

    def find(
        self, filters: ClipFilter, *, limit: int | None = None, offset: int = 0
    ) -> list[ClipRecord]:
        """Matching clips in id order, paged by ``limit`` and ``offset``."""
        query = select(ClipRow).where(*filters.clauses()).order_by(ClipRow.id).offset(offset)
        if limit is not None:
            query = query.limit(limit)
        with self._session() as session:
            return [ClipRecord.from_row(row) for row in session.scalars(query)]

    def ids(self, filters: ClipFilter | None = None) -> IdArray:
        """Ids of the matching clips, ascending."""
        query = select(ClipRow.id).order_by(ClipRow.id)
        if filters is not None:
            query = query.where(*filters.clauses())
        with self._session() as session:
            return np.fromiter(session.scalars(query), dtype=np.int64)

    def hashes(self) -> dict[str, int]:
        """Content hash → clip id, for duplicate detection."""
        with self._session() as session:
            rows = session.execute(select(ClipRow.content_hash, ClipRow.id))
            return {h: int(i) for h, i in rows}
