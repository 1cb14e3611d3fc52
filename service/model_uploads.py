"""Model files a client uploads for jobs (``POST /v1/uploads``): checked before they are stored.

Every learned model the project writes is a versioned ``.npz`` bundle
(:mod:`mocap_common.model_io`): named arrays and a JSON header naming its format and version.
An upload is accepted when it loads as a bundle of one of :data:`MODEL_FORMATS` at the version
this server reads; the two that jobs take (a correction model, a synthesis model) are loaded in
full by their own class, so a file that passes is one the job can use.
"""

from __future__ import annotations

import io
import json
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mocap_common.model_io import load_bundle
from service.errors import ServiceError

MODEL_SUFFIXES: frozenset[str] = frozenset({".npz"})
"""File-name suffixes (lower case) of model uploads."""


class ModelUploadError(ServiceError):
    """An uploaded model file that is not a model bundle of a known format and version."""

    status = 422


def _correction(path: Path) -> None:
    from worker.correction.model import CorrectionModel

    CorrectionModel.load(path)


def _synthesis(path: Path) -> None:
    from worker.synthesis.model import MotionSynthesisModel

    MotionSynthesisModel.load(path)


def _bundle(fmt: str, version: int) -> Callable[[Path], None]:
    def check(path: Path) -> None:
        load_bundle(path, fmt=fmt, version=version)

    return check


def _formats() -> dict[str, tuple[int, str, Callable[[Path], None]]]:
    """format → (version read here, what it is, the check that loads it)."""
    from indexer import encoder, ksvd, sequences
    from worker.correction import gp
    from worker.correction import model as correction
    from worker.synthesis import model as synthesis

    return {
        correction.MODEL_FORMAT: (
            correction.MODEL_VERSION,
            "posture-correction model (the correction kind's `model`)",
            _correction,
        ),
        synthesis.MODEL_FORMAT: (
            synthesis.MODEL_VERSION,
            "variation-synthesis model",
            _synthesis,
        ),
        gp.BUNDLE_FORMAT: (
            gp.BUNDLE_VERSION,
            "posture-correction prior",
            _bundle(gp.BUNDLE_FORMAT, gp.BUNDLE_VERSION),
        ),
        "ksvd": (ksvd.FORMAT_VERSION, "K-SVD dictionary", _bundle("ksvd", ksvd.FORMAT_VERSION)),
        "pyramid-encoder": (
            encoder.FORMAT_VERSION,
            "STPM pyramid encoder",
            _bundle("pyramid-encoder", encoder.FORMAT_VERSION),
        ),
        "sequence-encoder": (
            sequences.FORMAT_VERSION,
            "first-stage sequence encoder",
            _bundle("sequence-encoder", sequences.FORMAT_VERSION),
        ),
    }


def model_formats() -> dict[str, int]:
    """Every model format an upload may have, with the version this server reads."""
    return {fmt: version for fmt, (version, _, _) in _formats().items()}


def _header(path: Path, name: str) -> dict[str, Any]:
    try:
        with np.load(path, allow_pickle=False) as data:
            if "meta" not in data.files:
                raise ModelUploadError(f"{name}: an .npz without the 'meta' header of a model")
            header = json.loads(str(data["meta"]))
    except ModelUploadError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise ModelUploadError(f"{name}: not an .npz model bundle ({exc})") from None
    if not isinstance(header, dict):
        raise ModelUploadError(f"{name}: the 'meta' header is not a JSON object")
    return header


def _check_sizes(data: bytes, name: str, max_bytes: int) -> None:
    """Refuse an archive that would expand past ``max_bytes`` (bundles are stored, not deflated)."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            expanded = sum(info.file_size for info in archive.infolist())
    except (zipfile.BadZipFile, OSError, ValueError) as exc:
        raise ModelUploadError(f"{name}: not an .npz model bundle ({exc})") from None
    if expanded > max_bytes:
        raise ModelUploadError(
            f"{name}: its arrays take {expanded} bytes unpacked; the limit is {max_bytes}"
        )


def check_model(data: bytes, name: str, *, max_bytes: int) -> str:
    """The format of an uploaded model file; raises :class:`ModelUploadError` naming the problem.

    Parameters
    ----------
    data : bytes
        The file's content.
    name : str
        Its file name (for the messages).
    max_bytes : int
        The most its arrays may take once unpacked.
    """
    _check_sizes(data, name, max_bytes)
    formats = _formats()
    with tempfile.TemporaryDirectory(prefix="mocap-model-") as tmp:
        path = Path(tmp) / "model.npz"
        path.write_bytes(data)
        header = _header(path, name)
        fmt, version = header.get("format"), header.get("version")
        known = ", ".join(f"{f} v{v}" for f, (v, _, _) in sorted(formats.items()))
        if not isinstance(fmt, str) or fmt not in formats:
            raise ModelUploadError(f"{name}: unknown model format {fmt!r} (known: {known})")
        expected, what, check = formats[fmt]
        if version != expected:
            raise ModelUploadError(
                f"{name}: a {what} ({fmt}) of version {version!r}; this server reads version "
                f"{expected}"
            )
        try:
            check(path)
        except ServiceError:
            raise
        except Exception as exc:
            message = str(exc).replace(str(path), name)
            raise ModelUploadError(f"{name}: not a usable {what}: {message}") from None
    return fmt
