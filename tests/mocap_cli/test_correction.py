"""The correction commands (``mocap_cli.correction``), run for real in a subprocess."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from subprocess import CompletedProcess

import pytest

from worker.correction.simulator import Camera, SimulatedRecording

pytestmark = pytest.mark.slow

Mocap = Callable[..., CompletedProcess[str]]
SamplePairs = Callable[..., list[SimulatedRecording]]
WritePairs = Callable[..., Path]


@pytest.fixture(scope="module")
def trained(mocap: Mocap, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("cli")
    library = root / "library"
    result = mocap("sample-data", library, "--clips-per-class", "1", "--seed", "5")
    assert result.returncode == 0, result.stderr
    clips = sorted(library.glob("*.bvh"))
    model = root / "m.npz"
    result = mocap(
        "correction", "train", *clips[:5], "--validation", clips[5], "--model", model,
        "--n-inducing", "16", "--n-hyper", "60",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    summary = json.loads(result.stdout)
    assert summary["validation_pairs"] == 2 and summary["weights"]["spatial"] == 0.6
    return model, library


def test_correct_writes_jsonl_or_bvh(
    mocap: Mocap,
    sample_pairs: SamplePairs,
    write_recording: Callable[..., None],
    trained: tuple[Path, Path],
    tmp_path: Path,
) -> None:
    model, _ = trained
    pair = sample_pairs(("wave",), (Camera(),), seed=9)[0]
    recording = tmp_path / "take.jsonl"
    write_recording(recording, pair.kinect, pair.tracking)
    for out in (tmp_path / "fixed.jsonl", tmp_path / "fixed.bvh"):
        result = mocap("correct", recording, "--model", model, "--out", out)
        assert result.returncode == 0, result.stderr
        assert out.is_file() and json.loads(result.stdout)["frames"] == pair.n_frames


def test_eval_on_pairs_and_clips_prints_the_ablation_and_writes_the_figure(
    mocap: Mocap,
    sample_pairs: SamplePairs,
    write_pairs: WritePairs,
    trained: tuple[Path, Path],
    tmp_path: Path,
) -> None:
    model, library = trained
    pairs = write_pairs(tmp_path / "pairs", sample_pairs(("clap", "kick"), (Camera(),), seed=4))
    out = tmp_path / "eval"
    result = mocap(
        "eval", "correction", library / "punch_00.bvh", "--pairs", pairs, "--model", model,
        "--json", "--out", out,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    data = json.loads(result.stdout)
    for section in ("simulated", "pairs"):
        errors = data[section]["error_cm"]
        assert {
            "kinect",
            "corrected",
            "ES",
            "ET",
            "ER",
            "ES+ET",
            "ES+ER",
            "ER+ET",
            "ES+ET+ER",
        } <= set(errors)
        assert errors["corrected"] == errors["ES+ET+ER"]
        assert set(data[section]["error_cm_per_joint"]["corrected"]) >= {"HandLeft", "Head"}
        assert data[section]["frames_per_s"] > 0
    # Simulated pairs know which joints were hidden; visible ones are split by reported state.
    split = [k for k in data["simulated"] if k.startswith("error_cm_visible_")]
    assert set(split) <= {"error_cm_visible_tracked", "error_cm_visible_inferred"} and split
    assert (out / "correction_joint_error.png").stat().st_size > 1000
    assert (out / "correction_ablation.png").stat().st_size > 1000
    assert json.loads((out / "correction.json").read_text())["pairs"]["pairs"] == 2


def test_bench_prints_rate_and_latency(mocap: Mocap, trained: tuple[Path, Path]) -> None:
    model, _ = trained
    result = mocap("bench", "correction", "--model", model, "--frames", "200", "--repeats", "1")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["frames_per_s"] > 0 and data["latency_ms"]["p99"] >= data["latency_ms"]["p50"]
    assert data["cores"] >= 1 and len(data["load_average"]["before"]) == 3
    assert data["baselines"]["pass_through_frames_per_s"] > data["frames_per_s"]
    assert data["baselines"]["gp_predict_only"]["frames_per_s"] > 0


def test_bad_inputs_are_cli_errors_with_file_and_line(
    mocap: Mocap, trained: tuple[Path, Path], tmp_path: Path
) -> None:
    model, _ = trained
    bad = tmp_path / "bad.jsonl"
    bad.write_text("{not json\n")
    result = mocap("correct", bad, "--model", model, "--out", tmp_path / "x.jsonl")
    assert result.returncode == 2 and "bad.jsonl:1" in result.stderr
    result = mocap("correct", bad, "--model", tmp_path / "missing.npz", "--out", tmp_path / "x.bvh")
    assert result.returncode == 2 and "CorrectionModel" in result.stderr


def test_train_on_given_pairs(
    mocap: Mocap, sample_pairs: SamplePairs, write_pairs: WritePairs, tmp_path: Path
) -> None:
    labels = ("wave", "punch", "clap", "squat", "kick")
    pairs = write_pairs(tmp_path / "pairs", sample_pairs(labels, (Camera(),), seed=7))
    model = tmp_path / "own.npz"
    result = mocap(
        "correction", "train", "--pairs", pairs, "--model", model,
        "--n-inducing", "16", "--n-hyper", "40",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    summary = json.loads(result.stdout)
    assert summary["source"] == "pairs" and summary["pairs"] == 4
    assert summary["validation_pairs"] == 1 and model.is_file()
    result = mocap("correction", "train", "--pairs", tmp_path / "none", "--model", model)
    assert result.returncode == 2 and "Pairs" in result.stderr
