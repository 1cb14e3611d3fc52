"""Kinect JSON-lines reader and writer."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from motion.clip import PointMotion
from motion.errors import LimitExceededError, MotionFormatError
from motion.formats.kinect_jsonl import (
    KINECT_V2_JOINTS,
    format_kinect_jsonl,
    frames_from_records,
    read_kinect_jsonl,
    write_kinect_jsonl,
)
from motion.limits import ReadLimits
from motion.skeleton import JOINTS


def _frame(t: float, n_joints: int = 20, **extra: Any) -> dict[str, Any]:
    joints = [[0.1 * j, 1.0 + 0.01 * j, 2.5 - t] for j in range(n_joints)]
    return {"timestamp": t, "joints": joints, **extra}


def _lines(*records: object) -> bytes:
    return ("\n".join(json.dumps(r) for r in records) + "\n").encode()


def _error(data: bytes, limits: ReadLimits | None = None) -> MotionFormatError:
    with pytest.raises(MotionFormatError) as info:
        read_kinect_jsonl(data, name="rec.jsonl", **({"limits": limits} if limits else {}))
    assert info.value.file == "rec.jsonl"
    return info.value


def test_reads_v1_frames_without_header(tmp_path: Path) -> None:
    path = tmp_path / "rec.jsonl"
    path.write_bytes(_lines(*(_frame(i / 30) for i in range(4))))
    motion = read_kinect_jsonl(path)
    assert motion.names == list(JOINTS)
    assert motion.skeleton == "kinect_v1"
    assert motion.units == "m"
    assert motion.positions.shape == (4, 20, 3)
    assert motion.positions.dtype == np.float64
    assert motion.tracking is not None
    assert motion.tracking.dtype == np.int8
    assert (motion.tracking == 2).all()
    assert motion.fps == pytest.approx(30.0)
    assert np.allclose(np.asarray(motion.meta["timestamps"]), np.arange(4) / 30)
    assert motion.positions[2, 5].tolist() == pytest.approx([0.5, 1.05, 2.5 - 2 / 30])


def test_reads_v2_frames_with_tracking() -> None:
    tracking = [2] * 20 + [1, 0, 0, 1, 2]
    motion = read_kinect_jsonl(_lines(_frame(0.0, 25, tracking=tracking), _frame(0.5, 25)))
    assert motion.skeleton == "kinect_v2"
    assert motion.names == list(KINECT_V2_JOINTS)
    assert len(KINECT_V2_JOINTS) == 25
    assert motion.positions.shape == (2, 25, 3)
    assert motion.tracking is not None
    assert motion.tracking[0].tolist() == tracking
    assert motion.fps == pytest.approx(2.0)


def test_header_sets_fps_and_skeleton() -> None:
    header = {"format": "kinect-jsonl", "version": 1, "skeleton": "kinect_v1", "fps": 15}
    motion = read_kinect_jsonl(_lines(header, _frame(0.0), _frame(0.01)))
    assert motion.fps == 15.0
    assert motion.skeleton == "kinect_v1"


def test_fps_from_median_step_ignores_drops_and_duplicates() -> None:
    stamps = [0.0, 1 / 30, 2 / 30, 2 / 30, 5 / 30, 6 / 30]
    motion = read_kinect_jsonl(_lines(*(_frame(t) for t in stamps)))
    assert motion.fps == pytest.approx(30.0)


def test_single_frame_defaults_to_30_fps() -> None:
    assert read_kinect_jsonl(_lines(_frame(3.0))).fps == 30.0


def test_blank_lines_and_crlf_are_fine() -> None:
    data = b"\r\n" + _lines(_frame(0.0)).replace(b"\n", b"\r\n") + b"\n  \n" + _lines(_frame(0.1))
    assert read_kinect_jsonl(data).n_frames == 2


@pytest.mark.parametrize(
    ("line", "needle"),
    [
        ("{not json", "invalid JSON"),
        ("[1, 2, 3]", "JSON object"),
        ('{"timestamp": 0, "joints": []}', "0 joints"),
        ('{"joints": [[0, 0, 0]]}', "no 'timestamp'"),
        ('{"timestamp": 0}', "no 'joints'"),
        ('{"timestamp": "0", "joints": []}', "timestamp"),
        ('{"timestamp": true, "joints": []}', "timestamp"),
        ('{"timestamp": NaN, "joints": []}', "NaN"),
        ('{"timestamp": 1e999, "joints": []}', "finite"),
        ('{"timestamp": -Infinity, "joints": []}', "Infinity"),
        ('{"timestamp": 0, "joints": [[0, 0, 0]], "extra": 1}', "unknown frame key"),
    ],
)
def test_malformed_line_is_located(line: str, needle: str) -> None:
    data = _lines(_frame(0.0)) + line.encode() + b"\n"
    err = _error(data)
    assert err.line == 2
    assert needle in err.reason


def _with_joint(value: object, joint: int = 3) -> dict[str, Any]:
    frame = _frame(0.1)
    frame["joints"][joint] = value
    return frame


@pytest.mark.parametrize(
    ("frame", "needle"),
    [
        (_with_joint([0, 0]), "joint 3"),
        (_with_joint([0, 0, "1"]), "non-numeric"),
        (_with_joint([0, False, 1]), "non-numeric"),
        (_with_joint([0, None, 1]), "non-numeric"),
        (_with_joint([0, [1], 1]), "non-numeric"),
        (_with_joint(5), "joint 3"),
        (_with_joint([0, 10**400, 1]), "NaN or infinite"),
        (_frame(0.1, tracking=[2] * 19), "tracking"),
        (_frame(0.1, tracking=[2] * 19 + [3]), "0, 1 or 2"),
        (_frame(0.1, tracking=[2] * 19 + [-1]), "0, 1 or 2"),
        (_frame(0.1, tracking=[2] * 19 + [True]), "0, 1 or 2"),
        (_frame(0.1, tracking=[2] * 19 + [2.0]), "0, 1 or 2"),
        (_frame(0.1, tracking="22"), "tracking"),
        (_frame(0.1, 25), "earlier frames have 20"),
        (_frame(0.1, 21), "21 joints"),
        (_frame(-1.0), "earlier than the previous"),
        ({"timestamp": 0.1, "joints": {"a": 1}}, "list"),
    ],
)
def test_malformed_frame_is_located(frame: dict[str, Any], needle: str) -> None:
    err = _error(b"\n" + _lines(_frame(0.0), frame))
    assert err.line == 3
    assert needle in err.reason


def test_nan_inside_joints_is_rejected() -> None:
    line = json.dumps(_frame(0.0)).replace("0.2,", "NaN,", 1)
    assert "NaN" in line
    assert "NaN" in _error(line.encode()).reason


def test_first_frame_with_21_joints_is_rejected() -> None:
    err = _error(_lines(_frame(0.0, 21)))
    assert err.line == 1
    assert "expected 20 or 25" in err.reason


@pytest.mark.parametrize(
    ("header", "needle"),
    [
        ({"format": "kinect-json", "version": 1}, "format must be"),
        ({"format": "kinect-jsonl"}, "version"),
        ({"format": "kinect-jsonl", "version": 2}, "unsupported version"),
        ({"format": "kinect-jsonl", "version": True}, "version"),
        ({"format": "kinect-jsonl", "version": 1.0}, "version"),
        ({"format": "kinect-jsonl", "version": 1, "skeleton": "kinect_v3"}, "skeleton"),
        ({"format": "kinect-jsonl", "version": 1, "skeleton": ["kinect_v1"]}, "skeleton"),
        ({"format": ["kinect-jsonl"], "version": 1}, "format must be"),
        ({"format": "kinect-jsonl", "version": 1, "fps": 0}, "fps"),
        ({"format": "kinect-jsonl", "version": 1, "fps": "30"}, "fps"),
        ({"format": "kinect-jsonl", "version": 1, "device": "x"}, "unknown header key"),
    ],
)
def test_malformed_header(header: dict[str, Any], needle: str) -> None:
    err = _error(_lines(header, _frame(0.0)))
    assert err.line == 1
    assert needle in err.reason


def test_header_skeleton_must_match_joint_count() -> None:
    header = {"format": "kinect-jsonl", "version": 1, "skeleton": "kinect_v2"}
    err = _error(_lines(header, _frame(0.0)))
    assert err.line == 2
    assert "header's skeleton has 25" in err.reason


def test_header_after_frames_is_rejected() -> None:
    err = _error(_lines(_frame(0.0), {"format": "kinect-jsonl", "version": 1}))
    assert err.line == 2
    assert "first line" in err.reason


@pytest.mark.parametrize("data", [b"", b"\n\n", _lines({"format": "kinect-jsonl", "version": 1})])
def test_no_frames(data: bytes) -> None:
    assert "no frames" in _error(data).reason


def test_too_many_frames() -> None:
    err = _error(_lines(*(_frame(i) for i in range(4))), ReadLimits(max_frames=3))
    assert isinstance(err, LimitExceededError)
    assert err.line == 4


def test_line_too_long() -> None:
    err = _error(_lines(_frame(0.0), _frame(1.0)), ReadLimits(max_line_chars=100))
    assert isinstance(err, LimitExceededError)
    assert err.line == 1


def test_file_too_large() -> None:
    err = _error(_lines(_frame(0.0)), ReadLimits(max_bytes=10))
    assert isinstance(err, LimitExceededError)


def test_deep_nesting_is_rejected() -> None:
    depth = 100_000
    line = '{"timestamp": 0, "joints": ' + "[" * depth + "]" * depth + "}"
    err = _error(line.encode())
    assert err.line == 1
    assert "nested too deeply" in err.reason


def test_moderate_nesting_is_rejected_by_structure() -> None:
    frame = _frame(0.0)
    frame["joints"][0] = [[[[0.0]]], 0.0, 0.0]
    assert "non-numeric" in _error(_lines(frame)).reason


def test_missing_file_is_a_format_error(tmp_path: Path) -> None:
    with pytest.raises(MotionFormatError, match="cannot read"):
        read_kinect_jsonl(tmp_path / "absent.jsonl")


def _motion(n_joints: int = 20, n_frames: int = 5, seed: int = 0) -> PointMotion:
    rng = np.random.default_rng(seed)
    names = list(JOINTS) if n_joints == 20 else list(KINECT_V2_JOINTS)
    return PointMotion(
        names=names,
        positions=rng.normal(size=(n_frames, n_joints, 3)),
        fps=30.0,
        tracking=rng.integers(0, 3, size=(n_frames, n_joints)).astype(np.int8),
        skeleton="kinect_v1" if n_joints == 20 else "kinect_v2",
        units="m",
        meta={"timestamps": np.cumsum(rng.uniform(0.01, 0.05, size=n_frames))},
    )


@pytest.mark.parametrize("n_joints", [20, 25])
def test_round_trip_is_exact(tmp_path: Path, n_joints: int) -> None:
    original = _motion(n_joints)
    path = write_kinect_jsonl(original, tmp_path / "out.jsonl")
    back = read_kinect_jsonl(path)
    assert back.names == original.names
    assert back.skeleton == original.skeleton
    assert back.fps == original.fps
    assert np.array_equal(back.positions, original.positions)
    assert back.tracking is not None
    assert original.tracking is not None
    assert np.array_equal(back.tracking, original.tracking)
    assert np.array_equal(
        np.asarray(back.meta["timestamps"]), np.asarray(original.meta["timestamps"])
    )


def test_writer_header_and_defaults() -> None:
    motion = _motion()
    motion.tracking = None
    motion.meta = {}
    text = format_kinect_jsonl(motion)
    lines = text.splitlines()
    assert json.loads(lines[0]) == {
        "format": "kinect-jsonl",
        "version": 1,
        "skeleton": "kinect_v1",
        "fps": 30.0,
    }
    assert len(lines) == 6
    second = json.loads(lines[2])
    assert second["timestamp"] == pytest.approx(1 / 30)
    assert second["tracking"] == [2] * 20


def test_writer_converts_centimetres() -> None:
    motion = _motion()
    motion.units = "cm"
    back = read_kinect_jsonl(format_kinect_jsonl(motion).encode())
    assert np.allclose(back.positions, motion.positions / 100)


@pytest.mark.parametrize(
    "change",
    [
        {"names": [f"J{i}" for i in range(20)]},
        {"units": "furlong"},
        {"fps": 0.0},
        {"tracking": np.full((5, 20), 3, dtype=np.int8)},
    ],
)
def test_writer_refuses(change: dict[str, Any]) -> None:
    motion = _motion()
    for key, value in change.items():
        setattr(motion, key, value)
    with pytest.raises(ValueError):
        format_kinect_jsonl(motion)


def test_writer_refuses_nan() -> None:
    motion = _motion()
    motion.positions[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        format_kinect_jsonl(motion)


def test_frames_from_records_validates_like_lines() -> None:
    header = {"format": "kinect-jsonl", "version": 1, "fps": 30}
    motion = frames_from_records([header, _frame(0.0), _frame(0.1)], name="ws")
    assert motion.n_frames == 2
    assert motion.fps == 30.0
    with pytest.raises(MotionFormatError) as info:
        frames_from_records([_frame(0.0), _frame(0.1, tracking=[5] * 20)], name="ws")
    assert (info.value.file, info.value.line) == ("ws", 2)


def test_frames_from_records_rejects_python_nan() -> None:
    frame = _frame(0.0)
    frame["joints"][0][1] = float("nan")
    with pytest.raises(MotionFormatError, match="NaN"):
        frames_from_records([frame], name="ws")


def test_frames_from_records_empty() -> None:
    with pytest.raises(MotionFormatError, match="no frames"):
        frames_from_records([], name="ws")
