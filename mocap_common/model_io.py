"""Versioned ``.npz`` bundles for the learned models: named arrays plus a JSON header."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray


def save_bundle(
    path: str | Path,
    *,
    fmt: str,
    version: int,
    meta: dict[str, Any],
    arrays: dict[str, NDArray[Any]],
) -> Path:
    """Write ``arrays`` and ``{"format", "version", **meta}`` to ``path``."""
    target = Path(path)
    header = {"format": fmt, "version": version, **meta}
    with target.open("wb") as fh:
        payload: dict[str, Any] = {"meta": np.array(json.dumps(header)), **arrays}
        np.savez(fh, **payload)
    return target


def load_bundle(
    path: str | Path, *, fmt: str, version: int
) -> tuple[dict[str, Any], dict[str, NDArray[Any]]]:
    """Read a bundle of format ``fmt`` and ``version``; anything else is a ``ValueError``."""
    try:
        with np.load(Path(path), allow_pickle=False) as data:
            meta: dict[str, Any] = json.loads(str(data["meta"]))
            arrays = {k: np.asarray(data[k]) for k in data.files if k != "meta"}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not a {fmt} bundle ({exc})") from exc
    if meta.get("format") != fmt or meta.get("version") != version:
        raise ValueError(
            f"{path}: expected a {fmt} bundle version {version}, found "
            f"{meta.get('format')!r} version {meta.get('version')!r}"
        )
    return meta, arrays
