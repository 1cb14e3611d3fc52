"""The optional ``floor`` field (the Kinect SDK's floor clip plane) of the JSON-lines format."""

from __future__ import annotations

import json

import numpy as np
import pytest

from motion.clip import PointMotion
from motion.errors import MotionFormatError
from motion.formats.kinect_jsonl import format_kinect_jsonl, frames_from_records, read_kinect_jsonl
from motion.mapping import map_to_common
from motion.skeleton import JOINTS

JOINTS_20 = [[0.01 * j, 1.0 - 0.05 * j, 2.0] for j in range(20)]


def _frame(t: float, **extra: object) -> dict[str, object]:
    return {"timestamp": t, "joints": JOINTS_20, **extra}


def test_a_header_floor_reaches_the_common_motion() -> None:
    header = {"format": "kinect-jsonl", "version": 1, "floor": [0.0, 0.98, 0.17, 1.1]}
    motion = frames_from_records([header, _frame(0.0), _frame(0.1)], name="t")
    np.testing.assert_allclose(motion.meta["floor"], [0.0, 0.98, 0.17, 1.1])
    common = map_to_common(motion)
    assert common.floor is not None
    np.testing.assert_allclose(common.floor, [0.0, 0.98, 0.17, 1.1])


def test_frame_floors_are_combined() -> None:
    records = [_frame(0.0, floor=[0.0, 2.0, 0.0, 2.4]), _frame(0.1, floor=[0.0, 0.5, 0.0, 0.65])]
    motion = frames_from_records(records, name="t")
    np.testing.assert_allclose(motion.meta["floor"], [0.0, 1.0, 0.0, 1.25])


def test_an_all_zero_floor_means_none_and_no_floor_is_fine() -> None:
    zero = frames_from_records([_frame(0.0, floor=[0, 0, 0, 0]), _frame(0.1)], name="t")
    assert "floor" not in zero.meta
    assert map_to_common(zero).floor is None


@pytest.mark.parametrize(
    "bad", [[0.0, 1.0, 0.0], [0.0, 1.0, 0.0, "1"], [0.0, 1.0, 0.0, True], "up", [0, 1, 0, 1, 0]]
)
def test_a_malformed_floor_is_refused_with_its_line(bad: object) -> None:
    text = json.dumps(_frame(0.0)) + "\n" + json.dumps(_frame(0.1, floor=bad)) + "\n"
    with pytest.raises(MotionFormatError, match=r"t\.jsonl:2: 'floor' must be"):
        read_kinect_jsonl(text.encode(), name="t.jsonl")


def test_the_writer_keeps_the_floor_in_the_header() -> None:
    motion = PointMotion(
        names=list(JOINTS),
        positions=np.array([JOINTS_20, JOINTS_20], dtype=np.float64) * 100.0,
        fps=30.0,
        units="cm",
        meta={"floor": np.array([0.0, 1.0, 0.0, 110.0])},
    )
    text = format_kinect_jsonl(motion)
    assert json.loads(text.splitlines()[0])["floor"] == [0.0, 1.0, 0.0, 1.1]
    np.testing.assert_allclose(read_kinect_jsonl(text.encode()).meta["floor"], [0, 1, 0, 1.1])
