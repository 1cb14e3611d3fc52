"""The retrieval targets of issues 3 and 13, measured by ``mocap eval retrieval`` on real data."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

pytestmark = [pytest.mark.data, pytest.mark.slow]


def _eval(*args: str | Path, out: Path) -> dict[str, Any]:
    command = [
        sys.executable,
        "-m",
        "mocap_cli",
        "eval",
        "retrieval",
        *map(str, args),
        "--out",
        str(out),
        "--json",
    ]
    result = subprocess.run(command, capture_output=True, text=True, timeout=1800, check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    data: dict[str, Any] = json.loads(result.stdout)
    for name in ("confusion.png", "confusion.json", "pr.png", "retrieval.json"):
        assert (out / name).is_file(), name
    return data


def test_bandai_dataset2_beats_dtw_and_the_outside_prototype(
    shared_data: Path, tmp_path: Path
) -> None:
    r = _eval(
        shared_data / "bandai-namco",
        "--label-column",
        "content",
        "--filter",
        "dataset=dataset-2",
        out=tmp_path,
    )
    assert r["n_clips"] == 224 and r["n_classes"] == 10
    assert r["map"] >= r["baselines"]["dtw"]["map"] + 0.05
    assert r["map"] >= 0.82  # issue 13: the Kinect steps keep Bandai-Namco at its level


def test_bandai_dataset2_cross_session_group(shared_data: Path, tmp_path: Path) -> None:
    r = _eval(
        shared_data / "bandai-namco",
        "--label-column",
        "content",
        "--filter",
        "dataset=dataset-2",
        "--cross-group",
        "session_group",
        out=tmp_path,
    )
    assert r["protocol"] == "cross-group"
    assert r["map"] >= r["baselines"]["dtw"]["map"]


def test_msr_action3d_cross_subject_beats_dtw(shared_data: Path, tmp_path: Path) -> None:
    r = _eval(
        shared_data / "msr-action3d" / "skeleton_real3d",
        "--label-column",
        "action",
        "--cross-group",
        "subject",
        out=tmp_path,
    )
    # 567 recordings; one is empty in every frame and is left out (and listed)
    assert r["n_clips"] == 566 and r["n_classes"] == 20
    assert r["protocol"] == "cross-group"
    # issue 13: +0.03 over DTW (measured 0.564 against 0.531, docs/retrieval.md)
    assert r["map"] >= r["baselines"]["dtw"]["map"] + 0.03


def test_utkinect_leave_one_out_beats_dtw(shared_data: Path, tmp_path: Path) -> None:
    r = _eval(shared_data / "utkinect-action3d" / "segments", out=tmp_path)
    assert r["n_clips"] == 100 and r["n_classes"] == 10
    # issue 13: +0.03 over DTW (measured 0.801 against 0.770, docs/retrieval.md)
    assert r["map"] >= r["baselines"]["dtw"]["map"] + 0.03
