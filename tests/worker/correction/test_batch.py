"""Whole-recording correction: files in, Kinect JSON lines and BVH out."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motion.errors import MotionFormatError
from motion.formats.bvh import read_bvh
from motion.formats.kinect_jsonl import read_kinect_jsonl
from tests.support.correction import write_recording
from worker.correction.batch import correct_recording
from worker.correction.model import CorrectionModel
from worker.correction.simulator import SimulatedRecording


def test_correct_recording_writes_jsonl_and_bvh_matching_the_live_path(
    tmp_path: Path, small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    pair = train_pairs[5]
    recording = tmp_path / "take.jsonl"
    write_recording(recording, pair.kinect, pair.tracking)
    model = small_model.save(tmp_path / "m.npz")
    seen: list[tuple[int, int]] = []
    result = correct_recording(
        recording=recording,
        model=model,
        out_dir=tmp_path / "out",
        progress=lambda d, n: seen.append((d, n)),
    )
    assert result.frames == pair.n_frames and seen[-1] == (pair.n_frames, pair.n_frames)
    back = read_kinect_jsonl(result.jsonl)
    live = small_model.corrector()
    frames = [
        live.correct_frame(pair.kinect[t], pair.tracking[t], t / 30.0) for t in range(pair.n_frames)
    ]
    np.testing.assert_allclose(back.positions, np.stack([f.positions for f in frames]), atol=1e-12)
    assert back.tracking is not None
    np.testing.assert_array_equal(back.tracking, np.stack([f.tracking() for f in frames]))
    clip = read_bvh(result.bvh)
    assert clip.n_frames == pair.n_frames and len(clip.joints) == 20


def test_a_bad_recording_is_a_format_error_with_file_and_line(
    tmp_path: Path, small_model: CorrectionModel
) -> None:
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"timestamp": 0, "joints": ' + str([[0, 0, 1]] * 20) + "}\n{oops\n")
    with pytest.raises(MotionFormatError) as info:
        correct_recording(
            recording=bad, model=small_model.save(tmp_path / "m.npz"), out_dir=tmp_path
        )
    assert info.value.line == 2 and info.value.file is not None and "bad.jsonl" in info.value.file


def test_a_recording_that_starts_with_lost_frames_is_written_whole(
    tmp_path: Path, small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    pair = train_pairs[0]
    pos, states = pair.kinect.copy(), pair.tracking.copy()
    pos[:3], states[:3] = 0.0, 0
    recording = tmp_path / "late.jsonl"
    write_recording(recording, pos, states)
    result = correct_recording(
        recording=recording, model=small_model.save(tmp_path / "m.npz"), out_dir=tmp_path / "o"
    )
    assert result.summary["empty"] == 3 and result.frames == pair.n_frames
    back = read_kinect_jsonl(result.jsonl)
    assert back.tracking is not None and not back.tracking[:3].any() and back.tracking[3:].all()
    assert read_bvh(result.bvh).n_frames == pair.n_frames
