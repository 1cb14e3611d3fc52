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
        "--n-inducing", "16", "--n-hyper", "60", "--data-term", "mixture",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    summary = json.loads(result.stdout)
    assert summary["validation_pairs"] == 2 and summary["weights"]["spatial"] == 0.6
    # Issue 14: the mixture data term, its unit the sensor's noise; only E_T's unit is chosen.
    assert summary["weights"]["data_term"] == "mixture"
    assert summary["weights"]["reliability_unit_cm"] == 0.4
    assert set(summary["validation_error_cm_by_units"]) == {"T1_R0.4", "T2_R0.4", "T4_R0.4"}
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
    # The thesis's quadratic data term stays available, with its 3 × 3 grid of units.
    result = mocap(
        "correction", "train", "--pairs", pairs, "--model", model, "--data-term", "quadratic",
        "--n-inducing", "16", "--n-hyper", "40",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    summary = json.loads(result.stdout)
    assert summary["weights"]["data_term"] == "quadratic"
    assert len(summary["validation_error_cm_by_units"]) == 9
    assert summary["reliability"] == {"length_noise_cm": 0.0}
    result = mocap("correction", "train", "--pairs", tmp_path / "none", "--model", model)
    assert result.returncode == 2 and "Pairs" in result.stderr


def test_bad_pairs_print_file_and_reason_and_exit_non_zero(
    mocap: Mocap,
    sample_pairs: SamplePairs,
    write_pairs: WritePairs,
    trained: tuple[Path, Path],
    tmp_path: Path,
) -> None:
    model, _ = trained
    folder = write_pairs(tmp_path / "pairs", sample_pairs(("wave", "clap"), (Camera(),), seed=3))
    truth = folder / "p1.truth.jsonl"
    lines = truth.read_text().splitlines()
    truth.write_text("\n".join(lines[:-4]) + "\n")
    for command in (
        ("correction", "train", "--pairs", folder, "--model", tmp_path / "m.npz"),
        ("eval", "correction", "--pairs", folder, "--model", model),
    ):
        result = mocap(*command)
        assert result.returncode == 2, result.stderr[-2000:]
        assert "PairFrameCount" in result.stderr and "p1.truth.jsonl" in result.stderr
        assert "frames, but p1.kinect.jsonl has" in result.stderr
    head, rest = lines[2].split('"joints":[[', 1)
    lines[2] = head + '"joints":[[NaN' + rest[rest.index(",") :]
    truth.write_text("\n".join(lines) + "\n")
    result = mocap("eval", "correction", "--pairs", folder, "--model", model)
    assert result.returncode == 2 and "p1.truth.jsonl:3" in result.stderr, result.stderr
    assert "PairValue" in result.stderr


def test_train_mixes_pairs_with_simulated_families_and_eval_on_a_held_out_family(
    mocap: Mocap,
    sample_pairs: SamplePairs,
    write_pairs: WritePairs,
    trained: tuple[Path, Path],
    tmp_path: Path,
) -> None:
    _, library = trained
    clips = sorted(library.glob("*.bvh"))
    pairs = write_pairs(tmp_path / "pairs", sample_pairs(("wave", "clap"), (Camera(),), seed=2))
    model = tmp_path / "mixed.npz"
    result = mocap(
        "correction", "train", *clips[:4], "--validation", clips[4], "--pairs", pairs,
        "--pairs-weight", "3", "--simulate", "all", "--simulate", "silhouette=0",
        "--validate-family", "silhouette", "--model", model, "--n-inducing", "16",
        "--n-hyper", "40",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    summary = json.loads(result.stdout)
    assert summary["source"] == "pairs+simulated" and summary["pairs_weight"] == 3
    # 4 clips × 5 cameras simulated, plus the 2 given pairs (none held out of 2) × 3.
    assert summary["pairs"] == 4 * 5 + 2 * 3
    assert "silhouette" not in summary["trained_families"]
    assert {"freeze", "leg-swap", "15fps"} <= set(summary["trained_families"])
    out = tmp_path / "eval"
    result = mocap(
        "eval", "correction", clips[5], "--model", model, "--noise-family", "silhouette",
        "--json", "--out", out,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-2000:]
    family = json.loads(result.stdout)["families"]["silhouette"]
    assert family["targets"]["target_ratio"] == 0.65 and family["error_cm"]["kinect"] > 0
    assert (out / "family-silhouette" / "correction_ablation.png").is_file()
    for bad in (("--simulate", "nope=1"), ("--validate-family", "nope")):
        result = mocap("correction", "train", clips[0], "--model", model, *bad)
        assert result.returncode == 2 and "NoiseFamily" in result.stderr, result.stderr
    result = mocap("correction", "families")
    assert result.returncode == 0 and len(json.loads(result.stdout)) >= 20
