"""The targets of issue 7, measured by ``mocap correction train`` and ``mocap eval correction``.

Training uses the documented split (:mod:`worker.correction.split`): Bandai-Namco dataset-2,
two actors' styles for training and validation, the third actor's clips and other camera
positions for evaluation; the real MSR Action3D recordings have no ground truth and are measured.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from worker.correction.split import bandai_split

pytestmark = [pytest.mark.data, pytest.mark.slow]


def _mocap(*args: str | Path) -> subprocess.CompletedProcess[str]:
    command = [sys.executable, "-m", "mocap_cli", *map(str, args)]
    return subprocess.run(command, capture_output=True, text=True, timeout=3600, check=False)


@pytest.fixture(scope="module")
def evaluation(shared_data: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    split = bandai_split(shared_data / "bandai-namco")
    assert len(split["train"]) == 90 and len(split["validation"]) == 20
    assert len(split["eval"]) == 20
    assert not set(split["eval"]) & (set(split["train"]) | set(split["validation"]))
    root = tmp_path_factory.mktemp("correction")
    model = root / "bandai.npz"
    validation = [a for path in split["validation"] for a in ("--validation", path)]
    result = _mocap("correction", "train", *split["train"], *validation, "--model", model)
    assert result.returncode == 0, result.stderr[-3000:]
    msr = shared_data / "msr-action3d" / "skeleton_real3d"
    out = root / "eval"
    result = _mocap(
        "eval", "correction", *split["eval"], msr, "--model", model, "--json", "--out", out
    )
    assert result.returncode == 0, result.stderr[-3000:]
    data: dict[str, Any] = json.loads(result.stdout)
    assert (out / "correction_joint_error.png").is_file()
    return data


def test_corrected_error_is_at_most_55_percent_of_raw(evaluation: dict[str, Any]) -> None:
    errors = evaluation["simulated"]["error_cm"]
    assert errors["corrected"] <= 0.55 * errors["kinect"], errors


def test_the_full_energy_beats_every_subset_of_its_terms(evaluation: dict[str, Any]) -> None:
    errors = evaluation["simulated"]["error_cm"]
    for terms in ("ES", "ET", "ER", "ES+ET", "ES+ER", "ER+ET"):
        assert errors["ES+ET+ER"] < errors[terms], (terms, errors)


def test_real_msr_bone_lengths_steadier_jitter_lower_and_near_reliable_input(
    evaluation: dict[str, Any],
) -> None:
    real = evaluation["real"]
    assert real["recordings"] == 567
    std = real["bone_length_std_cm"]
    assert std["corrected"] <= 0.5 * std["kinect"], std
    jitter = real["jitter_cm"]
    assert jitter["corrected"]["median"] < jitter["kinect"]["median"], jitter
    assert jitter["corrected"]["mean"] < jitter["kinect"]["mean"], jitter
    assert real["distance_to_reliable_input_cm"]["p95"] <= 10.0, real


def test_simulator_statistics_are_reported_beside_msr(evaluation: dict[str, Any]) -> None:
    stats = evaluation["simulator_statistics"]
    real, sim = stats["real"], stats["simulated"]
    assert real["recordings"] == 567 and real["fps_median"] == 15.0
    assert abs(sim["fps_median"] - real["fps_median"]) < 0.1
    for key in ("tracking_fraction", "zero_frame_fraction", "jitter_cm", "bone_length_std_cm"):
        assert key in real and key in sim
    # The simulator is calibrated to MSR: its inferred share and jitter are of the same order.
    assert 0.5 < sim["tracking_fraction"]["inferred"] / real["tracking_fraction"]["inferred"] < 2
    assert 0.5 < sim["jitter_cm"]["median"] / real["jitter_cm"]["median"] < 2
