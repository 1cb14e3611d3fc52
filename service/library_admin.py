"""Library maintenance behind the admin routes (and the jobs that add clips in batches).

Uploaded files are kept under ``<data_dir>/library/<sha256>/<name>`` before they are indexed, so
the index never points at a file that could vanish with a temporary directory, and a file that
was accepted is on disk before the request returns.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from pathlib import Path

from indexer.library_build import BuildReport, add_to_index, remove_from_index
from motion.errors import LimitExceededError, MotionError
from motion.formats import MOTION_SUFFIXES, read_motion
from motion.limits import ReadLimits
from service.errors import BadRequestError
from service.index_holder import IndexHolder

_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


@dataclass(frozen=True)
class Upload:
    filename: str
    data: bytes


def safe_name(filename: str, suffixes: Collection[str] = MOTION_SUFFIXES) -> str:
    """A file name without directories or unusual characters, keeping its extension (one of
    ``suffixes``, by default the motion files')."""
    base = Path(filename.replace("\\", "/")).name
    cleaned = _SAFE.sub("_", base).strip("._") or "upload"
    suffix = Path(base).suffix.lower()
    if suffix not in suffixes:
        raise BadRequestError(
            f"{filename!r}: unsupported extension; use one of {', '.join(sorted(suffixes))}"
        )
    return cleaned[:120]


def check_limits(uploads: Sequence[Upload], *, limits: ReadLimits) -> None:
    """Read each upload within ``limits``: a file over one raises (the whole request fails).

    Other problems of a file (not a motion, no mappable skeleton) are left to the indexer, which
    reports that file as skipped and adds the others.
    """
    for upload in uploads:
        try:
            read_motion(upload.data, name=Path(upload.filename).name, limits=limits)
        except LimitExceededError:
            raise
        except MotionError:
            continue


def _discard(path: Path, data_dir: Path) -> None:
    """Remove a stored upload that was refused (and its folder, once empty)."""
    library = (data_dir / "library").resolve()
    target = path.resolve()
    if library not in target.parents:
        return
    target.unlink(missing_ok=True)
    with contextlib.suppress(OSError):
        target.parent.rmdir()


def store_upload(
    upload: Upload,
    *,
    data_dir: Path,
    folder: Path | None = None,
    suffixes: Collection[str] = MOTION_SUFFIXES,
) -> Path:
    """Write an upload under its content hash (atomically) in ``folder`` (default: the
    library's uploads, ``<data_dir>/library``); returns its path. ``suffixes``: the file-name
    extensions allowed (see :func:`safe_name`)."""
    digest = hashlib.sha256(upload.data).hexdigest()
    folder = (folder if folder is not None else data_dir / "library") / digest
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / safe_name(upload.filename, suffixes)
    if not target.exists():
        tmp = folder / f".{target.name}.{os.getpid()}.tmp"
        with tmp.open("wb") as fh:
            fh.write(upload.data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    return target


def add_uploads(
    *,
    holder: IndexHolder,
    uploads: Sequence[Upload],
    data_dir: Path,
    label: str | None = None,
    tags: Sequence[str] = (),
) -> BuildReport:
    """Store the uploads, add them to the bundle with its own models, and reload it.

    A file the indexer skips (it cannot be read or mapped) is removed again: only clips of the
    library stay under ``<data_dir>/library``.
    """
    paths = [store_upload(u, data_dir=data_dir) for u in uploads]
    report = add_paths(holder=holder, paths=paths, label=label, tags=tags)
    for file, _reason in report.skipped:
        _discard(Path(file), data_dir)
    return report


def add_paths(
    *,
    holder: IndexHolder,
    paths: Sequence[Path],
    label: str | None = None,
    tags: Sequence[str] = (),
) -> BuildReport:
    labels = {p.resolve(): label for p in paths} if label else None
    report = add_to_index(list(paths), holder.index_dir, labels=labels, tags=tags, progress=False)
    holder.reload()
    return report


def remove_clips(*, holder: IndexHolder, ids: Sequence[int]) -> list[int]:
    """Remove clips by id (each must exist) and reload the bundle."""
    with holder.use() as index:
        for clip_id in ids:
            index.bundle.clip(int(clip_id))
    remove_from_index(list(ids), holder.index_dir)
    holder.reload()
    return list(ids)
