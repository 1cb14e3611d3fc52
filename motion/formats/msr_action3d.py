"""MSR Action3D skeletons in Real3D world coordinates (``aXX_sYY_eZZ_skeleton3D.txt``).

Each row is ``x y z c`` (metres, Kinect camera frame, confidence ``c`` in 0..1), 20 rows per
frame in MSR's own joint order (:data:`MSR_JOINTS`), which is not the Kinect SDK order. The reader
keeps MSR's order and names; the mapping table ``motion/mappings/msr_action3d.json`` takes them
onto the common skeleton.

The bulk of a file is parsed by numpy in one call; only when that fails, or the values are not
finite, are the lines walked one by one to report the first bad line.
"""

from __future__ import annotations

import io
import math
import os
import re
from pathlib import Path

import numpy as np

from motion.clip import FloatArray, PointMotion
from motion.errors import LimitExceededError, MotionFormatError
from motion.formats._text import Source, load_text
from motion.limits import DEFAULT_LIMITS, ReadLimits

MSR_FPS = 15.0
JOINTS_PER_FRAME = 20
COLUMNS = 4

MSR_JOINTS: tuple[str, ...] = (
    "L-shoulder", "R-shoulder", "neck", "spine", "L-hip", "R-hip", "hip centre", "L-elbow",
    "R-elbow", "L-wrist", "R-wrist", "L-hand", "R-hand", "L-knee", "R-knee", "L-ankle",
    "R-ankle", "L-foot", "R-foot", "head",
)  # fmt: skip
"""MSR's name of each joint (as in the dataset's README), in the order of the rows of a frame."""

_NAME_PATTERN = re.compile(r"a(\d+)_s(\d+)_e(\d+)_skeleton3D\.txt", re.IGNORECASE)


def parse_msr_name(path: str | os.PathLike[str]) -> dict[str, int] | None:
    """Labels encoded in an MSR file name, or ``None`` when the name does not follow the scheme.

    >>> parse_msr_name("skeleton_real3d/a07_s04_e01_skeleton3D.txt")
    {'action': 7, 'subject': 4, 'repetition': 1}
    """
    match = _NAME_PATTERN.fullmatch(Path(path).name)
    if match is None:
        return None
    action, subject, repetition = (int(g) for g in match.groups())
    return {"action": action, "subject": subject, "repetition": repetition}


def _check_sizes(lines: list[str], file: str, limits: ReadLimits) -> None:
    """Refuse over-long lines and too many frames before anything is parsed."""
    longest = max(map(len, lines))
    if longest > limits.max_line_chars:
        lineno = next(i for i, line in enumerate(lines, 1) if len(line) > limits.max_line_chars)
        raise LimitExceededError(
            f"line longer than {limits.max_line_chars} characters", file=file, line=lineno
        )
    max_rows = limits.max_frames * JOINTS_PER_FRAME
    if len(lines) <= max_rows:  # cheap bound: blank lines only make the real count smaller
        return
    rows = 0
    for lineno, line in enumerate(lines, 1):
        if line.strip():
            rows += 1
            if rows > max_rows:
                raise LimitExceededError(
                    f"more than {limits.max_frames} frames", file=file, line=lineno
                )


def _scan_rows(lines: list[str], file: str) -> FloatArray:
    """Parse row by row, raising at the first bad line; returns shape (n_rows, 4)."""
    rows: list[list[float]] = []
    for lineno, line in enumerate(lines, 1):
        tokens = line.split()
        if not tokens:
            continue
        if len(tokens) != COLUMNS:
            raise MotionFormatError(
                f"expected 4 columns (x y z c), found {len(tokens)}", file=file, line=lineno
            )
        try:
            values = [float(t) for t in tokens]
        except ValueError:
            bad = next(t for t in tokens if not _is_float(t))
            raise MotionFormatError(f"not a number: {bad[:40]!r}", file=file, line=lineno) from None
        if not all(math.isfinite(v) for v in values):
            raise MotionFormatError("NaN or infinite value", file=file, line=lineno)
        rows.append(values)
    return np.array(rows, dtype=np.float64).reshape(-1, COLUMNS)


def _is_float(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def _parse_rows(text: str, lines: list[str], file: str) -> FloatArray:
    try:
        rows = np.loadtxt(io.StringIO(text), dtype=np.float64, comments=None, ndmin=2)
    except ValueError:
        return _scan_rows(lines, file)
    if rows.shape[1] != COLUMNS or not np.isfinite(rows).all():
        return _scan_rows(lines, file)
    return rows


def read_msr_action3d(
    source: Source, *, name: str | None = None, limits: ReadLimits = DEFAULT_LIMITS
) -> PointMotion:
    """Read an MSR Action3D Real3D skeleton file (a path, or raw bytes).

    Parameters
    ----------
    source : path or bytes
    name : str, optional
        Name used in error messages (defaults to the path, or ``<upload>`` for bytes); the
        labels of :func:`parse_msr_name` are taken from it when it matches.
    limits : ReadLimits

    Returns
    -------
    PointMotion
        ``names`` = :data:`MSR_JOINTS`, ``positions`` of shape (n_frames, 20, 3) in metres
        (MSR's row order), ``fps=15.0``, ``skeleton="msr_action3d"``, ``units="m"``, and
        ``tracking`` of shape (n_frames, 20): 0 for every joint of an all-zero frame (tracking
        lost), else 2 where the confidence is positive and 1 where it is zero or below.
        ``meta["confidence"]`` holds the raw confidences, shape (n_frames, 20), MSR order;
        ``meta`` also holds ``action``, ``subject`` and ``repetition`` when the name has them.

    Raises
    ------
    MotionFormatError
        Anything malformed, with file and line; :class:`LimitExceededError` for sizes.
    """
    text, file = load_text(source, name=name, limits=limits)
    lines = text.split("\n")
    _check_sizes(lines, file, limits)
    if not text.strip():
        raise MotionFormatError("no data rows", file=file, line=1)
    rows = _parse_rows(text, lines, file)
    if rows.shape[0] % JOINTS_PER_FRAME:
        last = max(i for i, line in enumerate(lines, 1) if line.strip())
        raise MotionFormatError(
            f"{rows.shape[0]} rows is not a multiple of 20 (20 joint rows per frame)",
            file=file,
            line=last,
        )
    refused = limits.check_frames(rows.shape[0] // JOINTS_PER_FRAME, JOINTS_PER_FRAME * COLUMNS)
    if refused:
        raise LimitExceededError(refused, file=file, line=1)
    frames = rows.reshape(-1, JOINTS_PER_FRAME, COLUMNS)
    positions = np.ascontiguousarray(frames[:, :, :3])
    confidence = np.ascontiguousarray(frames[:, :, 3])
    tracking = np.where(confidence > 0, 2, 1).astype(np.int8)
    tracking[np.all(positions == 0.0, axis=(1, 2))] = 0
    meta: dict[str, object] = {"confidence": confidence}
    meta.update(parse_msr_name(file) or {})
    return PointMotion(
        names=list(MSR_JOINTS),
        positions=positions,
        fps=MSR_FPS,
        tracking=tracking,
        skeleton="msr_action3d",
        units="m",
        meta=meta,
    )
