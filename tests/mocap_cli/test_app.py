"""The ``mocap`` console script, run for real in a subprocess on generated data."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from subprocess import CompletedProcess

import pytest

from motion.formats.bvh import read_bvh
from motion.formats.kinect_jsonl import read_kinect_jsonl

Mocap = Callable[..., CompletedProcess[str]]


@pytest.fixture(scope="module")
def library(mocap: Mocap, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("library")
    result = mocap("sample-data", out, "--clips-per-class", "2", "--seed", "3")
    assert result.returncode == 0, result.stderr
    return out


def test_sample_data_writes_clips_and_labels(library: Path) -> None:
    rows = (library / "labels.csv").read_text().splitlines()
    assert rows[0] == "file,label"
    assert len(rows) == 1 + 8 * 2
    assert all((library / row.split(",")[0]).is_file() for row in rows[1:])


def test_info_reports_format_units_axis_and_a_full_mapping(mocap: Mocap, library: Path) -> None:
    result = mocap("info", library / "walk_00.bvh", "--json")
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["format"] == "bvh"
    assert info["units"] == "cm" and info["up_axis"] == "+Y"
    assert info["mapping"]["table"] == "unreal"
    assert info["mapping"]["mapped"] == 20 and info["mapping"]["missing"] == []
    assert info["frames"] > 0 and info["fps"] in (30.0, 60.0)


def test_info_on_a_folder_summarises_every_clip(mocap: Mocap, library: Path) -> None:
    result = mocap("info", library)
    assert result.returncode == 0, result.stderr
    assert "16 of 16 files read and mapped" in result.stdout


def test_convert_to_kinect_and_back_to_bvh(mocap: Mocap, library: Path, tmp_path: Path) -> None:
    jsonl = tmp_path / "walk.jsonl"
    assert mocap("convert", library / "walk_00.bvh", jsonl, "--to", "kinect-jsonl").returncode == 0
    recording = read_kinect_jsonl(jsonl)
    source = read_bvh(library / "walk_00.bvh")
    assert recording.n_frames == source.n_frames
    bvh = tmp_path / "walk.bvh"
    result = mocap("convert", jsonl, bvh, "--to", "bvh")
    assert result.returncode == 0, result.stderr
    clip = read_bvh(bvh)
    assert [j.name for j in clip.joints][:3] == ["HipCenter", "Spine", "ShoulderCenter"]
    assert clip.n_frames == source.n_frames


def test_plot_writes_a_png(mocap: Mocap, library: Path, tmp_path: Path) -> None:
    out = tmp_path / "walk.png"
    result = mocap("plot", library / "walk_00.bvh", "--out", out)
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_malformed_file_gets_its_name_and_line_and_status_2(mocap: Mocap, tmp_path: Path) -> None:
    bad = tmp_path / "bad.bvh"
    bad.write_text(
        "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 zero 0\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0\n"
    )
    result = mocap("info", bad)
    assert result.returncode == 2
    assert "bad.bvh:4" in result.stdout + result.stderr
    result = mocap("plot", bad, "--out", tmp_path / "x.png")
    assert result.returncode == 2
    assert "bad.bvh:4" in result.stderr
    assert "Traceback" not in result.stderr


def test_index_build_search_info_and_remove(mocap: Mocap, library: Path, tmp_path: Path) -> None:
    index = tmp_path / "index"
    result = mocap("index", "build", library, "--index", index, "--labels", library / "labels.csv")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["added"] == 16
    result = mocap("search", library / "wave_01.bvh", "--index", index, "-k", "3", "--json")
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout)
    assert set(found) >= {"query", "method", "k", "results", "timings_ms"}
    assert found["results"][0]["label"] == "wave"
    assert set(found["results"][0]) == {"id", "score", "label", "source_path", "duration_s", "tags"}
    info = json.loads(mocap("index", "info", "--index", index).stdout)
    assert info["clips"] == 16 and info["labels"]["wave"] == 2
    assert info["manifest"]["method"]["default"] == "embed+band-dtw"
    bench = mocap("bench", "query", "--index", index, "--clips", "40", "--queries", "3")
    assert bench.returncode == 0, bench.stderr
    figures = json.loads(bench.stdout)
    assert figures["clips"] == 40 and 0.0 <= figures["recall_at_20"] <= 1.0
    for side in ("flat", "ivf_timing", "exhaustive"):
        assert figures[side]["p50_ms"] > 0 and figures[side]["p99_ms"] > 0
    assert figures["weighted_search_p50_ms"] > 0
    assert figures["memory"]["disk_bytes_per_clip"] > 0
    removed = mocap("index", "remove", str(found["results"][0]["id"]), "--index", index)
    assert removed.returncode == 0, removed.stderr
    assert json.loads(mocap("index", "info", "--index", index).stdout)["clips"] == 15


def test_index_build_passes_over_text_files_that_are_not_motion(
    mocap: Mocap, library: Path, tmp_path: Path
) -> None:
    """Issue 15: a dataset's cfg/*.txt are not motions: no "expected 4 columns" for each, no
    skipped entry; ``--verbose`` lists them. A .txt that is a motion (MSR Action3D) is read."""
    import shutil

    lib = tmp_path / "lib"
    shutil.copytree(library, lib)
    (lib / "cfg").mkdir()
    (lib / "cfg" / "camera.txt").write_text("fps 30\nexposure 4\n")
    (lib / "cfg" / "names.txt").write_text("walk\nwave\n")
    (lib / "README.txt").write_text("Takes recorded in one session.\n")
    index = tmp_path / "index"
    result = mocap("index", "build", lib, "--index", index)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["added"] == 16 and report["skipped"] == [] and "not_motion" not in report
    assert "columns" not in result.stdout + result.stderr
    # An MSR Action3D take (.txt too) is still read: added, or skipped for a reason of its own.
    msr = lib / "take" / "a01_s01_e01_skeleton3D.txt"
    msr.parent.mkdir()
    msr.write_text("0.1 0.2 2.5 1\n" * 20 * 3)
    added = mocap("index", "add", lib / "take", lib / "cfg", "--index", index, "--verbose")
    assert added.returncode == 0, added.stderr
    verbose = json.loads(added.stdout)
    assert sorted(Path(p).name for p in verbose["not_motion"]) == ["camera.txt", "names.txt"]
    tried = verbose["added"] + len(verbose["skipped"]) + len(verbose["duplicates"])
    assert tried == 1, verbose


def test_search_errors_are_typed(mocap: Mocap, library: Path, tmp_path: Path) -> None:
    result = mocap("search", library / "wave_01.bvh", "--index", tmp_path / "missing")
    assert result.returncode == 2 and "error (" in result.stderr
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n")
    index = tmp_path / "index"
    assert mocap("index", "build", library, "--index", index).returncode == 0
    result = mocap("search", bad, "--index", index)
    assert result.returncode == 2 and "bad.bvh" in result.stderr
    assert "Traceback" not in result.stderr


def test_eval_retrieval_prints_json_and_writes_plots(
    mocap: Mocap, library: Path, tmp_path: Path
) -> None:
    out = tmp_path / "eval"
    result = mocap("eval", "retrieval", library, "--out", out, "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    for key in (
        "n_clips",
        "n_classes",
        "method",
        "map",
        "precision_at_10",
        "tp_top20",
        "query_ms_p50",
    ):
        assert key in report
    assert set(report["baselines"]) == {"dtw", "bag_of_codes"}
    for name in ("confusion.png", "confusion.json", "pr.png"):
        assert (out / name).stat().st_size > 0


def test_bench_encode_prints_the_ratio(mocap: Mocap, tmp_path: Path) -> None:
    result = mocap(
        "bench", "encode", "--frames", "2000", "--q", "128", "--m", "5", "--repeats", "1"
    )
    assert result.returncode == 0, result.stderr
    bench = json.loads(result.stdout)
    for key in ("frames_per_s", "sklearn_frames_per_s", "ratio", "support_agreement"):
        assert key in bench


def test_index_build_and_eval_take_model_parameters(
    mocap: Mocap, library: Path, tmp_path: Path
) -> None:
    index = tmp_path / "index"
    legacy = ("velocity_frame=clip", "velocity_cap_cm=null", "subsequence_ratio=null")
    args = [a for p in legacy for a in ("--param", p)]
    assert mocap("index", "build", library, "--index", index, *args).returncode == 0
    manifest = json.loads((index / "manifest.json").read_text())
    assert manifest["method"]["sequence_encoder"]["velocity_frame"] == "clip"
    assert manifest["method"]["pyramid_encoder"]["velocity_cap_cm"] is None
    assert manifest["method"]["ranking"]["subsequence_ratio"] is None
    result = mocap("eval", "retrieval", library, "--no-baselines", "--json", *args)
    assert result.returncode == 0, result.stderr
    assert 0.0 < json.loads(result.stdout)["map"] <= 1.0
    sampled = mocap("eval", "retrieval", library, "--no-baselines", "--json", "--learn-on", "6")
    assert sampled.returncode == 0, sampled.stderr
    report = json.loads(sampled.stdout)
    assert report["learned_on_clips"] == 6 and report["n_clips"] > 6
    assert 0.0 < report["map"] <= 1.0
    refused = mocap("eval", "retrieval", library, "--learn-on", "0")
    assert refused.returncode == 2 and "--learn-on" in refused.stderr


@pytest.mark.parametrize(
    ("command", "param", "named"),
    [
        ("build", "velocity_frame=sideways", "velocity_frame"),
        ("build", "n_atomz=3", "n_atomz"),
        ("eval", "n_components=8", "n_components"),  # an option of its own, not a --param
        ("eval", "velocity_cap_cm", "velocity_cap_cm"),
    ],
)
def test_a_bad_model_parameter_is_a_usage_error(
    mocap: Mocap, library: Path, tmp_path: Path, command: str, param: str, named: str
) -> None:
    if command == "build":
        result = mocap("index", "build", library, "--index", tmp_path / "i", "--param", param)
    else:
        result = mocap("eval", "retrieval", library, "--param", param)
    assert result.returncode == 2 and named in result.stderr and "--param" in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "i").exists()


def test_search_and_eval_by_a_part_of_the_body(mocap: Mocap, library: Path, tmp_path: Path) -> None:
    index = tmp_path / "index"
    assert mocap("index", "build", library, "--index", index).returncode == 0
    query = library / "clap_01.bvh"
    result = mocap("search", query, "--index", index, "-k", "3", "--body", "arms", "--json")
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout)
    assert found["body"]["name"] == "arms" and "HandRight" in found["body"]["weights"]
    assert found["results"][0]["source_path"].endswith("clap_01.bvh")
    weights = mocap("search", query, "--index", index, "--body", "HandLeft=1", "--json")
    assert weights.returncode == 0, weights.stderr
    assert json.loads(weights.stdout)["body"]["weights"] == {"HandLeft": 1.0}
    for bad, named in (("torso", "torso"), ("Tail=1", "Tail"), ("HandLeft=7", "HandLeft")):
        failed = mocap("search", query, "--index", index, "--body", bad)
        assert failed.returncode == 2 and named in failed.stderr, failed.stderr
        assert "Traceback" not in failed.stderr
    report = mocap("eval", "retrieval", library, "--body", "arms", "--no-baselines", "--json")
    assert report.returncode == 0, report.stderr
    assert json.loads(report.stdout)["body"] == "arms"
    refused = mocap("eval", "retrieval", library, "--body", "arms", "--method", "stpm")
    assert refused.returncode == 2 and "BodyMethod" in refused.stderr
