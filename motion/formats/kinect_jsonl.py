"""Kinect recordings as JSON lines: one frame per line, optionally after one header line.

A frame is ``{"timestamp": s, "joints": [[x, y, z], ...], "tracking": [0|1|2, ...]}`` with 20
joints (Kinect v1 SDK order, :data:`motion.skeleton.JOINTS`) or 25 joints (Kinect v2 SDK order,
:data:`KINECT_V2_JOINTS`), positions in metres and ``tracking`` optional (default: all tracked).
The optional first line ``{"format": "kinect-jsonl", "version": 1, "skeleton": ..., "fps": ...}``
fixes the skeleton and the frame rate; without it the joint count picks the skeleton and the frame
rate is the inverse of the median timestamp step. An optional ``floor`` ``[a, b, c, d]`` (the
Kinect SDK's floor clip plane, ``a·x + b·y + c·z + d = 0`` in camera space and metres, the normal
pointing up), in the header or in frames, is kept in ``meta["floor"]`` for levelling
(:mod:`motion.levelling`); an all-zero plane (the SDK found no floor) counts as none.

Keys are checked strictly (an unknown key is an error, so a typo never passes silently). Every
malformed input raises :class:`~motion.errors.MotionFormatError` with the file and the line (for
:func:`frames_from_records`, the 1-based record index); sizes are bounded by
:class:`~motion.limits.ReadLimits`. The wire format is documented in ``schemas/README.md``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import TypeGuard

import numpy as np

from motion.clip import FloatArray, PointMotion
from motion.errors import LimitExceededError, MotionFormatError
from motion.formats._text import Source, load_text
from motion.limits import DEFAULT_LIMITS, ReadLimits
from motion.skeleton import JOINTS

FORMAT_NAME = "kinect-jsonl"
FORMAT_VERSION = 1
DEFAULT_FPS = 30.0
"""Nominal Kinect rate, used only when neither a header nor the timestamps give one."""

KINECT_V1_JOINTS: tuple[str, ...] = JOINTS
KINECT_V2_JOINTS: tuple[str, ...] = (
    "SpineBase", "SpineMid", "Neck", "Head",
    "ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft",
    "ShoulderRight", "ElbowRight", "WristRight", "HandRight",
    "HipLeft", "KneeLeft", "AnkleLeft", "FootLeft",
    "HipRight", "KneeRight", "AnkleRight", "FootRight",
    "SpineShoulder", "HandTipLeft", "ThumbLeft", "HandTipRight", "ThumbRight",
)  # fmt: skip
SKELETONS: dict[str, tuple[str, ...]] = {
    "kinect_v1": KINECT_V1_JOINTS,
    "kinect_v2": KINECT_V2_JOINTS,
}
_SKELETON_BY_COUNT = {len(joints): name for name, joints in SKELETONS.items()}

HEADER_KEYS = frozenset({"format", "version", "skeleton", "fps", "floor"})
FRAME_KEYS = frozenset({"timestamp", "joints", "tracking", "floor"})
TRACKING_STATES = (0, 1, 2)
_UNIT_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001}


def _is_number(value: object) -> TypeGuard[float]:
    # bool is a subclass of int, but ``true`` is not a coordinate.
    return type(value) is float or type(value) is int


def _is_finite(value: float) -> bool:
    try:
        return math.isfinite(value)
    except OverflowError:  # a JSON integer too large for a float
        return False


class _FrameBuilder:
    """Validates header and frame records one at a time and accumulates the frames."""

    def __init__(self, file: str, limits: ReadLimits):
        self.file = file
        self.limits = limits
        self.skeleton: str | None = None
        self.fps: float | None = None
        self.timestamps: list[float] = []
        self.joints: list[list[list[float]]] = []
        self.tracking: list[list[int]] = []
        self.floor: list[float] | None = None
        self.frame_floors: list[list[float]] = []
        self.seen_frame = False
        self.seen_header = False

    def error(self, reason: str, line: int) -> MotionFormatError:
        return MotionFormatError(reason, file=self.file, line=line)

    def add(self, record: object, line: int) -> None:
        if not isinstance(record, dict):
            raise self.error(f"expected a JSON object, found {type(record).__name__}", line)
        if "format" in record:
            self._header(record, line)
        else:
            self._frame(record, line)

    def _header(self, record: Mapping[str, object], line: int) -> None:
        if self.seen_header or self.seen_frame:
            raise self.error("a header is only allowed as the first line", line)
        self.seen_header = True
        unknown = sorted(map(str, set(record) - HEADER_KEYS))
        if unknown:
            raise self.error(f"unknown header key(s): {', '.join(map(repr, unknown))}", line)
        if record["format"] != FORMAT_NAME:
            raise self.error(
                f"format must be {FORMAT_NAME!r}, found {record['format']!r:.40}", line
            )
        version = record.get("version")
        if type(version) is not int:
            raise self.error("header needs an integer 'version'", line)
        if version != FORMAT_VERSION:
            raise self.error(f"unsupported version {version}, this reader knows 1", line)
        skeleton = record.get("skeleton")
        if skeleton is not None:
            if not isinstance(skeleton, str) or skeleton not in SKELETONS:
                raise self.error(
                    f"skeleton must be one of {', '.join(map(repr, SKELETONS))}, "
                    f"found {skeleton!r:.40}",
                    line,
                )
            self.skeleton = str(skeleton)
        fps = record.get("fps")
        if fps is not None:
            if not _is_number(fps) or not _is_finite(fps) or fps <= 0:
                raise self.error(f"fps must be a positive number, found {fps!r:.40}", line)
            self.fps = float(fps)
        floor = parse_floor(record.get("floor"), self.error, line)
        if floor is not None:
            self.floor = floor

    def _frame(self, record: Mapping[str, object], line: int) -> None:
        unknown = sorted(map(str, set(record) - FRAME_KEYS))
        if unknown:
            raise self.error(f"unknown frame key(s): {', '.join(map(repr, unknown))}", line)
        if len(self.joints) >= self.limits.max_frames:
            raise LimitExceededError(
                f"more than {self.limits.max_frames} frames", file=self.file, line=line
            )
        self.seen_frame = True
        timestamp = self._timestamp(record.get("timestamp"), line)
        joints = self._joints(record.get("joints"), line)
        tracking = self._tracking(record.get("tracking"), len(joints), line)
        floor = parse_floor(record.get("floor"), self.error, line)
        if floor is not None:
            self.frame_floors.append(floor)
        self.timestamps.append(timestamp)
        self.joints.append(joints)
        self.tracking.append(tracking)

    def _timestamp(self, value: object, line: int) -> float:
        if value is None:
            raise self.error("frame has no 'timestamp'", line)
        if not _is_number(value) or not _is_finite(value):
            raise self.error(f"timestamp must be a finite number, found {value!r:.40}", line)
        timestamp = float(value)
        if self.timestamps and timestamp < self.timestamps[-1]:
            raise self.error(
                f"timestamp {timestamp!r} is earlier than the previous {self.timestamps[-1]!r}",
                line,
            )
        return timestamp

    def _expected_joints(self) -> int | None:
        if self.joints:
            return len(self.joints[0])
        if self.skeleton is not None:
            return len(SKELETONS[self.skeleton])
        return None

    def _joints(self, value: object, line: int) -> list[list[float]]:
        if value is None:
            raise self.error("frame has no 'joints'", line)
        if not isinstance(value, list):
            raise self.error("'joints' must be a list of [x, y, z] points", line)
        expected = self._expected_joints()
        if expected is None and len(value) not in _SKELETON_BY_COUNT:
            raise self.error(f"frame has {len(value)} joints, expected 20 or 25", line)
        if expected is not None and len(value) != expected:
            source = "the header's skeleton has" if not self.joints else "earlier frames have"
            raise self.error(f"frame has {len(value)} joints, {source} {expected}", line)
        for j, point in enumerate(value):
            if not isinstance(point, list) or len(point) != 3:
                raise self.error(f"joint {j} must be a list [x, y, z] of 3 numbers", line)
            for v in point:
                if not _is_number(v):
                    raise self.error(f"joint {j} has a non-numeric coordinate {v!r:.40}", line)
                if not _is_finite(v):
                    raise self.error(f"joint {j} has a NaN or infinite coordinate", line)
        return value

    def _tracking(self, value: object, n_joints: int, line: int) -> list[int]:
        if value is None:
            return [2] * n_joints
        if not isinstance(value, list) or len(value) != n_joints:
            raise self.error(f"'tracking' must be a list of {n_joints} states (0, 1 or 2)", line)
        for j, state in enumerate(value):
            if type(state) is not int or state not in TRACKING_STATES:
                raise self.error(
                    f"tracking state of joint {j} must be 0, 1 or 2, found {state!r:.40}", line
                )
        return value

    def build(self, last_line: int) -> PointMotion:
        if not self.joints:
            raise self.error("no frames", last_line)
        skeleton = self.skeleton or _SKELETON_BY_COUNT[len(self.joints[0])]
        timestamps = np.array(self.timestamps, dtype=np.float64)
        fps = self.fps if self.fps is not None else estimate_fps(timestamps)
        meta: dict[str, object] = {"timestamps": timestamps}
        floor = self.floor if self.floor is not None else combine_floors(self.frame_floors)
        if floor is not None:
            meta["floor"] = np.array(floor, dtype=np.float64)
        return PointMotion(
            names=list(SKELETONS[skeleton]),
            positions=np.array(self.joints, dtype=np.float64),
            fps=fps,
            tracking=np.array(self.tracking, dtype=np.int8),
            skeleton=skeleton,
            units="m",
            meta=meta,
        )


def parse_floor(
    value: object, error: Callable[[str, int], MotionFormatError], line: int
) -> list[float] | None:
    """Check a ``floor`` value: None, or ``[a, b, c, d]`` of finite numbers.

    Returns None for an absent value and for an all-zero normal (the SDK's "no floor found").

    Raises
    ------
    MotionFormatError
        (from ``error``) Anything else.
    """
    if value is None:
        return None
    if (
        not isinstance(value, list)
        or len(value) != 4
        or not all(_is_number(v) and _is_finite(v) for v in value)
    ):
        raise error("'floor' must be [a, b, c, d]: 4 finite numbers (the floor clip plane)", line)
    plane = [float(v) for v in value]
    if math.hypot(*plane[:3]) < 1e-9:
        return None
    return plane


def combine_floors(floors: list[list[float]]) -> list[float] | None:
    """One plane from per-frame planes: the mean unit normal and the median offset."""
    if not floors:
        return None
    planes = np.asarray(floors, dtype=np.float64)
    normals = planes[:, :3] / np.linalg.norm(planes[:, :3], axis=1, keepdims=True)
    offsets = planes[:, 3] / np.linalg.norm(planes[:, :3], axis=1)
    mean = normals.mean(axis=0)
    length = float(np.linalg.norm(mean))
    if length < 1e-9:
        return None
    return [*(float(v) for v in mean / length), float(np.median(offsets))]


def estimate_fps(timestamps: FloatArray, default: float = DEFAULT_FPS) -> float:
    """Frame rate as the inverse of the median step between timestamps.

    The median ignores dropped frames; repeated timestamps are left out so a stream that
    duplicates frames still gets its real rate. With fewer than two distinct timestamps the
    ``default`` is returned.

    Parameters
    ----------
    timestamps : ndarray of shape (n_frames,)
        Non-decreasing, in seconds.
    default : float
    """
    steps = np.diff(timestamps)
    steps = steps[steps > 0]
    if steps.size == 0:
        return default
    return float(1.0 / np.median(steps))


def _reject_constant(token: str) -> float:
    # json.loads accepts NaN, Infinity and -Infinity, which are not JSON.
    raise ValueError(f"{token} is not a valid JSON number")


def _parse_line(text: str, line: int, file: str, limits: ReadLimits) -> object:
    if len(text) > limits.max_line_chars:
        raise LimitExceededError(
            f"line longer than {limits.max_line_chars} characters", file=file, line=line
        )
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except RecursionError:
        raise MotionFormatError("JSON nested too deeply", file=file, line=line) from None
    except ValueError as exc:
        # JSONDecodeError is a ValueError too; its message carries the column.
        raise MotionFormatError(f"invalid JSON: {exc}", file=file, line=line) from None


def read_kinect_jsonl(
    source: Source, *, name: str | None = None, limits: ReadLimits = DEFAULT_LIMITS
) -> PointMotion:
    """Read a Kinect JSON-lines recording (a path, or the raw bytes of an upload).

    Parameters
    ----------
    source : path or bytes
    name : str, optional
        Name used in error messages (defaults to the path, or ``<upload>`` for bytes).
    limits : ReadLimits

    Returns
    -------
    PointMotion
        ``names`` of the skeleton, ``positions`` of shape (n_frames, 20 or 25, 3) in metres,
        ``tracking`` of shape (n_frames, 20 or 25), ``skeleton`` ``"kinect_v1"`` or
        ``"kinect_v2"``, ``units="m"`` and ``meta["timestamps"]`` of shape (n_frames,).

    Raises
    ------
    MotionFormatError
        Anything malformed, with file and line; :class:`LimitExceededError` for sizes.
    """
    text, file = load_text(source, name=name, limits=limits)
    builder = _FrameBuilder(file, limits)
    lines = text.split("\n")
    for lineno, raw in enumerate(lines, start=1):
        if raw.strip():
            builder.add(_parse_line(raw, lineno, file, limits), lineno)
    return builder.build(last_line=len(lines))


def frames_from_records(
    records: Iterable[object], *, name: str, limits: ReadLimits = DEFAULT_LIMITS
) -> PointMotion:
    """Validate already-parsed records (e.g. a websocket or JSON body) like file lines.

    Parameters
    ----------
    records : iterable of dict
        Frame records, optionally preceded by one header record.
    name : str
        Name used in error messages; the "line" of an error is the 1-based record index.
    limits : ReadLimits

    Returns
    -------
    PointMotion
        As :func:`read_kinect_jsonl`.
    """
    builder = _FrameBuilder(name, limits)
    count = 0
    for count, record in enumerate(records, start=1):
        builder.add(record, count)
    return builder.build(last_line=max(count, 1))


def _skeleton_of(motion: PointMotion) -> str:
    names = tuple(motion.names)
    if motion.skeleton in SKELETONS and SKELETONS[motion.skeleton] == names:
        return motion.skeleton
    for skeleton, joints in SKELETONS.items():
        if joints == names:
            return skeleton
    raise ValueError("only motions with the Kinect v1 (20) or v2 (25) joint names can be written")


def _timestamps_of(motion: PointMotion) -> list[float]:
    stamps = motion.meta.get("timestamps")
    if stamps is not None:
        values = np.asarray(stamps, dtype=np.float64)
        if values.shape == (motion.n_frames,):
            return [float(t) for t in values]
    return [i / motion.fps for i in range(motion.n_frames)]


def format_kinect_jsonl(motion: PointMotion) -> str:
    """Render a motion as Kinect JSON lines: a header line, then one line per frame.

    Positions in ``cm`` or ``mm`` are converted to metres (``units=None`` is taken as metres).
    Timestamps come from ``meta["timestamps"]`` when it has one per frame, else ``i / fps``.
    Floats are written with ``repr`` so ``read_kinect_jsonl(format_kinect_jsonl(m))``
    reproduces a metre motion exactly.

    Parameters
    ----------
    motion : PointMotion
        ``names`` equal to the Kinect v1 or v2 joint names, ``positions`` of shape
        (n_frames, 20 or 25, 3), all finite.

    Raises
    ------
    ValueError
        Other joint names, unknown units, non-finite positions, a bad fps or tracking.
    """
    skeleton = _skeleton_of(motion)
    scale = _UNIT_SCALE.get(motion.units or "m")
    if scale is None:
        raise ValueError(f"cannot convert units {motion.units!r} to metres")
    positions = np.asarray(motion.positions, dtype=np.float64)
    if not np.all(np.isfinite(positions)):
        raise ValueError("positions must be finite (JSON has no NaN)")
    if scale != 1.0:
        positions = positions * scale
    if not (math.isfinite(motion.fps) and motion.fps > 0):
        raise ValueError(f"fps must be positive, found {motion.fps!r}")
    tracking = (
        np.full(positions.shape[:2], 2, dtype=np.int8)
        if motion.tracking is None
        else np.asarray(motion.tracking)
    )
    if tracking.shape != positions.shape[:2] or not np.isin(tracking, TRACKING_STATES).all():
        raise ValueError("tracking must have shape (n_frames, n_joints) with states 0, 1 or 2")
    header = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "skeleton": skeleton,
        "fps": float(motion.fps),
    }
    floor = motion.meta.get("floor")
    if floor is not None:
        plane = np.asarray(floor, dtype=np.float64).reshape(-1)
        if plane.shape != (4,) or not np.all(np.isfinite(plane)):
            raise ValueError("meta['floor'] must be 4 finite numbers [a, b, c, d]")
        if scale != 1.0:
            plane = np.append(plane[:3], plane[3] * scale)
        header["floor"] = [float(v) for v in plane]
    out = [json.dumps(header, allow_nan=False)]
    for t, joints, states in zip(
        _timestamps_of(motion), positions.tolist(), tracking.tolist(), strict=True
    ):
        frame = {"timestamp": t, "joints": joints, "tracking": states}
        out.append(json.dumps(frame, allow_nan=False, separators=(",", ":")))
    return "\n".join(out) + "\n"


def write_kinect_jsonl(motion: PointMotion, path: str | os.PathLike[str]) -> Path:
    """Write ``motion`` to ``path`` (parents of the path must exist) and return the path."""
    target = Path(path)
    target.write_text(format_kinect_jsonl(motion), encoding="utf-8")
    return target


def validate_frame(
    record: object,
    *,
    index: int,
    name: str,
    skeleton: str | None = None,
    previous_timestamp: float | None = None,
    limits: ReadLimits = DEFAULT_LIMITS,
) -> tuple[float, list[list[float]], list[int]]:
    """Check one frame record of a stream, without keeping it.

    Parameters
    ----------
    record : object
        A parsed frame record (a header record is refused).
    index : int
        1-based position of the record in its stream, reported as the "line" of an error.
    name : str
        The stream's name in error messages.
    skeleton : {"kinect_v1", "kinect_v2"}, optional
        When known, fixes the joint count.
    previous_timestamp : float, optional
        The previous frame's timestamp; timestamps must not decrease.

    Returns
    -------
    timestamp, joints, tracking
        ``joints`` is a list of 20 or 25 ``[x, y, z]`` (metres) and ``tracking`` their states.
    """
    builder = _FrameBuilder(name, limits)
    builder.skeleton = skeleton
    if previous_timestamp is not None:
        builder.timestamps.append(previous_timestamp)
    if isinstance(record, dict) and "format" in record:
        raise MotionFormatError("a header is not a frame", file=name, line=index)
    builder.add(record, index)
    return builder.timestamps[-1], builder.joints[-1], builder.tracking[-1]
