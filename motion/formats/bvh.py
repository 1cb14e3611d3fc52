"""BVH (Biovision Hierarchy) reader and writer.

Accepted dialects: 3- or 6-channel joints anywhere in the hierarchy (position channels on a
non-root joint replace its offset), any rotation order per joint, tabs or spaces, CRLF, End
Sites, several roots, ``#``/``//`` comments and blank lines anywhere. Every malformed input raises
:class:`~motion.errors.MotionFormatError` with the file and line; every size is bounded by
:class:`~motion.limits.ReadLimits`.
"""

from __future__ import annotations

import io
import math
import os
import re
import warnings
from collections.abc import Iterator
from pathlib import Path

import numba
import numpy as np
from numpy.typing import NDArray

from motion.clip import ALL_CHANNELS, BvhClip, BvhJoint, FloatArray
from motion.errors import LimitExceededError, MotionFormatError
from motion.formats._text import Source, load_text, strip_comment
from motion.limits import DEFAULT_LIMITS, ReadLimits

_CHANNEL_LOOKUP = {c.lower(): c for c in ALL_CHANNELS}


class _Tokens:
    """Lazy tokens of the HIERARCHY section with line numbers; braces are tokens of their own.

    Lazy so that a hostile hierarchy fails on its depth or joint limit before it is tokenised
    whole.
    """

    def __init__(self, lines: list[str], first_line: int, file: str):
        self.lines = lines
        self.first_line = first_line
        self.file = file
        self.row = 0
        self.buffer: list[str] = []
        self.buffer_line = first_line
        self.last_line = first_line + max(len(lines) - 1, 0)

    def _fill(self) -> bool:
        while not self.buffer:
            if self.row >= len(self.lines):
                return False
            line = strip_comment(self.lines[self.row]).replace("{", " { ").replace("}", " } ")
            self.buffer = line.split()[::-1]
            self.buffer_line = self.first_line + self.row
            self.row += 1
        return True

    def error(self, reason: str, line: int | None = None) -> MotionFormatError:
        return MotionFormatError(reason, file=self.file, line=line or self.line())

    # The three below run once per token: each tests the buffer before calling _fill.
    def line(self) -> int:
        return self.buffer_line if self.buffer or self._fill() else self.last_line

    def peek(self) -> str | None:
        return self.buffer[-1] if self.buffer or self._fill() else None

    def next(self, what: str) -> str:
        if self.buffer or self._fill():
            return self.buffer.pop()
        raise self.error(f"unexpected end of HIERARCHY, expected {what}")

    def expect(self, literal: str) -> None:
        if not (self.buffer or self._fill()):
            raise self.error(f"unexpected end of HIERARCHY, expected {literal!r}")
        line = self.buffer_line
        tok = self.buffer.pop()
        if tok != literal and tok.upper() != literal.upper():
            raise self.error(f"expected {literal!r}, found {tok!r}", line)

    def rest_of_line(self, what: str) -> str:
        """Join the tokens up to the end of the current line or the next brace (joint names)."""
        if not self._fill():
            raise self.error(f"unexpected end of HIERARCHY, expected {what}")
        line = self.buffer_line
        parts: list[str] = []
        while self.buffer and self.buffer[-1] not in "{}":
            parts.append(self.buffer.pop())
        if not parts:
            raise self.error(f"expected {what}", line)
        return " ".join(parts)

    def number(self, what: str) -> float:
        line = self.line()
        tok = self.next(what)
        try:
            value = float(tok)
        except ValueError:
            raise self.error(f"expected a number for {what}, found {tok!r}", line) from None
        if not math.isfinite(value):
            raise self.error(f"{what} is not finite ({tok})", line)
        return value


class _HierarchyParser:
    def __init__(self, tokens: _Tokens, limits: ReadLimits):
        self.t = tokens
        self.limits = limits
        self.joints: list[BvhJoint] = []
        self.n_channels = 0

    def parse(self) -> list[BvhJoint]:
        self.t.expect("HIERARCHY")
        while self.t.peek() is not None:
            line = self.t.line()
            tok = self.t.next("ROOT")
            if tok.upper() != "ROOT":
                raise self.t.error(f"expected 'ROOT', found {tok!r}", line)
            self._joint(parent=-1, depth=1)
        if not self.joints:
            raise self.t.error("HIERARCHY has no ROOT")
        return self.joints

    def _offset(self) -> FloatArray:
        self.t.expect("OFFSET")
        return np.array(
            [self.t.number("OFFSET x"), self.t.number("OFFSET y"), self.t.number("OFFSET z")]
        )

    def _channels(self) -> tuple[str, ...]:
        line = self.t.line()
        self.t.expect("CHANNELS")
        count_tok = self.t.next("channel count")
        count = _whole_number(count_tok)
        if count is None:
            raise self.t.error(f"expected a channel count, found {count_tok!r}", line)
        if count > self.limits.max_channels_per_joint:
            raise LimitExceededError(
                f"{count} channels on one joint, at most {self.limits.max_channels_per_joint}",
                file=self.t.file,
                line=line,
            )
        names: list[str] = []
        for _ in range(count):
            cline = self.t.line()
            raw = self.t.next("channel name")
            name = _CHANNEL_LOOKUP.get(raw.lower())
            if name is None:
                raise self.t.error(f"unknown channel {raw!r}", cline)
            if name in names:
                raise self.t.error(f"channel {name} appears twice on one joint", cline)
            names.append(name)
        return tuple(names)

    def _joint(self, parent: int, depth: int) -> None:
        if depth > self.limits.max_depth:
            raise LimitExceededError(
                f"hierarchy nested deeper than {self.limits.max_depth}",
                file=self.t.file,
                line=self.t.line(),
            )
        if len(self.joints) >= self.limits.max_joints:
            raise LimitExceededError(
                f"more than {self.limits.max_joints} joints", file=self.t.file, line=self.t.line()
            )
        name = self.t.rest_of_line("a joint name")
        self.t.expect("{")
        offset = self._offset()
        channels: tuple[str, ...] = ()
        if (self.t.peek() or "").upper() == "CHANNELS":
            channels = self._channels()
        index = len(self.joints)
        self.joints.append(BvhJoint(name=name, parent=parent, offset=offset, channels=channels))
        self.n_channels += len(channels)
        end_site: FloatArray | None = None
        while True:
            line = self.t.line()
            tok = self.t.next("'}'")
            upper = tok.upper()
            if tok == "}":
                break
            if upper == "JOINT":
                self._joint(parent=index, depth=depth + 1)
            elif upper == "END":
                self.t.expect("Site")
                self.t.expect("{")
                site = self._offset()
                self.t.expect("}")
                if end_site is not None:
                    raise self.t.error(f"joint {name!r} has two End Sites", line)
                end_site = site
            else:
                raise self.t.error(f"expected 'JOINT', 'End Site' or '}}', found {tok!r}", line)
        if end_site is not None:
            self.joints[index] = BvhJoint(name, parent, offset, channels, end_site)


_QUICK_MAX_CHARS = 1 << 20


def _quick_hierarchy(lines: list[str], limits: ReadLimits) -> tuple[list[BvhJoint], int] | None:
    """The hierarchy in the usual layout (one keyword with its values per line) in one pass.

    Returns the joints and the channel count, or None for anything else (another layout, a
    value that is wrong, a bound reached): then :class:`_HierarchyParser` reads the same
    lines, token by token, and names what is wrong. Where both succeed they agree.

    It tokenises every line before it reads any, so it takes only a hierarchy of at most
    :data:`_QUICK_MAX_CHARS` characters (a 512-joint rig is about 80 kB): a longer one is left to
    the lazy parser, which fails on a hostile one's depth or joint limit before tokenising it.
    """
    if sum(map(len, lines)) > _QUICK_MAX_CHARS:
        return None
    rows: list[list[str]] = []
    for line in lines:
        if "#" in line or "/" in line:
            line = strip_comment(line)
        parts = line.replace("{", " { ").replace("}", " } ").split()
        if parts:
            rows.append(parts)
    if not rows or len(rows[0]) != 1 or rows[0][0].upper() != "HIERARCHY":
        return None
    joints: list[BvhJoint] = []
    end_sites: dict[int, FloatArray] = {}
    open_joints: list[int] = []
    n_channels = 0
    i, n_rows = 1, len(rows)
    while i < n_rows:
        row = rows[i]
        head = row[0].upper()
        if head in ("ROOT", "JOINT"):
            if (
                len(row) < 2
                or (head == "ROOT") != (not open_joints)
                or "{" in row
                or "}" in row
                or len(open_joints) >= limits.max_depth
                or len(joints) >= limits.max_joints
                or i + 2 >= n_rows
                or rows[i + 1] != ["{"]
            ):
                return None
            offset = _quick_offset(rows[i + 2])
            if offset is None:
                return None
            i += 3
            channels: tuple[str, ...] = ()
            if i < n_rows and rows[i][0].upper() == "CHANNELS":
                channels_row = rows[i]
                count = _whole_number(channels_row[1]) if len(channels_row) > 1 else None
                if (
                    count is None
                    or count > limits.max_channels_per_joint
                    or len(channels_row) != count + 2
                ):
                    return None
                names = [_CHANNEL_LOOKUP.get(c.lower()) for c in channels_row[2:]]
                channels = tuple(n for n in names if n is not None)
                if len(set(channels)) != count:
                    return None
                i += 1
            parent = open_joints[-1] if open_joints else -1
            open_joints.append(len(joints))
            joints.append(BvhJoint(" ".join(row[1:]), parent, offset, channels))
            n_channels += len(channels)
        elif head == "END":
            if (
                len(row) != 2
                or row[1].upper() != "SITE"
                or not open_joints
                or open_joints[-1] in end_sites
                or i + 3 >= n_rows
                or rows[i + 1] != ["{"]
                or rows[i + 3] != ["}"]
            ):
                return None
            site = _quick_offset(rows[i + 2])
            if site is None:
                return None
            end_sites[open_joints[-1]] = site
            i += 4
        elif row == ["}"] and open_joints:
            open_joints.pop()
            i += 1
        else:
            return None
    if open_joints or not joints:
        return None
    for j, site in end_sites.items():
        joint = joints[j]
        joints[j] = BvhJoint(joint.name, joint.parent, joint.offset, joint.channels, site)
    return joints, n_channels


def _quick_offset(row: list[str]) -> FloatArray | None:
    """``OFFSET x y z`` as :meth:`_HierarchyParser._offset` reads it, or None."""
    if len(row) != 4 or row[0].upper() != "OFFSET":
        return None
    try:
        values = [float(v) for v in row[1:]]
    except ValueError:
        return None
    if not all(math.isfinite(v) for v in values):
        return None
    return np.array(values)


def _whole_number(token: str) -> int | None:
    """The value of a plain ASCII digit string, else None.

    ``str.isdigit`` accepts digits ``int`` refuses (``"²"``), and ``int`` refuses more than 4300
    digits; strings of more than 18 significant digits come back as 10**18, beyond every limit.
    """
    if not (token.isascii() and token.isdigit()):
        return None
    digits = token.lstrip("0") or "0"
    return int(digits) if len(digits) <= 18 else 10**18


def _last_line(lines: list[str]) -> int:
    """1-based number of the last line (a final newline does not start another line)."""
    return len(lines) - 1 if len(lines) > 1 and lines[-1] == "" else len(lines)


def _motion_header(
    lines: list[str], start: int, file: str, limits: ReadLimits, n_channels: int
) -> tuple[int, float, int]:
    """Parse ``Frames:`` and ``Frame Time:``; return (frames, frame_time, index of first data)."""
    frames: int | None = None
    frame_time: float | None = None
    i = start
    while i < len(lines) and (frames is None or frame_time is None):
        line = strip_comment(lines[i])
        lineno = i + 1
        i += 1
        if not line:
            continue
        key, sep, value = line.partition(":")
        key_norm = " ".join(key.lower().split())
        if not sep or key_norm not in ("frames", "frame time"):
            expected = "Frames:" if frames is None else "Frame Time:"
            raise MotionFormatError(
                f"expected {expected!r}, found {line[:40]!r}", file=file, line=lineno
            )
        value = value.strip()
        if key_norm == "frames":
            frames = _whole_number(value)
            if frames is None:
                raise MotionFormatError(
                    f"Frames must be a whole number, found {value!r}", file=file, line=lineno
                )
            refused = limits.check_frames(frames, n_channels)
            if refused:
                raise LimitExceededError(refused, file=file, line=lineno)
        else:
            try:
                frame_time = float(value)
            except ValueError:
                raise MotionFormatError(
                    f"Frame Time must be a number, found {value!r}", file=file, line=lineno
                ) from None
            if not math.isfinite(frame_time) or frame_time <= 0:
                raise MotionFormatError(
                    f"Frame Time must be positive, found {value}", file=file, line=lineno
                )
    if frames is None or frame_time is None:
        missing = "Frames:" if frames is None else "Frame Time:"
        raise MotionFormatError(
            f"MOTION section has no {missing!r}", file=file, line=_last_line(lines)
        )
    return frames, frame_time, i


def _data_rows(lines: list[str], start: int) -> Iterator[tuple[int, str]]:
    for i in range(start, len(lines)):
        line = strip_comment(lines[i])
        if line:
            yield i + 1, line


_CHUNK_ROWS = 256


def _convert(
    tokens: list[str], row_lines: list[int], n_channels: int, file: str, first_row: int
) -> FloatArray:
    """Rows of tokens to floats in one call; rows are located only when something is wrong."""
    try:
        block = np.array(tokens, dtype=np.float64).reshape(len(row_lines), n_channels)
    except ValueError:
        index = next(i for i, t in enumerate(tokens) if not _is_float(t))
        raise MotionFormatError(
            f"not a number: {tokens[index][:40]!r}", file=file, line=row_lines[index // n_channels]
        ) from None
    finite = np.isfinite(block).all(axis=1)
    if not finite.all():
        bad = int(np.flatnonzero(~finite)[0])
        raise MotionFormatError(
            f"frame {first_row + bad + 1} has a NaN or infinite value",
            file=file,
            line=row_lines[bad],
        )
    return block


# Powers of ten that a double holds exactly: a mantissa below 2**53 times or divided by one of
# them is a single correctly rounded operation, the value ``float()`` gives (Clinger's fast path).
_EXACT_POWERS = np.array([10.0**k for k in range(23)])
_MAX_EXACT_MANTISSA = 2**53
_BAIL, _DONE = 0, 1


@numba.njit(cache=True, nogil=True)
def _frames_kernel(
    buf: NDArray[np.uint8], frames: int, n_channels: int, max_line: int, powers: FloatArray
) -> tuple[int, FloatArray, NDArray[np.int64]]:
    """Parse a frame block of ASCII bytes: ``(status, values, slow)``.

    ``status`` is ``_BAIL`` for anything unusual (a row of the wrong width, a token that is not
    a plain decimal number, more or fewer rows than ``frames``, a long line): the caller then
    takes the slower paths, which name what is wrong. Numbers with more significant digits
    than a double holds exactly, or a large exponent, are left to ``float()``: ``slow`` holds
    ``(flat index, start, end)`` of each, in its first rows.
    """
    n = buf.shape[0]
    values = np.empty((frames, n_channels))
    total = frames * n_channels
    slow = np.empty((min(total, 4096) if total > 0 else 1, 3), dtype=np.int64)
    n_slow = 0
    row = 0
    col = 0
    line_start = 0
    i = 0
    while i <= n:
        c = buf[i] if i < n else 10
        if c == 10:  # end of a line (or of the block)
            if i - line_start > max_line:
                return _BAIL, values, slow[:0]
            if col:
                if col != n_channels:
                    return _BAIL, values, slow[:0]
                row += 1
                col = 0
            i += 1
            line_start = i
            continue
        if c == 32 or c == 9:
            i += 1
            continue
        if c == 35 or (c == 47 and i + 1 < n and buf[i + 1] == 47):  # a comment to line end
            while i < n and buf[i] != 10:
                i += 1
            continue
        if row >= frames or col >= n_channels:
            return _BAIL, values, slow[:0]
        start = i
        negative = False
        if c == 43 or c == 45:
            negative = c == 45
            i += 1
        mantissa = 0
        digits = 0  # significant digits kept in the mantissa
        exponent = 0
        seen = 0  # digits of any kind
        exact = True
        while i < n and 48 <= buf[i] <= 57:
            d = buf[i] - 48
            if mantissa or d:
                if digits < 18:
                    mantissa = mantissa * 10 + d
                    digits += 1
                else:
                    exponent += 1
                    exact = False
            seen += 1
            i += 1
        if i < n and buf[i] == 46:
            i += 1
            while i < n and 48 <= buf[i] <= 57:
                d = buf[i] - 48
                if mantissa or d:
                    if digits < 18:
                        mantissa = mantissa * 10 + d
                        digits += 1
                        exponent -= 1
                    else:
                        exact = False
                else:
                    exponent -= 1
                seen += 1
                i += 1
        if not seen:
            return _BAIL, values, slow[:0]
        if i < n and (buf[i] == 101 or buf[i] == 69):
            i += 1
            exp_negative = False
            if i < n and (buf[i] == 43 or buf[i] == 45):
                exp_negative = buf[i] == 45
                i += 1
            exp_digits = 0
            written = 0
            while i < n and 48 <= buf[i] <= 57:
                if written < 100_000:
                    written = written * 10 + (buf[i] - 48)
                exp_digits += 1
                i += 1
            if not exp_digits:
                return _BAIL, values, slow[:0]
            exponent += -written if exp_negative else written
        if i < n:
            t = buf[i]
            if not (t == 32 or t == 9 or t == 10 or t == 35 or t == 47):
                return _BAIL, values, slow[:0]
        flat = row * n_channels + col
        if exact and mantissa < 9007199254740992 and -22 <= exponent <= 22:
            value = float(mantissa)
            value = value * powers[exponent] if exponent >= 0 else value / powers[-exponent]
            values[row, col] = -value if negative else value
        else:
            if n_slow == slow.shape[0]:
                grown = np.empty((min(total, 2 * n_slow), 3), dtype=np.int64)
                grown[:n_slow] = slow
                slow = grown
            slow[n_slow, 0] = flat
            slow[n_slow, 1] = start
            slow[n_slow, 2] = i
            n_slow += 1
        col += 1
    if row != frames:
        return _BAIL, values, slow[:0]
    return _DONE, values, slow[:n_slow]


def _parse_block(
    lines: list[str], start: int, frames: int, n_channels: int, limits: ReadLimits
) -> FloatArray | None:
    """The whole frame block in one C-level parse, or None when anything about it is unusual.

    ``np.loadtxt`` reads a well-formed block several times faster than converting token lists;
    on None the line-by-line parser runs and names the line that is wrong.
    """
    block = lines[start:]
    if not n_channels or not block or max(map(len, block)) > limits.max_line_chars:
        return None
    text = "\n".join(block)
    if "//" in text:  # loadtxt has a fast path for one comment marker only
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data"
            values = np.loadtxt(io.StringIO(text), dtype=np.float64, comments="#", ndmin=2)
    except ValueError:
        return None
    if values.shape != (frames, n_channels) or not np.isfinite(values).all():
        return None
    return values


def _parse_kernel(
    lines: list[str], start: int, frames: int, n_channels: int, limits: ReadLimits
) -> FloatArray | None:
    """The frame block through :func:`_frames_kernel`, or None when it bails or when too many
    numbers need ``float()`` (then ``np.loadtxt`` is faster)."""
    data = "\n".join(lines[start:]).encode("utf-8")
    # Never allocate beyond what the text could fill (a row of n values takes 2n characters).
    if not n_channels or frames > (len(data) + 1) // (2 * n_channels):
        return None
    status, values, slow = _frames_kernel(
        np.frombuffer(data, dtype=np.uint8),
        frames,
        n_channels,
        limits.max_line_chars,
        _EXACT_POWERS,
    )
    if status != _DONE or len(slow) * 8 > values.size:
        return None
    if len(slow):
        flat = values.reshape(-1)
        for index, begin, end in slow.tolist():
            flat[index] = float(data[begin:end])
        if not np.isfinite(flat[slow[:, 0]]).all():
            return None
    return values


def _parse_values(
    lines: list[str],
    start: int,
    frames: int,
    n_channels: int,
    file: str,
    limits: ReadLimits,
    vectorised: bool = True,
) -> FloatArray:
    if vectorised:
        fast = _parse_kernel(lines, start, frames, n_channels, limits)
        if fast is None:
            fast = _parse_block(lines, start, frames, n_channels, limits)
        if fast is not None:
            return fast
    # A row of n values takes at least 2n characters with its separators, so a short file that
    # declares many frames cannot make us allocate more than its own text could fill.
    if n_channels:
        chars = sum(len(line) + 1 for line in lines[start:])
        capacity = min(frames, chars // (2 * n_channels))
    else:
        capacity = frames
    values = np.empty((capacity, n_channels), dtype=np.float64)
    row = 0
    tokens: list[str] = []
    row_lines: list[int] = []
    for lineno, line in _data_rows(lines, start):
        if len(line) > limits.max_line_chars:
            raise LimitExceededError(
                f"line longer than {limits.max_line_chars} characters", file=file, line=lineno
            )
        if row + len(row_lines) >= frames:
            raise MotionFormatError(
                f"more frame lines than the {frames} declared", file=file, line=lineno
            )
        parts = line.split()
        if len(parts) != n_channels:
            raise MotionFormatError(
                f"frame {row + len(row_lines) + 1} has {len(parts)} values, the hierarchy "
                f"declares {n_channels}",
                file=file,
                line=lineno,
            )
        tokens.extend(parts)
        row_lines.append(lineno)
        if len(row_lines) == _CHUNK_ROWS:
            values[row : row + _CHUNK_ROWS] = _convert(tokens, row_lines, n_channels, file, row)
            row += _CHUNK_ROWS
            tokens, row_lines = [], []
    if row_lines and n_channels:
        values[row : row + len(row_lines)] = _convert(tokens, row_lines, n_channels, file, row)
    row += len(row_lines)
    if row != frames and n_channels:  # without channels, frame lines are blank (and skipped)
        raise MotionFormatError(
            f"{frames} frames declared, {row} found", file=file, line=_last_line(lines)
        )
    return values


def _is_float(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def read_bvh(
    source: Source,
    *,
    name: str | None = None,
    limits: ReadLimits = DEFAULT_LIMITS,
    vectorised: bool = True,
) -> BvhClip:
    """Read a BVH file (a path, or the raw bytes of an upload).

    Parameters
    ----------
    source : path or bytes
    name : str, optional
        Name used in error messages (defaults to the path, or ``<upload>`` for bytes).
    limits : ReadLimits
    vectorised : bool
        Parse a well-formed frame block in one ``np.loadtxt`` call (anything unusual falls back
        to the line-by-line parser, which names the bad line); False: line by line only, the
        same values (``mocap bench read``'s baseline).

    Returns
    -------
    BvhClip

    Raises
    ------
    MotionFormatError
        Anything malformed, with file and line; :class:`LimitExceededError` for sizes.
    """
    text, file = load_text(source, name=name, limits=limits)
    lines = text.split("\n")
    # Only "m" and "M" upper-case to "M": a line that starts otherwise cannot be MOTION.
    motion_at = next(
        (
            i
            for i, line in enumerate(lines)
            if line.lstrip().startswith(("M", "m")) and strip_comment(line).upper() == "MOTION"
        ),
        None,
    )
    if motion_at is None:
        raise MotionFormatError(
            "no MOTION section (is this a BVH file?)", file=file, line=_last_line(lines)
        )
    first = next((i for i in range(motion_at) if strip_comment(lines[i])), motion_at)
    quick = _quick_hierarchy(lines[first:motion_at], limits) if vectorised else None
    if quick is not None:
        joints, n_channels = quick
    else:
        tokens = _Tokens(lines[first:motion_at], first + 1, file)
        if tokens.peek() is None:
            raise MotionFormatError(
                "no HIERARCHY section before MOTION", file=file, line=motion_at + 1
            )
        parser = _HierarchyParser(tokens, limits)
        joints = parser.parse()
        n_channels = parser.n_channels
    frames, frame_time, data_start = _motion_header(lines, motion_at + 1, file, limits, n_channels)
    values = _parse_values(
        lines, data_start, frames, n_channels, file, limits, vectorised=vectorised
    )
    return BvhClip(joints=joints, values=values, frame_time=frame_time)


def _fmt(value: float) -> str:
    return repr(float(value))


_UNWRITABLE_NAME = re.compile(r"[{}#]|//|\s\s|^\s|\s$|[\n\r\t]")


def _check_writable(clip: BvhClip) -> None:
    """Refuse what the format cannot carry, so that every written file reads back."""
    for joint in clip.joints:
        if not joint.name or _UNWRITABLE_NAME.search(joint.name):
            raise ValueError(f"joint name {joint.name!r} cannot be written to BVH")
    expected = sum(len(j.channels) for j in clip.joints)
    if clip.values.ndim != 2 or clip.values.shape[1] != expected:
        raise ValueError(
            f"values have shape {clip.values.shape}, the hierarchy needs {expected} columns"
        )
    if not np.all(np.isfinite(clip.values)):
        raise ValueError("values contain NaN or infinity")
    if not (math.isfinite(clip.frame_time) and clip.frame_time > 0):
        raise ValueError(f"frame time must be positive, not {clip.frame_time}")


def format_bvh(clip: BvhClip) -> str:
    """Render a clip as BVH text; ``read_bvh(format_bvh(c))`` reproduces ``c`` exactly.

    Raises
    ------
    ValueError
        For a clip the format cannot carry (names with braces, comment markers or runs of
        white space; non-finite values; a values table that does not fit the hierarchy).
    """
    _check_writable(clip)
    children: dict[int, list[int]] = {i: [] for i in range(-1, len(clip.joints))}
    for i, joint in enumerate(clip.joints):
        children[joint.parent].append(i)
    out: list[str] = ["HIERARCHY"]
    emitted: list[int] = []

    def emit(i: int, depth: int) -> None:
        joint = clip.joints[i]
        emitted.append(i)
        pad = "\t" * depth
        keyword = "ROOT" if joint.parent < 0 else "JOINT"
        out.append(f"{pad}{keyword} {joint.name}")
        out.append(f"{pad}{{")
        out.append(f"{pad}\tOFFSET {' '.join(_fmt(v) for v in joint.offset)}")
        if joint.channels:
            out.append(f"{pad}\tCHANNELS {len(joint.channels)} {' '.join(joint.channels)}")
        for child in children[i]:
            emit(child, depth + 1)
        if joint.end_site is not None:
            out.append(f"{pad}\tEnd Site")
            out.append(f"{pad}\t{{")
            out.append(f"{pad}\t\tOFFSET {' '.join(_fmt(v) for v in joint.end_site)}")
            out.append(f"{pad}\t}}")
        out.append(f"{pad}}}")

    for root in children[-1]:
        emit(root, 0)
    if emitted != list(range(len(clip.joints))):
        raise ValueError("joints must be in depth-first order (each parent before its subtree)")
    out.append("MOTION")
    out.append(f"Frames: {clip.n_frames}")
    out.append(f"Frame Time: {_fmt(clip.frame_time)}")
    out.extend(" ".join(map(repr, row)) for row in clip.values.tolist())
    return "\n".join(out) + "\n"


def write_bvh(clip: BvhClip, path: str | os.PathLike[str]) -> Path:
    """Write ``clip`` to ``path`` (parents of the path must exist) and return the path."""
    target = Path(path)
    target.write_text(format_bvh(clip), encoding="utf-8")
    return target
