"""``mocap search --subsequence``, ``mocap index build --subsequence`` and ``mocap eval
subsequence`` on generated motions, through the console script."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from indexer.library_index import load_clip
from motion.formats.bvh import write_bvh
from motion.sample_data import generate_clip
from tests.mocap_cli.conftest import Mocap, WriteRecording


def _world_m(label: str, seed: int, folder: Path) -> np.ndarray:
    """A generated clip's joints in metres, Y up, at 30 fps (the generator writes 60)."""
    path = write_bvh(
        generate_clip(label, np.random.default_rng(seed)), folder / f"{label}{seed}.bvh"
    )
    motion = load_clip(path).motion
    return motion.world_positions[::2] / 100.0


@pytest.fixture(scope="module")
def long_take(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A 30-fps Kinect take walk → wave → squat → kick, a wave query and their tables."""
    from tests.support.correction import write_recording

    root = Path(tmp_path_factory.mktemp("takes"))
    parts = [_world_m(lab, seed, root) for lab, seed in (("walk", 1), ("wave", 3))]
    parts += [_world_m(lab, seed, root) for lab, seed in (("squat", 4), ("kick", 5))]
    for i in range(1, len(parts)):  # each part starts where the previous one ended
        parts[i] = parts[i] - parts[i][0, 0] + parts[i - 1][-1, 0] * np.array([1.0, 0.0, 1.0])
    (root / "recordings").mkdir()
    write_recording(root / "recordings" / "r1_take.jsonl", np.concatenate(parts), None)
    start = parts[0].shape[0] / 30.0
    end = start + (parts[1].shape[0] - 1) / 30.0
    (root / "recordings" / "intervals.csv").write_text(
        f"recording,label,start_s,end_s\nr1_take.jsonl,wave,{start},{end}\n"
        f"r1_take.jsonl,squat,{end + 1 / 30},{end + parts[2].shape[0] / 30}\n"
    )
    (root / "queries").mkdir()
    write_recording(root / "queries" / "s1_wave.jsonl", _world_m("wave", 11, root), None)
    write_recording(root / "queries" / "s1_squat.jsonl", _world_m("squat", 12, root), None)
    (root / "queries" / "labels.csv").write_text(
        "file,label,subject\ns1_wave.jsonl,wave,s1\ns1_squat.jsonl,squat,s1\n"
    )
    return {"root": root, "take": root / "recordings" / "r1_take.jsonl"}


def test_search_inside_a_long_take(
    mocap: Mocap, long_take: dict[str, Path], write_recording: WriteRecording
) -> None:
    root = long_take["root"]
    index = root / "index"
    built = mocap("index", "build", long_take["take"], "--index", index, "--subsequence")
    assert built.returncode == 0, built.stderr
    assert json.loads(built.stdout)["subsequence"]["windows"] > 0
    assert (index / "subsequence.json").is_file()
    query = root / "queries" / "s1_wave.jsonl"
    found = mocap("search", query, "--index", index, "--subsequence", "-k", "2", "--json")
    assert found.returncode == 0, found.stderr
    result = json.loads(found.stdout)
    assert result["subsequence"] is True
    first = result["results"][0]
    table = (root / "recordings" / "intervals.csv").read_text().splitlines()[1].split(",")
    start, end = float(table[2]), float(table[3])
    overlap = min(end, first["end_s"]) - max(start, first["start_s"])
    assert overlap / (max(end, first["end_s"]) - min(start, first["start_s"])) >= 0.5
    text = mocap("search", query, "--index", index, "--subsequence", "-k", "2")
    assert text.returncode == 0 and "start s" in text.stdout and "end s" in text.stdout
    bad = mocap("search", query, "--index", index, "--subsequence", "--method", "stpm")
    assert bad.returncode == 2 and "--subsequence needs" in bad.stderr


def test_eval_subsequence_scores_the_default_beside_the_baseline(
    mocap: Mocap, long_take: dict[str, Path], tmp_path: Path
) -> None:
    root = long_take["root"]
    out = tmp_path / "out"
    args = [
        "eval", "subsequence", root / "queries",
        "--recordings", root / "recordings",
        "--intervals", root / "recordings" / "intervals.csv",
        "-k", "1", "--group-column", "", "--out", out,
    ]  # fmt: skip
    run = mocap(*args)
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    assert result["n_queries"] == 2 and result["k"] == 1
    assert result["per_class"]["wave"] == 1.0
    assert "subsequence_dtw" in result["baselines"]
    assert (out / "subsequence.json").is_file() and (out / "subsequence.png").stat().st_size > 0
    broken = tmp_path / "intervals.csv"
    broken.write_text("recording,label,start_s,end_s\nr1_take.jsonl,wave,3,x\n")
    bad = mocap(*args[:5], "--intervals", broken, "--group-column", "")
    assert bad.returncode == 2 and f"{broken}:2" in bad.stderr.replace("\n", "")


def test_bench_subsequence_grows_takes_and_scores_the_first_stage(
    mocap: Mocap, long_take: dict[str, Path], tmp_path: Path
) -> None:
    """A tiny run: the take grown to 0.02 h, the first stage forced on (no frame limit) with
    small pools, the exhaustive scan beside it."""
    root = long_take["root"]
    index = tmp_path / "index"
    assert mocap("index", "build", long_take["take"], "--index", index).returncode == 0
    args = [
        "bench", "subsequence", root / "queries", "--index", index, "--hours", "0.02",
        "--queries", "2", "--query-s", "1.5", "--exact-up-to-frames", "0",
    ]  # fmt: skip
    run = mocap(*args, "--pool", "50", "--coarse-pool", "200")
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    assert result["hours"] >= 0.015 and result["queries"] == 2 and result["windows"] > 0
    assert result["parameters"]["pool"] == 50 and result["parameters"]["coarse_pool"] == 200
    assert result["default"]["stretches_compared_p50"] == 50
    assert result["exhaustive_stretches_p50"] > 200
    bad = mocap(*args, "--pool", "50", "--coarse-pool", "20")
    assert bad.returncode == 2 and "coarse_pool" in bad.stderr
    assert 0.0 <= result["recall_at_20"] <= 1.0
    assert result["default"]["p50_ms"] > 0 and result["exhaustive"]["p50_ms"] > 0
    assert set(result["memory"]) >= {"peak_rss_mb", "disk_sidecar_bytes"}
    assert result["body"] == "whole"
    # a body part: its own first stage, the exhaustive scan on the same part
    arm = mocap(*args, "--pool", "50", "--coarse-pool", "200", "--body", "right-arm")
    assert arm.returncode == 0, arm.stderr
    on_arm = json.loads(arm.stdout)
    assert on_arm["body"] == "right-arm" and on_arm["default"]["stretches_compared_p50"] == 50
    assert 0.0 <= on_arm["recall_at_20"] <= 1.0
    nose = mocap(*args, "--body", "nose")
    assert nose.returncode == 2 and "unknown body part" in nose.stderr
