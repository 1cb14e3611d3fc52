"""Shared helpers for the text readers: bounded file loading and decoding."""

from __future__ import annotations

import os
from pathlib import Path

from motion.errors import LimitExceededError, MotionFormatError
from motion.limits import ReadLimits

Source = str | os.PathLike[str] | bytes


def load_text(source: Source, *, name: str | None, limits: ReadLimits) -> tuple[str, str]:
    """Return ``(text, display_name)`` of a path or of raw bytes, enforcing ``max_bytes``.

    Text is decoded as UTF-8 (with or without BOM), falling back to Latin-1, and line endings
    are normalised to ``\\n``.
    """
    if isinstance(source, bytes):
        data = source
        display = name or "<upload>"
        if len(data) > limits.max_bytes:
            raise LimitExceededError(
                f"{len(data)} bytes, the limit is {limits.max_bytes}", file=display
            )
    else:
        path = Path(source)
        display = name or str(path)
        try:
            size = path.stat().st_size
        except (OSError, ValueError) as exc:
            raise MotionFormatError(
                f"cannot read file: {getattr(exc, 'strerror', None) or exc}", file=display
            ) from exc
        if size > limits.max_bytes:
            raise LimitExceededError(f"{size} bytes, the limit is {limits.max_bytes}", file=display)
        try:
            data = path.read_bytes()
        except (OSError, ValueError) as exc:
            raise MotionFormatError(
                f"cannot read file: {getattr(exc, 'strerror', None) or exc}", file=display
            ) from exc
    if b"\x00" in data[:65536]:
        raise MotionFormatError("binary data, not a text motion file", file=display)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    lines = text.count("\n") + 1
    if lines > limits.max_lines:
        raise LimitExceededError(f"{lines} lines, the limit is {limits.max_lines}", file=display)
    return text, display


def strip_comment(line: str) -> str:
    """Drop ``#`` and ``//`` comments (numbers and names never contain them)."""
    for marker in ("#", "//"):
        cut = line.find(marker)
        if cut >= 0:
            line = line[:cut]
    return line.strip()
