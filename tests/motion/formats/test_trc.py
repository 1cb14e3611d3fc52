"""TRC reader and writer: standard layout, the thesis's reduced layout, errors and round trips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motion.clip import PointMotion
from motion.errors import LimitExceededError, MotionFormatError
from motion.formats.trc import format_trc, read_trc, write_trc
from motion.limits import ReadLimits

# The first rows of the example in the thesis's Appendix A (space separated, no header).
APPENDIX_A = """\
Frame# Time Head Top LHead RHead
X1 Y1 Z1 X2 Y2 Z2 X3 Y3 Z3

1 0 42.61 1722.16 2063.19 -36.59 1645.28 2154.8 116 1656.21 2159.52
2 0.017 42.59 1722.11 2063.39 -36.61 1645.33 2155.02 115.85 1656.18 2159.8
3 0.033 42.56 1722.08 2063.51 -36.68 1645.4 2154.95 115.59 1656.01 2160.04
4 0.05 42.45 1722.05 2063.64 -37.03 1645.35 2155.05 115.31 1655.95 2160.29
5 0.067 42.29 1722.04 2063.73 -37.25 1645.4 2154.87 114.97 1655.93 2160.52
6 0.083 42.08 1722.03 2063.76 -37.88 1645.23 2154.74 114.29 1656.06 2160.83
7 0.1 41.79 1722.02 2063.81 -38.28 1645.3 2154.77 113.89 1656.09 2160.99
"""

HEADER = (
    "PathFileType\t4\t(X/Y/Z)\twalk.trc\n"
    "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
    "\tOrigNumFrames\n"
    "{rate}\t{rate}\t{frames}\t{markers}\tmm\t{rate}\t1\t{frames}\n"
)


def _standard(rows: list[str], markers: tuple[str, ...] = ("Head Top", "LHead", "RHead"),
              frames: int | None = None, rate: str = "120.00") -> str:  # fmt: skip
    n = len(markers)
    names = "Frame#\tTime\t" + "\t\t\t".join(markers) + "\t\t\n"
    coords = "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, n + 1)) + "\n"
    header = HEADER.format(rate=rate, frames=len(rows) if frames is None else frames, markers=n)
    return header + names + coords + "\n" + "".join(r + "\n" for r in rows)


def _row(frame: int, values: list[str]) -> str:
    return "\t".join([str(frame), f"{(frame - 1) / 120:.5f}", *values])


def _full_row(frame: int) -> str:
    return _row(frame, [f"{frame * 10 + k}.5" for k in range(9)])


def _error(text: str, limits: ReadLimits | None = None) -> MotionFormatError:
    with pytest.raises(MotionFormatError) as info:
        read_trc(text.encode(), name="walk.trc", **({"limits": limits} if limits else {}))
    assert info.value.file == "walk.trc"
    return info.value


def test_reads_the_standard_layout(tmp_path: Path) -> None:
    path = tmp_path / "walk.trc"
    path.write_text(_standard([_full_row(1), _full_row(2), _full_row(3)]))
    motion = read_trc(path)
    assert motion.names == ["Head Top", "LHead", "RHead"]
    assert motion.fps == 120.0
    assert motion.units == "mm"
    assert motion.skeleton is None
    assert motion.positions.shape == (3, 3, 3)
    assert motion.positions[1, 2].tolist() == [26.5, 27.5, 28.5]
    assert motion.tracking is not None
    assert (motion.tracking == 2).all()
    assert motion.meta["names_guessed"] is False
    assert motion.meta["layout"] == "standard"
    assert np.asarray(motion.meta["frame_numbers"]).tolist() == [1, 2, 3]
    assert np.allclose(np.asarray(motion.meta["timestamps"]), [0, 1 / 120, 2 / 120], atol=1e-5)
    header = motion.meta["header"]
    assert isinstance(header, dict)
    assert header["NumMarkers"] == "3"


def test_reads_the_reduced_layout_of_appendix_a() -> None:
    motion = read_trc(APPENDIX_A.encode())
    # "Head Top" has a space and the row has no tabs: the names cannot be split reliably.
    assert motion.names == ["M1", "M2", "M3"]
    assert motion.meta["names_guessed"] is True
    assert motion.meta["layout"] == "reduced"
    assert motion.units is None
    assert motion.fps == 60.0  # times printed to the millisecond: 6 / 0.1 snapped
    assert motion.positions.shape == (7, 3, 3)
    assert motion.positions[0].tolist() == [
        [42.61, 1722.16, 2063.19],
        [-36.59, 1645.28, 2154.8],
        [116.0, 1656.21, 2159.52],
    ]


def test_reduced_layout_names_split_by_whitespace_when_they_fit() -> None:
    text = APPENDIX_A.replace("Head Top", "HeadTop")
    assert read_trc(text.encode()).names == ["HeadTop", "LHead", "RHead"]


def test_reduced_layout_fps_is_not_snapped_when_far_from_an_integer() -> None:
    rows = "".join(f"{i + 1} {i * 0.03:.2f} 1 2 3\n" for i in range(5))
    text = "Frame# Time A\nX1 Y1 Z1\n" + rows
    assert read_trc(text.encode()).fps == pytest.approx(1 / 0.03)
    slow = "Frame# Time A\nX1 Y1 Z1\n1 0 1 2 3\n2 0.0417 1 2 3\n3 0.0834 1 2 3\n"
    assert read_trc(slow.encode()).fps == 24.0


def test_missing_markers_become_nan_with_tracking_0() -> None:
    rows = [
        _row(1, ["1", "2", "3", "", "", "", "7", "8", "9"]),
        _row(2, ["1", "2", "3", "4", "5", "6", "NaN", "NaN", "NaN"]),
        _row(3, ["1", "2", "3"]),  # trailing markers left out
        _row(4, ["", "", "", "4", "5", "6", "7", "8", "9", "", ""]),  # trailing tabs
    ]
    motion = read_trc(_standard(rows).encode())
    assert motion.tracking is not None
    assert motion.tracking.tolist() == [[2, 0, 2], [2, 2, 0], [2, 0, 0], [0, 2, 2]]
    assert np.isnan(motion.positions[motion.tracking == 0]).all()
    assert np.isfinite(motion.positions[motion.tracking == 2]).all()


def test_partly_missing_marker_is_missing_whole() -> None:
    motion = read_trc(_standard([_row(1, ["1", "", "3", "4", "5", "6", "7", "8", "9"])]).encode())
    assert motion.tracking is not None
    assert motion.tracking.tolist() == [[0, 2, 2]]
    assert np.isnan(motion.positions[0, 0]).all()


def test_crlf_and_no_blank_line_before_data() -> None:
    text = _standard([_full_row(1), _full_row(2)]).replace("\n\n", "\n").replace("\n", "\r\n")
    assert read_trc(text.encode()).n_frames == 2


def test_standard_layout_with_spaces_and_mismatching_names() -> None:
    text = _standard([_full_row(1)]).replace("\t", " ")
    motion = read_trc(text.encode())
    assert motion.names == ["M1", "M2", "M3"]
    assert motion.meta["names_guessed"] is True
    assert motion.positions.shape == (1, 3, 3)


def test_num_frames_mismatch_is_reported() -> None:
    err = _error(_standard([_full_row(1), _full_row(2)], frames=3))
    assert "NumFrames is 3 but 2 data rows" in err.reason
    assert err.line == 8
    err = _error(_standard([_full_row(1), _full_row(2)], frames=1))
    assert "more data rows than the 1" in err.reason
    assert err.line == 8


def test_num_markers_mismatch_is_reported() -> None:
    text = _standard([_full_row(1)]).replace("\t3\tmm", "\t4\tmm")
    err = _error(text)
    assert "NumMarkers is 4" in err.reason
    assert err.line == 5


def test_num_frames_is_checked_against_the_limit_before_rows() -> None:
    err = _error(_standard([_full_row(1)], frames=10**9))
    assert isinstance(err, LimitExceededError)
    assert err.line == 3


def test_too_many_markers() -> None:
    err = _error(_standard([_full_row(1)]), ReadLimits(max_markers=2))
    assert isinstance(err, LimitExceededError)
    assert err.line == 3


def test_too_many_rows_in_the_reduced_layout() -> None:
    err = _error(APPENDIX_A, ReadLimits(max_frames=5))
    assert isinstance(err, LimitExceededError)
    assert err.line == 9


def test_line_too_long() -> None:
    err = _error(_standard([_full_row(1)]), ReadLimits(max_line_chars=60))
    assert isinstance(err, LimitExceededError)
    assert err.line == 2


@pytest.mark.parametrize(
    ("row", "needle"),
    [
        (_row(2, ["1", "2", "x", "4", "5", "6", "7", "8", "9"]), "not a number: 'x'"),
        (_row(2, ["1"] * 10), "12 values, expected 11"),
        (_row(2, ["1", "2", "inf", "4", "5", "6", "7", "8", "9"]), "infinite"),
        ("\t0.1\t" + "\t".join(["1"] * 9), "must not be empty"),
        ("2\tnan\t" + "\t".join(["1"] * 9), "Time"),
        ("2.5\t0.1\t" + "\t".join(["1"] * 9), "whole number"),
    ],
)
def test_bad_data_row_is_located(row: str, needle: str) -> None:
    err = _error(_standard([_full_row(1), row, _full_row(3)]))
    assert err.line == 8
    assert needle in err.reason


def test_short_space_separated_row_is_an_error() -> None:
    text = APPENDIX_A.replace("2 0.017 42.59 1722.11 2063.39", "2 0.017 42.59")
    err = _error(text)
    assert err.line == 5
    assert "expected 11" in err.reason


@pytest.mark.parametrize(
    ("old", "new", "line", "needle"),
    [
        ("DataRate\t", "Rate\t", 2, "header keys"),
        ("120.00\t120.00", "fast\t120.00", 3, "DataRate"),
        ("120.00\t120.00", "-5\t120.00", 3, "DataRate"),
        ("120.00\t120.00\t1\t3", "120.00\t120.00\tx\t3", 3, "NumFrames"),
        ("Frame#\tTime", "Frame\tTime", 4, "Frame#"),
        ("\t\tX1\tY1", "\t\tA1\tY1", 5, "X1 Y1 Z1"),
        ("\tZ3", "", 5, "multiple of 3"),
    ],
)
def test_bad_header_is_located(old: str, new: str, line: int, needle: str) -> None:
    text = _standard([_full_row(1)])
    assert old in text
    err = _error(text.replace(old, new, 1))
    assert err.line == line
    assert needle in err.reason


def test_truncated_header() -> None:
    err = _error("PathFileType\t4\t(X/Y/Z)\twalk.trc\nDataRate\tNumFrames\tNumMarkers\n")
    assert "unexpected end of file" in err.reason


def test_reduced_layout_needs_two_rows_for_the_rate() -> None:
    text = "Frame# Time A\nX1 Y1 Z1\n1 0 1 2 3\n"
    assert "frame rate" in _error(text).reason
    assert "does not increase" in _error(text + "2 0 1 2 3\n").reason
    assert "no data rows" in _error("Frame# Time A\nX1 Y1 Z1\n\n").reason


def _motion(n_frames: int = 4, n_markers: int = 3, seed: int = 1) -> PointMotion:
    rng = np.random.default_rng(seed)
    positions = rng.normal(scale=500, size=(n_frames, n_markers, 3))
    positions[1, 2] = np.nan
    return PointMotion(
        names=[f"Marker {i}" for i in range(n_markers)],
        positions=positions,
        fps=59.94,
        units="mm",
        meta={"timestamps": np.arange(n_frames) / 59.94 + 0.5},
    )


def test_round_trip_is_exact(tmp_path: Path) -> None:
    original = _motion()
    path = write_trc(original, tmp_path / "out.trc")
    back = read_trc(path)
    assert path.read_text().startswith("PathFileType\t4\t(X/Y/Z)\tout.trc\n")
    assert back.names == original.names
    assert back.fps == original.fps
    assert back.units == "mm"
    assert np.array_equal(back.positions, original.positions, equal_nan=True)
    assert back.tracking is not None
    assert back.tracking[1, 2] == 0
    assert (np.delete(back.tracking.ravel(), 5) == 2).all()
    assert np.array_equal(
        np.asarray(back.meta["timestamps"]), np.asarray(original.meta["timestamps"])
    )


def test_round_trip_of_a_read_file_keeps_frame_numbers() -> None:
    rows = [_full_row(7), _full_row(8)]
    first = read_trc(_standard(rows).encode())
    again = read_trc(format_trc(first).encode())
    assert np.asarray(again.meta["frame_numbers"]).tolist() == [7, 8]
    assert np.array_equal(again.positions, first.positions)


def test_writer_converts_units() -> None:
    motion = _motion()
    motion.units = "m"
    back = read_trc(format_trc(motion, units="mm").encode())
    assert back.units == "mm"
    assert np.allclose(back.positions, motion.positions * 1000, equal_nan=True)


@pytest.mark.parametrize(
    ("change", "units"),
    [
        ({"names": ["a\tb", "c", "d"]}, "mm"),
        ({"names": ["", "c", "d"]}, "mm"),
        ({"units": "furlong"}, "mm"),
        ({}, "milli metres"),
        ({"fps": 0.0}, "mm"),
    ],
)
def test_writer_refuses(change: dict[str, object], units: str) -> None:
    motion = _motion()
    for key, value in change.items():
        setattr(motion, key, value)
    with pytest.raises(ValueError):
        format_trc(motion, units=units)
