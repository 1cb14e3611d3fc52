"""MSR Action3D Real3D reader, on files built in tmp_path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from motion.errors import LimitExceededError, MotionFormatError
from motion.formats.msr_action3d import MSR_JOINTS, parse_msr_name, read_msr_action3d
from motion.limits import ReadLimits
from motion.mapping import map_to_common
from motion.skeleton import JOINTS

INDEX = {name: row for row, name in enumerate(MSR_JOINTS)}
"""MSR row of each MSR joint name."""
KINECT_OF_MSR = dict(
    zip(
        MSR_JOINTS,
        (
            "ShoulderLeft",
            "ShoulderRight",
            "ShoulderCenter",
            "Spine",
            "HipLeft",
            "HipRight",
            "HipCenter",
            "ElbowLeft",
            "ElbowRight",
            "WristLeft",
            "WristRight",
            "HandLeft",
            "HandRight",
            "KneeLeft",
            "KneeRight",
            "AnkleLeft",
            "AnkleRight",
            "FootLeft",
            "FootRight",
            "Head",
        ),
        strict=True,
    )
)

# From the dataset README: the 1-based Kinect SDK index of each MSR joint.
README_SDK_INDEX = [5, 9, 3, 2, 13, 17, 1, 6, 10, 7, 11, 8, 12, 14, 18, 15, 19, 16, 20, 4]


def _rows(n_frames: int, seed: int = 0) -> NDArray[np.float64]:
    """Random ``x y z c`` rows, shape (n_frames * 20, 4), MSR order."""
    rng = np.random.default_rng(seed)
    rows = rng.uniform(-1, 3, size=(n_frames * 20, 4)).round(6)
    rows[:, 3] = rng.choice([0.0, 0.5, 1.0], size=n_frames * 20)
    return rows


def _text(rows: NDArray[np.float64]) -> str:
    return "".join(f"{x:.6f} {y:.6f} {z:.6f} {c:.6f}\n" for x, y, z, c in rows)


def _error(text: str, limits: ReadLimits | None = None) -> MotionFormatError:
    with pytest.raises(MotionFormatError) as info:
        read_msr_action3d(text.encode(), name="a01_s01_e01_skeleton3D.txt",
                          **({"limits": limits} if limits else {}))  # fmt: skip
    assert info.value.file == "a01_s01_e01_skeleton3D.txt"
    return info.value


def test_msr_joint_names_match_the_readme_table() -> None:
    assert [JOINTS[i - 1] for i in README_SDK_INDEX] == [KINECT_OF_MSR[n] for n in MSR_JOINTS]
    assert sorted(KINECT_OF_MSR.values()) == sorted(JOINTS)


def test_reads_in_msr_order_and_the_table_maps_onto_sdk_order(tmp_path: Path) -> None:
    rows = _rows(3)
    path = tmp_path / "a12_s03_e02_skeleton3D.txt"
    path.write_text(_text(rows))
    motion = read_msr_action3d(path)
    assert motion.names == list(MSR_JOINTS)
    assert motion.skeleton == "msr_action3d"
    assert motion.units == "m"
    assert motion.fps == 15.0
    assert motion.positions.shape == (3, 20, 3)
    frames = rows.reshape(3, 20, 4)
    common = map_to_common(motion)
    assert common.report.table == "msr_action3d"
    for msr_row, joint in enumerate(MSR_JOINTS):
        sdk = JOINTS.index(KINECT_OF_MSR[joint])
        assert np.array_equal(common.positions[:, sdk], frames[:, msr_row, :3])
    confidence = np.asarray(motion.meta["confidence"])
    assert confidence.shape == (3, 20)
    assert np.array_equal(confidence[:, INDEX["head"]], frames[:, 19, 3])
    assert (motion.meta["action"], motion.meta["subject"], motion.meta["repetition"]) == (12, 3, 2)


def test_tracking_from_confidence_and_zero_frames() -> None:
    rows = _rows(3)
    rows[20:40] = 0.0  # frame 2: tracking lost
    rows[0, 3] = 0.0
    rows[1, 3] = 0.25
    motion = read_msr_action3d(_text(rows).encode())
    assert motion.tracking is not None
    assert motion.tracking.dtype == np.int8
    assert (motion.tracking[1] == 0).all()
    assert motion.tracking[0, INDEX["L-shoulder"]] == 1
    assert motion.tracking[0, INDEX["R-shoulder"]] == 2
    confidence = np.asarray(motion.meta["confidence"])
    expected = np.where(confidence > 0, 2, 1)
    assert np.array_equal(motion.tracking[[0, 2]], expected[[0, 2]])


def test_zero_joint_in_a_live_frame_is_not_lost() -> None:
    rows = _rows(1)
    rows[5, :3] = 0.0
    rows[5, 3] = 1.0
    motion = read_msr_action3d(_text(rows).encode())
    assert motion.tracking is not None
    assert motion.tracking[0, INDEX["R-hip"]] == 2


def test_blank_lines_tabs_and_crlf_are_fine() -> None:
    rows = _rows(2)
    text = "\n" + _text(rows).replace(" ", "\t").replace("\n", "\r\n") + "\r\n\r\n"
    assert read_msr_action3d(text.encode()).n_frames == 2


def test_labels_absent_for_other_names() -> None:
    motion = read_msr_action3d(_text(_rows(1)).encode(), name="upload.txt")
    assert "action" not in motion.meta


def test_row_count_not_a_multiple_of_20() -> None:
    err = _error(_text(_rows(2)[:-1]) + "\n\n")
    assert err.line == 39
    assert "multiple of 20" in err.reason


@pytest.mark.parametrize(
    ("bad_row", "needle"),
    [
        ("0.1 0.2 0.3", "4 columns"),
        ("0.1 0.2 0.3 1.0 5", "4 columns"),
        ("0.1 abc 0.3 1.0", "not a number: 'abc'"),
        ("0.1 nan 0.3 1.0", "NaN or infinite"),
        ("0.1 0.2 inf 1.0", "NaN or infinite"),
        ("0.1 0.2 -Infinity 1.0", "NaN or infinite"),
    ],
)
def test_bad_row_is_located(bad_row: str, needle: str) -> None:
    lines = _text(_rows(2)).splitlines()
    lines[24] = bad_row
    err = _error("\n".join(lines) + "\n")
    assert err.line == 25
    assert needle in err.reason


def test_empty_file() -> None:
    assert "no data" in _error("\n  \n").reason


def test_too_many_frames() -> None:
    err = _error(_text(_rows(3)), ReadLimits(max_frames=2))
    assert isinstance(err, LimitExceededError)
    assert err.line == 41


def test_line_too_long() -> None:
    err = _error(_text(_rows(1)) + "1 " * 100 + "\n", ReadLimits(max_line_chars=80))
    assert isinstance(err, LimitExceededError)
    assert err.line == 21


def test_binary_is_refused() -> None:
    with pytest.raises(MotionFormatError, match="binary"):
        read_msr_action3d(b"\x00\x01\x02")


@pytest.mark.parametrize(
    ("path", "expected"),
    [
        ("a01_s02_e03_skeleton3D.txt", {"action": 1, "subject": 2, "repetition": 3}),
        (Path("some/dir/a20_s10_e01_skeleton3D.txt"), {"action": 20, "subject": 10,
                                                       "repetition": 1}),
        ("a01_s02_e03_skeleton.txt", None),
        ("a01_s02_skeleton3D.txt", None),
        ("xa01_s02_e03_skeleton3D.txt", None),
    ],
)  # fmt: skip
def test_parse_msr_name(path: str | Path, expected: dict[str, int] | None) -> None:
    assert parse_msr_name(path) == expected
