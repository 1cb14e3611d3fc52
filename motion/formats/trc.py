"""Motion Analysis TRC marker files: reader and writer.

Two layouts are read:

- the standard one::

      PathFileType  4  (X/Y/Z)  name.trc
      DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame ...
      60.0  60.0  100  35  mm  60.0  1  100
      Frame#  Time  Marker1      Marker2  ...
                    X1  Y1  Z1   X2  Y2  Z2 ...
      <optional blank line>
      1  0.000  x  y  z  x  y  z ...

- the reduced one of the thesis's Appendix A: the same without the first three lines, the frame
  rate then coming from the Time column.

Cells are separated by tabs (or, in files without tabs, by any whitespace). An empty cell is a
missing coordinate, as is a ``NaN`` cell (OpenSim writes those); a marker with any missing
coordinate is missing in that frame: NaN position and tracking 0. Every malformed input raises
:class:`~motion.errors.MotionFormatError` with the file and line; sizes are bounded by
:class:`~motion.limits.ReadLimits`.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from motion.clip import FloatArray, PointMotion
from motion.errors import LimitExceededError, MotionFormatError
from motion.formats._text import Source, load_text
from motion.limits import DEFAULT_LIMITS, ReadLimits

HEADER_KEYS = (
    "DataRate", "CameraRate", "NumFrames", "NumMarkers", "Units", "OrigDataRate",
    "OrigDataStartFrame", "OrigNumFrames",
)  # fmt: skip
_UNIT_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001}
_COORD_LABEL = re.compile(r"[XYZ]\d+", re.IGNORECASE)
_SNAP_TOLERANCE = 0.002
"""Relative distance under which a rate estimated from the Time column is rounded to an integer
(times are usually printed to the millisecond, so 60 fps reads back as 59.96)."""


@dataclass
class _Header:
    """What the first three lines of the standard layout declare."""

    fps: float
    n_frames: int
    n_markers: int
    units: str | None
    values: dict[str, str] = field(default_factory=dict)


class _Lines:
    """The file's lines with a cursor over the non-blank ones."""

    def __init__(self, text: str, file: str):
        self.lines = text.split("\n")
        self.file = file
        self.i = 0

    def error(self, reason: str, line: int) -> MotionFormatError:
        return MotionFormatError(reason, file=self.file, line=line)

    def next_nonblank(self, what: str) -> tuple[int, str]:
        """Return ``(1-based line number, line)`` of the next non-blank line."""
        while self.i < len(self.lines):
            line = self.lines[self.i]
            self.i += 1
            if line.strip():
                return self.i, line
        raise self.error(f"unexpected end of file, expected {what}", len(self.lines))


def _cells(line: str) -> list[str]:
    """Split a row by tabs when it has any (keeping empty cells), else by whitespace."""
    if "\t" in line:
        return [c.strip() for c in line.split("\t")]
    return line.split()


def _whole_number(value: str, key: str, lines: _Lines, lineno: int) -> int:
    if not value.isdigit():
        raise lines.error(f"{key} must be a whole number, found {value!r:.40}", lineno)
    return int(value)


def _read_header(lines: _Lines, limits: ReadLimits) -> _Header:
    lines.next_nonblank("the PathFileType line")
    keys_at, keys_line = lines.next_nonblank("the header keys (DataRate NumFrames ...)")
    values_at, values_line = lines.next_nonblank("the header values")
    keys = [k for k in _cells(keys_line) if k]
    values = [v for v in _cells(values_line) if v]
    if "datarate" not in (k.lower() for k in keys):
        raise lines.error("expected the header keys (DataRate CameraRate NumFrames ...)", keys_at)
    if len(values) < len(keys):
        raise lines.error(f"{len(keys)} header keys but {len(values)} values", values_at)
    declared = {k.lower(): v for k, v in zip(keys, values, strict=False)}
    for key in ("DataRate", "NumFrames", "NumMarkers"):
        if key.lower() not in declared:
            raise lines.error(f"header has no {key}", keys_at)
    try:
        fps = float(declared["datarate"])
    except ValueError:
        fps = math.nan
    if not (math.isfinite(fps) and fps > 0):
        raise lines.error(
            f"DataRate must be a positive number, found {declared['datarate']!r:.40}", values_at
        )
    n_frames = _whole_number(declared["numframes"], "NumFrames", lines, values_at)
    n_markers = _whole_number(declared["nummarkers"], "NumMarkers", lines, values_at)
    if n_markers > limits.max_markers:
        raise LimitExceededError(
            f"{n_markers} markers declared, the limit is {limits.max_markers}",
            file=lines.file,
            line=values_at,
        )
    refused = limits.check_frames(n_frames, 3 * n_markers)
    if refused:
        raise LimitExceededError(refused, file=lines.file, line=values_at)
    return _Header(
        fps=fps,
        n_frames=n_frames,
        n_markers=n_markers,
        units=declared.get("units"),
        values=dict(zip(keys, values, strict=False)),
    )


def _read_names(line: str, lineno: int, lines: _Lines) -> list[str]:
    """Marker names of the ``Frame# Time ...`` row (possibly not one per marker)."""
    cells = [c for c in _cells(line) if c]
    if len(cells) < 2 or cells[0].lower() != "frame#" or cells[1].lower() != "time":
        raise lines.error("expected the 'Frame#  Time  marker names...' row", lineno)
    return cells[2:]


def _read_coordinate_row(line: str, lineno: int, lines: _Lines, limits: ReadLimits) -> int:
    """Check the ``X1 Y1 Z1 X2 ...`` row and return the number of markers it names."""
    labels = line.split()
    bad = next((label for label in labels if not _COORD_LABEL.fullmatch(label)), None)
    if bad is not None or not labels:
        raise lines.error(f"expected the 'X1 Y1 Z1 X2 ...' row, found {bad!r:.40}", lineno)
    if len(labels) % 3:
        raise lines.error(f"{len(labels)} coordinate labels, not a multiple of 3", lineno)
    n_markers = len(labels) // 3
    if n_markers > limits.max_markers:
        raise LimitExceededError(
            f"{n_markers} markers, the limit is {limits.max_markers}", file=lines.file, line=lineno
        )
    return n_markers


def _row_cells(line: str, lineno: int, n_columns: int, lines: _Lines) -> list[str]:
    cells = _cells(line)
    if len(cells) > n_columns:
        if any(cells[n_columns:]):
            raise lines.error(f"row has {len(cells)} values, expected {n_columns}", lineno)
        cells = cells[:n_columns]
    elif len(cells) < n_columns:
        if "\t" not in line:
            raise lines.error(f"row has {len(cells)} values, expected {n_columns}", lineno)
        # Exporters leave trailing missing markers out of tab-separated rows altogether.
        cells = cells + [""] * (n_columns - len(cells))
    if not cells[0] or not cells[1]:
        raise lines.error("Frame# and Time must not be empty", lineno)
    return [c or "nan" for c in cells]


def _locate_bad_cell(rows: list[list[str]], row_lines: list[int], lines: _Lines) -> None:
    for cells, lineno in zip(rows, row_lines, strict=True):
        for cell in cells:
            try:
                float(cell)
            except ValueError:
                raise lines.error(f"not a number: {cell[:40]!r}", lineno) from None


def _read_rows(
    lines: _Lines, n_markers: int, declared_frames: int | None, limits: ReadLimits
) -> tuple[FloatArray, list[int]]:
    """Parse the data rows; returns values of shape (n_rows, 2 + 3 n_markers) and line numbers."""
    n_columns = 2 + 3 * n_markers
    max_rows = limits.max_frames if declared_frames is None else declared_frames
    rows: list[list[str]] = []
    row_lines: list[int] = []
    for lineno in range(lines.i + 1, len(lines.lines) + 1):
        line = lines.lines[lineno - 1]
        if not line.strip():
            continue
        if len(rows) >= max_rows:
            if declared_frames is not None:
                raise lines.error(f"more data rows than the {declared_frames} of NumFrames", lineno)
            raise LimitExceededError(
                f"more than {limits.max_frames} frames", file=lines.file, line=lineno
            )
        rows.append(_row_cells(line, lineno, n_columns, lines))
        row_lines.append(lineno)
    try:
        values = np.array(rows, dtype=np.float64).reshape(len(rows), n_columns)
    except ValueError:
        _locate_bad_cell(rows, row_lines, lines)
        raise lines.error("data rows are not numbers", row_lines[0]) from None
    return values, row_lines


def _check_values(values: FloatArray, row_lines: list[int], lines: _Lines) -> None:
    """Frame# and Time must be finite numbers, coordinates not infinite."""
    bad_time = ~np.isfinite(values[:, :2]).all(axis=1)
    bad_coord = np.isinf(values[:, 2:]).any(axis=1)
    bad = np.flatnonzero(bad_time | bad_coord)
    if bad.size:
        row = int(bad[0])
        bad_row = values[row]
        what = (
            "Frame# or Time is not a finite number"
            if not np.isfinite(bad_row[:2]).all()
            else "infinite coordinate"
        )
        raise lines.error(what, row_lines[row])
    frames = values[:, 0]
    not_whole = np.flatnonzero(frames != np.round(frames))
    if not_whole.size:
        raise lines.error("Frame# must be a whole number", row_lines[int(not_whole[0])])


def _rate_from_times(times: FloatArray, row_lines: list[int], lines: _Lines) -> float:
    if times.size < 2:
        raise lines.error(
            "no DataRate header and fewer than two rows: cannot tell the frame rate",
            row_lines[-1] if row_lines else len(lines.lines),
        )
    span = float(times[-1] - times[0])
    if span <= 0:
        raise lines.error("no DataRate header and the Time column does not increase", row_lines[-1])
    fps = (times.size - 1) / span
    if abs(fps - round(fps)) <= _SNAP_TOLERANCE * fps:
        fps = float(round(fps))
    return fps


def read_trc(
    source: Source, *, name: str | None = None, limits: ReadLimits = DEFAULT_LIMITS
) -> PointMotion:
    """Read a TRC marker file (a path, or the raw bytes of an upload).

    Parameters
    ----------
    source : path or bytes
    name : str, optional
        Name used in error messages (defaults to the path, or ``<upload>`` for bytes).
    limits : ReadLimits

    Returns
    -------
    PointMotion
        ``names`` of the markers (``M1..Mn`` when the names row cannot be split into one name
        per marker, with ``meta["names_guessed"] = True``), ``positions`` of shape
        (n_frames, n_markers, 3) in the file's units (NaN where a marker is missing),
        ``tracking`` of shape (n_frames, n_markers) (0 missing, 2 present), ``skeleton=None``,
        ``units`` from the header (``None`` in the reduced layout). ``meta`` holds
        ``timestamps`` and ``frame_numbers`` (shape (n_frames,)), ``names_guessed``,
        ``layout`` (``"standard"`` or ``"reduced"``) and, for the standard layout, ``header``
        (the declared key/value strings).

    Raises
    ------
    MotionFormatError
        Anything malformed, with file and line; :class:`LimitExceededError` for sizes.
    """
    text, file = load_text(source, name=name, limits=limits)
    lines = _Lines(text, file)
    _check_line_lengths(lines, limits)
    first_at, first = lines.next_nonblank("the TRC header")
    lines.i = first_at - 1
    header = _read_header(lines, limits) if first.lstrip().startswith("PathFileType") else None
    names_at, names_line = lines.next_nonblank("the 'Frame#  Time  markers...' row")
    names = _read_names(names_line, names_at, lines)
    coords_at, coords_line = lines.next_nonblank("the 'X1 Y1 Z1 ...' row")
    n_markers = _read_coordinate_row(coords_line, coords_at, lines, limits)
    if header is not None and header.n_markers != n_markers:
        raise lines.error(
            f"NumMarkers is {header.n_markers} but the coordinate row names {n_markers} markers",
            coords_at,
        )
    declared_frames = None if header is None else header.n_frames
    values, row_lines = _read_rows(lines, n_markers, declared_frames, limits)
    if declared_frames is not None and len(row_lines) != declared_frames:
        raise lines.error(
            f"NumFrames is {declared_frames} but {len(row_lines)} data rows were found",
            row_lines[-1] if row_lines else len(lines.lines),
        )
    if header is None and not row_lines:
        raise lines.error("no data rows", len(lines.lines))
    _check_values(values, row_lines, lines)
    return _build(values, names, header, row_lines, lines)


def _check_line_lengths(lines: _Lines, limits: ReadLimits) -> None:
    for lineno, line in enumerate(lines.lines, 1):
        if len(line) > limits.max_line_chars:
            raise LimitExceededError(
                f"line longer than {limits.max_line_chars} characters", file=lines.file, line=lineno
            )


def _build(
    values: FloatArray,
    names: list[str],
    header: _Header | None,
    row_lines: list[int],
    lines: _Lines,
) -> PointMotion:
    n_markers = (values.shape[1] - 2) // 3
    positions = values[:, 2:].reshape(len(values), n_markers, 3)
    missing = np.isnan(positions).any(axis=2)
    positions[missing] = np.nan
    tracking: NDArray[np.int8] = np.where(missing, 0, 2).astype(np.int8)
    times = np.ascontiguousarray(values[:, 1])
    guessed = len(names) != n_markers
    if guessed:
        names = [f"M{i + 1}" for i in range(n_markers)]
    meta: dict[str, object] = {
        "timestamps": times,
        "frame_numbers": values[:, 0].astype(np.int64),
        "names_guessed": guessed,
        "layout": "reduced" if header is None else "standard",
    }
    if header is not None:
        meta["header"] = header.values
    fps = header.fps if header is not None else _rate_from_times(times, row_lines, lines)
    return PointMotion(
        names=names,
        positions=np.ascontiguousarray(positions),
        fps=fps,
        tracking=tracking,
        skeleton=None,
        units=None if header is None else header.units,
        meta=meta,
    )


def _scale(from_units: str | None, to_units: str) -> float:
    if from_units is None or from_units == to_units:
        return 1.0
    if from_units in _UNIT_SCALE and to_units in _UNIT_SCALE:
        return _UNIT_SCALE[from_units] / _UNIT_SCALE[to_units]
    raise ValueError(f"cannot convert units {from_units!r} to {to_units!r}")


def _cell(value: float) -> str:
    return "" if math.isnan(value) else repr(value)


def format_trc(motion: PointMotion, units: str = "mm", *, file_name: str = "motion.trc") -> str:
    """Render a motion as a standard tab-separated TRC file.

    Positions are converted from ``motion.units`` to ``units`` when both are ``m``, ``cm`` or
    ``mm`` (``motion.units=None`` writes the values unchanged). NaN coordinates are written as
    empty cells. Times and frame numbers come from ``meta["timestamps"]`` and
    ``meta["frame_numbers"]`` when they have one value per frame, else ``i / fps`` and
    ``i + 1``. Floats are written with ``repr``, so reading the text back reproduces the
    positions, times, frame numbers and rate exactly.

    Parameters
    ----------
    motion : PointMotion
        ``positions`` of shape (n_frames, n_markers, 3).
    units : str
        Units to declare (and convert to).
    file_name : str
        Name written on the ``PathFileType`` line.

    Raises
    ------
    ValueError
        Marker names that are empty or contain tabs or line breaks, units that cannot be
        converted, a non-positive fps or infinite positions.
    """
    for marker in motion.names:
        if not marker.strip() or any(ch in marker for ch in "\t\n\r"):
            raise ValueError(f"marker name {marker!r} cannot be written to TRC")
    if not units or any(ch.isspace() for ch in units):
        raise ValueError(f"units {units!r} cannot be written to TRC")
    if not (math.isfinite(motion.fps) and motion.fps > 0):
        raise ValueError(f"fps must be positive, found {motion.fps!r}")
    positions = np.asarray(motion.positions, dtype=np.float64) * _scale(motion.units, units)
    if np.isinf(positions).any():
        raise ValueError("positions must not be infinite")
    n_frames, n_markers = positions.shape[:2]
    times = _times_of(motion)
    numbers = _frame_numbers_of(motion)
    rate = repr(float(motion.fps))
    out = [
        f"PathFileType\t4\t(X/Y/Z)\t{file_name}",
        "\t".join(HEADER_KEYS),
        "\t".join([rate, rate, str(n_frames), str(n_markers), units, rate, "1", str(n_frames)]),
        "\t".join(["Frame#", "Time", *(f"{m}\t\t" for m in motion.names)]).rstrip("\t"),
        "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, n_markers + 1)),
        "",
    ]
    flat = positions.reshape(n_frames, -1).tolist()
    for number, t, frame in zip(numbers, times, flat, strict=True):
        out.append("\t".join([str(number), repr(t), *map(_cell, frame)]))
    return "\n".join(out) + "\n"


def _times_of(motion: PointMotion) -> list[float]:
    stamps = motion.meta.get("timestamps")
    if stamps is not None:
        values = np.asarray(stamps, dtype=np.float64)
        if values.shape == (motion.n_frames,):
            return [float(t) for t in values]
    return [i / motion.fps for i in range(motion.n_frames)]


def _frame_numbers_of(motion: PointMotion) -> list[int]:
    numbers = motion.meta.get("frame_numbers")
    if numbers is not None:
        values = np.asarray(numbers)
        if values.shape == (motion.n_frames,) and np.issubdtype(values.dtype, np.integer):
            return [int(n) for n in values]
    return list(range(1, motion.n_frames + 1))


def write_trc(motion: PointMotion, path: str | os.PathLike[str], units: str = "mm") -> Path:
    """Write ``motion`` to ``path`` as TRC (parents of the path must exist); return the path."""
    target = Path(path)
    target.write_text(format_trc(motion, units, file_name=target.name), encoding="utf-8")
    return target
