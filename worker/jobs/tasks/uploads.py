"""Resolving the ``uploads`` a job names: paths relative to ``DATA_DIR/uploads``, never outside."""

from __future__ import annotations

from pathlib import Path, PurePosixPath

from worker.jobs.context import TaskContext
from worker.jobs.errors import PermanentTaskError

EXAMPLE_FOLDER = "9f86d081884c7d659a2feaa0c55ad015a3bf4f1b2b0b822cd15d6c15b0f00a08"
"""A folder of DATA_DIR/uploads as ``POST /v1/uploads`` names them (the file's SHA-256), for
the examples of the parameters models."""


def check_upload_path(item: str) -> str:
    """Refuse absolute paths, ``..`` and NUL (a validator for job parameters)."""
    pure = PurePosixPath(item)
    if not item or pure.is_absolute() or ".." in pure.parts or "\x00" in item:
        raise ValueError(f"not a path inside the uploads folder: {item!r}")
    return item


def resolve_upload(ctx: TaskContext, item: str) -> Path:
    """The file an upload path names; a missing one fails the job for good."""
    root = ctx.uploads_dir.resolve()
    path = (root / item).resolve()
    if not path.is_relative_to(root) or not path.is_file():
        raise PermanentTaskError(f"no uploaded file {item!r}")
    return path
