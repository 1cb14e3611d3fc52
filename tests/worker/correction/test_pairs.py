"""Bad pairs (frame counts, joint counts, NaN) are typed errors that name the file at fault."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from motion.errors import MotionFormatError
from tests.support.correction import write_pairs
from worker.correction.errors import (
    PairFrameCountError,
    PairJointCountError,
    PairsError,
    PairValueError,
)
from worker.correction.simulator import SimulatedRecording
from worker.correction.training import check_pair, load_pairs


def _rewrite_frame(path: Path, line: int, edit: object) -> None:
    """Replace the JSON of one line (1-based, the header is line 1) by ``edit(record)``."""
    lines = path.read_text().splitlines()
    record = json.loads(lines[line - 1])
    lines[line - 1] = edit(record)  # type: ignore[operator]
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture()
def folder(tmp_path: Path, train_pairs: list[SimulatedRecording]) -> Path:
    return write_pairs(tmp_path / "pairs", train_pairs[:2])


def test_different_frame_counts_name_the_truth_file(folder: Path) -> None:
    truth = folder / "p1.truth.jsonl"
    lines = truth.read_text().splitlines()
    truth.write_text("\n".join(lines[:-3]) + "\n")
    with pytest.raises(PairFrameCountError) as info:
        load_pairs(folder)
    assert info.value.file == str(truth) and "frames" in info.value.reason
    assert isinstance(info.value, PairsError)


def test_a_frame_with_another_joint_count_names_file_and_line(folder: Path) -> None:
    kinect = folder / "p0.kinect.jsonl"

    def drop_joint(record: dict[str, list[object]]) -> str:
        record["joints"] = record["joints"][:19]
        record["tracking"] = record["tracking"][:19]
        return json.dumps(record)

    _rewrite_frame(kinect, 4, drop_joint)
    with pytest.raises(PairJointCountError) as info:
        load_pairs(folder)
    assert info.value.file == str(kinect) and info.value.line == 4


def test_a_kinect_v2_file_is_a_joint_count_error(folder: Path) -> None:
    truth = folder / "p0.truth.jsonl"
    lines = truth.read_text().splitlines()
    out = []
    for text in lines[1:]:
        record = json.loads(text)
        record["joints"] = record["joints"] + record["joints"][:5]
        record.pop("tracking", None)
        out.append(json.dumps(record))
    truth.write_text("\n".join(out) + "\n")
    with pytest.raises(PairJointCountError, match="kinect_v2") as info:
        load_pairs(folder)
    assert info.value.file == str(truth)


def test_nan_in_a_file_is_a_value_error_with_file_and_line(folder: Path) -> None:
    truth = folder / "p1.truth.jsonl"

    def nan(record: dict[str, list[list[float]]]) -> str:
        return json.dumps(record).replace(str(record["joints"][3][0]), "NaN", 1)

    _rewrite_frame(truth, 3, nan)
    with pytest.raises(PairValueError) as info:
        load_pairs(folder)
    assert info.value.file == str(truth) and info.value.line == 3


def test_truth_with_a_missing_joint_is_a_value_error(folder: Path) -> None:
    truth = folder / "p0.truth.jsonl"

    def zero(record: dict[str, list[list[float]]]) -> str:
        record["joints"][7] = [0.0, 0.0, 0.0]
        return json.dumps(record)

    _rewrite_frame(truth, 6, zero)
    with pytest.raises(PairValueError, match="frame 5") as info:
        load_pairs(folder)
    assert info.value.file == str(truth)


def test_other_malformed_files_stay_format_errors(folder: Path) -> None:
    (folder / "p0.kinect.jsonl").write_text("{not json\n")
    with pytest.raises(MotionFormatError) as info:
        load_pairs(folder)
    assert not isinstance(info.value, PairsError) and info.value.line == 1


def test_check_pair_on_arrays(train_pairs: list[SimulatedRecording]) -> None:
    good = train_pairs[0]
    check_pair(good)
    short = SimulatedRecording(**{**vars(good), "truth": good.truth[:-1]})
    with pytest.raises(PairFrameCountError):
        check_pair(short, truth_file="t.jsonl")
    narrow = SimulatedRecording(**{**vars(good), "kinect": good.kinect[:, :19]})
    with pytest.raises(PairJointCountError, match=r"\(n_frames, 20, 3\)"):
        check_pair(narrow)
    truth = good.truth.copy()
    truth[2, 5, 1] = np.nan
    with pytest.raises(PairValueError, match="frame 3"):
        check_pair(SimulatedRecording(**{**vars(good), "truth": truth}), truth_file="t.jsonl")
    kinect = good.kinect.copy()
    kinect[4, 0, 0] = np.inf
    with pytest.raises(PairValueError, match="frame 5"):
        check_pair(SimulatedRecording(**{**vars(good), "kinect": kinect}))
