"""Training pairs from files and from the simulator, and model persistence."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motion.errors import MotionFormatError
from tests.support.correction import write_pairs, write_recording
from worker.correction.errors import CorrectionModelError, PairsError
from worker.correction.frames import N_FEATURES
from worker.correction.model import CorrectionModel
from worker.correction.simulator import SimulatedRecording
from worker.correction.training import correction_error, load_pairs, pair_features


def test_pairs_round_trip_through_files(
    tmp_path: Path, train_pairs: list[SimulatedRecording]
) -> None:
    folder = write_pairs(tmp_path / "pairs", train_pairs[:2])
    loaded = load_pairs(folder)
    assert [p.name for p in loaded] == ["p0", "p1"]
    np.testing.assert_array_equal(loaded[0].kinect, train_pairs[0].kinect)
    np.testing.assert_array_equal(loaded[0].tracking, train_pairs[0].tracking)


def test_bad_pair_folders_are_typed_errors_naming_the_file(
    tmp_path: Path, train_pairs: list[SimulatedRecording]
) -> None:
    folder = write_pairs(tmp_path / "pairs", train_pairs[:1])
    (folder / "p0.truth.jsonl").unlink()
    with pytest.raises(PairsError, match=r"p0\.kinect\.jsonl"):
        load_pairs(folder)
    folder = write_pairs(tmp_path / "short", train_pairs[:1])
    write_recording(folder / "p0.truth.jsonl", train_pairs[0].truth[:5])
    with pytest.raises(PairsError, match="5 frames"):
        load_pairs(folder)
    folder = write_pairs(tmp_path / "broken", train_pairs[:1])
    (folder / "p0.kinect.jsonl").write_text('{"timestamp": 0, "joints": [[1, 2]]}\n')
    with pytest.raises(MotionFormatError) as info:
        load_pairs(folder)
    assert info.value.line == 1 and info.value.file is not None
    with pytest.raises(PairsError):
        load_pairs(tmp_path / "nowhere")


def test_pair_features_leave_out_lost_frames_and_target_the_truth(
    train_pairs: list[SimulatedRecording],
) -> None:
    pair = train_pairs[1]
    X, Y, kept = pair_features(pair)
    assert X.shape == (int(kept.sum()), 20, N_FEATURES) and Y.shape == (int(kept.sum()), 20, 3)
    assert not kept[np.all(pair.tracking == 0, axis=1)].any()
    visible = (pair.tracking[kept] == 2) & ~pair.occluded[kept]
    occluded = pair.occluded[kept] & (pair.tracking[kept] > 0)
    size = np.linalg.norm(Y, axis=-1)
    assert np.median(size[visible]) < 3.0
    if occluded.any():
        assert np.mean(size[occluded]) > np.mean(size[visible])


def test_model_saves_and_loads(tmp_path: Path, small_model: CorrectionModel) -> None:
    path = small_model.save(tmp_path / "m.npz")
    again = CorrectionModel.load(path)
    assert again.weights == small_model.weights
    assert again.reliability == small_model.reliability
    (tmp_path / "bad.npz").write_text("nope")
    with pytest.raises(CorrectionModelError):
        CorrectionModel.load(tmp_path / "bad.npz")


def test_correction_error_is_the_mean_of_per_joint_means() -> None:
    truth = np.zeros((4, 20, 3))
    pred = truth.copy()
    pred[:, 0, 0] = 0.1  # 10 cm on one joint
    mask = np.ones((4, 20), dtype=bool)
    mask[0, 0] = False
    error, per_joint = correction_error(pred, truth, mask)
    assert per_joint[0] == pytest.approx(10.0) and error == pytest.approx(0.5)
