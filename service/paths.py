"""Paths as clients see them: relative to the data folder or the library, never absolute.

The catalog stores each clip's source path as the server read it (absolute for uploads); a
response shows it relative to ``MOCAP_DATA_DIR`` (uploads: ``library/<sha256>/<name>``) or to the
folder that holds the index bundle (a library built with ``mocap index build``), else by its
file name only. Paths that were relative already are shown as they are.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from mocap_common.settings import Settings


def path_roots(settings: Settings) -> tuple[Path, ...]:
    """The folders public paths are relative to, most specific first."""
    return (settings.data_dir, settings.index_dir.parent)


def public_path(path: str | Path, *, roots: Sequence[Path]) -> str:
    """``path`` without any part of the server's file system above ``roots``."""
    p = Path(path)
    if not p.is_absolute():
        return p.as_posix()
    for root in roots:
        for base in (root.absolute(), root.resolve()):
            if p.is_relative_to(base):
                return p.relative_to(base).as_posix()
    return p.name


def public_text(text: str, *, path: str | Path, roots: Sequence[Path]) -> str:
    """``text`` (an error message) with ``path`` replaced by its public form."""
    return text.replace(str(path), public_path(path, roots=roots))
