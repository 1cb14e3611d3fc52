"""Data tier: real Kinect queries (UTKinect s01–s05) against the Bandai-Namco dataset-2 index.

Issue 13's cross-sensor targets through ``mocap eval cross``: every walk's top-1 a locomotion
class (≥ 0.95), walk top-1 ≥ 0.6, waveHands top-1 ≥ 0.95, levelled or not; the figures are
printed as a table (run with ``-s``). UTKinect is the data these settings were chosen on
(docs/retrieval.md, "Kinect as the query device").
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

pytestmark = [pytest.mark.data, pytest.mark.slow]

LOCOMOTION = "locomotion=walk,walk-turn-left,walk-turn-right,run"


def _mocap(*args: str | Path) -> str:
    command = [sys.executable, "-m", "mocap_cli", *map(str, args)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=1800, check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    return result.stdout


@pytest.fixture(scope="module")
def bandai_index(shared_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The 224 dataset-2 BVH clips, labelled by ``content``."""
    bandai = shared_data / "bandai-namco"
    clips = sorted((bandai / "dataset-2" / "data").glob("*.bvh"))
    assert len(clips) == 224
    index = tmp_path_factory.mktemp("bandai") / "index"
    built = json.loads(
        _mocap(
            "index",
            "build",
            *clips,
            "--index",
            index,
            "--labels",
            bandai / "labels.csv",
            "--label-column",
            "content",
        )
    )
    assert built["added"] == 224
    return index


def _table(r: dict[str, Any]) -> str:
    dtw = r["baselines"]["dtw"]
    lines = [
        f"UTKinect s01-s05 -> Bandai-Namco dataset-2 ({r['n_queries']} queries, "
        f"level={r['level']}, {r['levelled_queries']} queries levelled)",
        "| query → library | top-1 | top-1 locomotion | top-5 | mAP "
        "| DTW top-1 | DTW top-5 | DTW mAP |",
        "|---|---|---|---|---|---|---|---|",
    ]
    rows = [*r["per_class"].items(), ("all", r)]
    for name, v in rows:
        d = dtw if name == "all" else dtw["per_class"][name]
        shown = f"{name} → {v['library_label']}" if "library_label" in v else name
        lines.append(
            f"| {shown} | {v['top1']:.2f} | {v['group_top1']['locomotion']:.2f} | "
            f"{v['top5']:.2f} | {v['map']:.3f} | {d['top1']:.2f} | {d['top5']:.2f} "
            f"| {d['map']:.3f} |"
        )
    return "\n".join(lines)


@pytest.mark.parametrize("level", ["--no-level", "--level"])
def test_utkinect_queries_against_the_bandai_index(
    shared_data: Path, bandai_index: Path, tmp_path: Path, level: str
) -> None:
    segments = shared_data / "utkinect-action3d" / "segments"
    label_map = tmp_path / "map.csv"
    label_map.write_text("query_label,library_label\nwalk,walk\nwaveHands,wave-both-hands\n")
    out = tmp_path / "cross"
    r: dict[str, Any] = json.loads(
        _mocap(
            "eval",
            "cross",
            segments,
            "--queries-labels",
            segments / "labels.csv",
            "--index",
            bandai_index,
            "--map",
            label_map,
            "--group",
            LOCOMOTION,
            level,
            "--out",
            out,
            "--json",
        )
    )
    print("\n" + _table(r))
    assert r["n_queries"] == 20 and r["n_library"] == 224
    assert {c: v["n_queries"] for c, v in r["per_class"].items()} == {"walk": 10, "waveHands": 10}
    assert len(r["skipped_classes"]["unmapped"]) == 8
    wave, walk = r["per_class"]["waveHands"], r["per_class"]["walk"]
    assert wave["library_label"] == "wave-both-hands"
    assert wave["top1"] >= 0.95 and wave["top5"] == 1.0
    assert walk["group_top1"]["locomotion"] >= 0.95
    assert walk["top1"] >= 0.6
    assert r["map"] > r["baselines"]["dtw"]["map"]
    assert "dtw" in r["baselines"] and r["baselines"]["dtw"]["n_queries"] == 20
    assert (out / "cross.png").stat().st_size > 0 and (out / "cross.json").is_file()
