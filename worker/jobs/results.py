"""The data directory: uploads, staged results and published results, named by job id.

Layout of ``DATA_DIR``::

    uploads/...                      files clients uploaded (jobs refer to them by relative path)
    results/<job id>/...             the published result of a succeeded job, written once
    results/.staging/<job id>.<n>/   what attempt ``n`` is writing (same filesystem)

An attempt writes into its own staging folder; on success the folder is renamed to
``results/<job id>`` (one ``rename``, atomic) while the job's row is locked. If that folder already
exists, an earlier attempt published it and then lost its database commit (crash): the existing
result is kept and the new staging folder discarded, so a result is written exactly once.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

UPLOADS = "uploads"
RESULTS = "results"
STAGING = ".staging"


def _check_id(job_id: str) -> str:
    if not job_id or not job_id.isalnum():
        raise ValueError(f"not a job id: {job_id!r}")
    return job_id


def uploads_dir(data_dir: Path) -> Path:
    return Path(data_dir) / UPLOADS


def result_dir(data_dir: Path, job_id: str) -> Path:
    return Path(data_dir) / RESULTS / _check_id(job_id)


def staging_dir(data_dir: Path, job_id: str, attempt: int) -> Path:
    return Path(data_dir) / RESULTS / STAGING / f"{_check_id(job_id)}.{attempt}"


def fresh_staging_dir(data_dir: Path, job_id: str, attempt: int) -> Path:
    """An empty staging folder for this attempt (a leftover of a crashed run is cleared)."""
    path = staging_dir(data_dir, job_id, attempt)
    if path.exists():
        shutil.rmtree(path)
    path.mkdir(parents=True)
    return path


def discard_staging(data_dir: Path, job_id: str) -> None:
    """Remove every staging folder of a job (all attempts)."""
    root = Path(data_dir) / RESULTS / STAGING
    if root.is_dir():
        for path in root.glob(f"{_check_id(job_id)}.*"):
            shutil.rmtree(path, ignore_errors=True)


def list_files(folder: Path) -> list[str]:
    """Relative POSIX paths of the regular files under ``folder``, sorted."""
    if not folder.is_dir():
        return []
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def sync_tree(folder: Path) -> None:
    """fsync every file and folder under ``folder`` (before publishing, outside any lock)."""
    if not folder.is_dir():
        return
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            with path.open("rb") as fh:
                os.fsync(fh.fileno())
        elif path.is_dir():
            _fsync_dir(path)
    _fsync_dir(folder)


def publish(staging: Path, final: Path) -> list[str]:
    """Move ``staging`` to ``final`` unless ``final`` exists; returns the final file list.

    Call :func:`sync_tree` on ``staging`` first: this only renames (and syncs the parent).
    """
    if final.exists():
        shutil.rmtree(staging, ignore_errors=True)
        return list_files(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    os.rename(staging, final)
    _fsync_dir(final.parent)
    return list_files(final)
