"""Uneven Kinect rows onto an even clock (motion/retime.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from motion.clip import PointMotion
from motion.pipeline import read_common
from motion.retime import even_rate, on_uniform_clock


def _motion(times: list[float], *, tracking: bool = True) -> PointMotion:
    t = np.asarray(times)
    positions = np.stack([np.stack([t, 2 * t, np.zeros_like(t)], axis=1)] * 2, axis=1)
    states = np.full((t.size, 2), 2, dtype=np.int8) if tracking else None
    return PointMotion(
        names=["a", "b"],
        positions=positions,
        fps=1.0 / float(np.median(np.diff(t))),
        tracking=states,
        meta={"timestamps": t},
    )


def test_even_timestamps_pass_through() -> None:
    m = _motion([0.0, 0.1, 0.2, 0.3, 0.4])
    assert even_rate(np.asarray(m.meta["timestamps"])) is None
    assert on_uniform_clock(m) is m


def test_dropped_frames_are_interpolated_on_the_fast_clock() -> None:
    # rows 1/15 s apart, then two dropped frames (3/15 s), as a busy Kinect delivers them
    times = [0, 1, 2, 3, 6, 7, 8, 11, 12, 13, 14]
    m = on_uniform_clock(_motion([k / 15 for k in times]))
    assert m.fps == pytest.approx(15.0)
    assert m.n_frames == 15  # 0 .. 14/15 s on the even clock: the duration is kept
    clock = np.asarray(m.meta["timestamps"])
    np.testing.assert_allclose(np.diff(clock), 1 / 15)
    # positions were linear in time, so interpolation recovers them exactly
    np.testing.assert_allclose(m.positions[:, 0, 0], clock, atol=1e-12)
    np.testing.assert_allclose(m.positions[:, 1, 1], 2 * clock, atol=1e-12)
    assert m.meta["retimed"]["rows"] == 11 and m.meta["retimed"]["new_rows"] == 15


def test_a_missing_point_stays_missing_and_a_state_takes_the_lower() -> None:
    base = _motion([k / 15 for k in (0, 1, 2, 5, 6, 7)])
    base.positions[3, 1] = np.nan
    assert base.tracking is not None
    base.tracking[3, 0] = 1  # inferred
    m = on_uniform_clock(base)
    assert m.tracking is not None
    # instants 3/15 and 4/15 lie between rows 2 and 3: they inherit row 3's gap and state
    assert np.isnan(m.positions[3:5, 1]).all() and np.isfinite(m.positions[3:5, 0]).all()
    assert (m.tracking[3:6, 0] == 1).all() and (m.tracking[:3, 0] == 2).all()
    assert m.tracking.dtype == np.int8


def test_repeated_timestamps_keep_the_last_row_and_a_broken_clock_is_left_alone() -> None:
    m = _motion([0.0, 1 / 15, 1 / 15, 2 / 15, 5 / 15, 6 / 15])
    m.positions[1] = -1.0  # superseded by the row that repeats its timestamp
    out = on_uniform_clock(m)
    assert (out.positions >= 0).all() and out.n_frames == 7
    broken = _motion([0.0, 0.1, 0.2, 0.3, 600.0])  # a 10-minute gap is not dropped frames
    assert on_uniform_clock(broken) is broken
    assert on_uniform_clock(_motion([0.0, 0.1, 0.0, 0.2])).n_frames == 4  # out of order


def test_the_pipeline_reads_uneven_kinect_lines_in_real_time(tmp_path: Path) -> None:
    joints = [[0.1 * j, 1.0, 2.0] for j in range(20)]
    times = [0, 1, 2, 5, 6, 9, 10, 11, 12, 13]
    lines = [json.dumps({"timestamp": k / 15, "joints": joints}) for k in times]
    path = tmp_path / "walk.jsonl"
    path.write_text("\n".join(lines) + "\n")
    common = read_common(path)
    assert common.fps == pytest.approx(15.0) and common.n_frames == 14
