"""``mocap eval cross`` and the levelling report of ``mocap info``, on generated sample data."""

from __future__ import annotations

import csv
import json
from collections.abc import Callable
from pathlib import Path
from subprocess import CompletedProcess

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from motion.clip import PointMotion
from motion.formats.kinect_jsonl import write_kinect_jsonl
from motion.mapping import map_to_common
from motion.pipeline import to_points
from motion.sample_data import generate_clip
from motion.skeleton import JOINTS

Mocap = Callable[..., CompletedProcess[str]]
GROUP = "locomotion=walk,run"


@pytest.fixture(scope="module")
def index(mocap: Mocap, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("cross-library")
    assert mocap("sample-data", root, "--clips-per-class", "3", "--seed", "5").returncode == 0
    bundle = root / "index"
    built = mocap("index", "build", root, "--index", bundle, "--labels", root / "labels.csv")
    assert built.returncode == 0, built.stderr
    return bundle


@pytest.fixture(scope="module")
def queries(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Kinect JSON-lines queries of generated motions, from a camera tilted by 12°."""
    root = tmp_path_factory.mktemp("cross-queries")
    tilt = Rotation.from_euler("x", 12.0, degrees=True).as_matrix()
    rows = []
    for k, label in enumerate(("walk", "walk", "wave", "wave", "kick")):
        common = map_to_common(to_points(generate_clip(label, np.random.default_rng(100 + k))))
        name = f"q{k}_{label}.jsonl"
        write_kinect_jsonl(
            PointMotion(
                names=list(JOINTS),
                positions=common.positions @ tilt.T / 100.0,
                fps=common.fps,
                skeleton="kinect_v1",
                units="m",
            ),
            root / name,
        )
        rows.append((name, f"k-{label}"))
    with (root / "labels.csv").open("w", newline="") as fh:
        csv.writer(fh).writerows([("file", "label"), *rows])
    (root / "map.csv").write_text("query_label,library_label\nk-walk,walk\nk-wave,wave\n")
    return root


def _run_cross(
    mocap: Mocap, queries: Path, index: Path, label_map: Path, *extra: str | Path
) -> CompletedProcess[str]:
    return mocap(
        "eval",
        "cross",
        queries,
        "--queries-labels",
        queries / "labels.csv",
        "--index",
        index,
        "--map",
        label_map,
        *extra,
    )


def _cross(mocap: Mocap, queries: Path, index: Path, *extra: str | Path) -> dict[str, object]:
    result = _run_cross(mocap, queries, index, queries / "map.csv", *extra)
    assert result.returncode == 0, result.stderr
    data: dict[str, object] = json.loads(result.stdout)
    return data


def test_eval_cross_scores_mapped_classes_beside_dtw(
    mocap: Mocap, queries: Path, index: Path, tmp_path: Path
) -> None:
    out = tmp_path / "cross"
    r = _cross(mocap, queries, index, "--group", GROUP, "--out", out, "--json")
    assert r["n_queries"] == 4 and r["n_library"] == 24
    assert r["skipped_classes"] == {"unmapped": ["k-kick"], "not_in_library": []}
    per_class = r["per_class"]
    assert isinstance(per_class, dict) and set(per_class) == {"k-walk", "k-wave"}
    assert per_class["k-wave"]["library_label"] == "wave"
    for block in (r, per_class["k-walk"], r["baselines"]["dtw"]):  # type: ignore[index]
        for key in ("n_queries", "top1", "top5", "map", "group_top1"):
            assert key in block
        assert 0.0 <= block["top1"] <= block["top5"] <= 1.0
    # A walk whose first answer is a walk is also a locomotion hit.
    assert per_class["k-walk"]["group_top1"]["locomotion"] >= per_class["k-walk"]["top1"]
    assert per_class["k-wave"]["top1"] == 1.0
    per_query = r["per_query"]
    assert isinstance(per_query, list) and len(per_query) == 4
    assert {"file", "label", "top_labels", "ap", "dtw_top_labels", "dtw_ap"} <= set(per_query[0])
    assert (out / "cross.png").stat().st_size > 0
    assert json.loads((out / "cross.json").read_text())["n_queries"] == 4


def test_the_level_switch_reaches_the_queries(mocap: Mocap, queries: Path, index: Path) -> None:
    on = _cross(mocap, queries, index, "--level", "--no-baselines")
    off = _cross(mocap, queries, index, "--no-level", "--no-baselines")
    assert on["level"] == "on" and off["level"] == "off"
    assert on["levelled_queries"] >= 2 and off["levelled_queries"] == 0
    assert "baselines" not in on and "per_query" not in on  # without --json: the summary


def test_a_bad_map_is_a_domain_error(
    mocap: Mocap, queries: Path, index: Path, tmp_path: Path
) -> None:
    bad = tmp_path / "map.csv"
    bad.write_text("k-walk,walk\nk-wave\n")
    result = _run_cross(mocap, queries, index, bad)
    assert result.returncode == 2 and "map.csv:2" in result.stderr
    nothing = tmp_path / "none.csv"
    nothing.write_text("k-kick,punch-nothing\n")
    result = _run_cross(mocap, queries, index, nothing)
    assert result.returncode == 2 and "no query has a mapped class" in result.stderr


def test_info_reports_the_tilt_found(mocap: Mocap, queries: Path) -> None:
    result = mocap("info", queries / "q0_walk.jsonl", "--json")
    assert result.returncode == 0, result.stderr
    levelling = json.loads(result.stdout)["levelling"]
    assert levelling["source"] == "feet" and abs(levelling["tilt_deg"] - 12.0) < 2.0
    assert 0.0 < levelling["confidence"] <= 1.0 and isinstance(levelling["applied"], bool)
    text = mocap("info", queries / "q0_walk.jsonl")
    assert "levelling" in text.stdout and "feet" in text.stdout
