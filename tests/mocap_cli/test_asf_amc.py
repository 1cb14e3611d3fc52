"""``mocap`` on ASF/AMC files, for real: pairing in folders, ``--skeleton``, index and search."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from subprocess import CompletedProcess

import numpy as np
import pytest

from motion.formats.asf_amc import DEFAULT_FPS, write_asf_amc
from motion.sample_data import generate_clip
from tests.support.asf_amc import at_rate

Mocap = Callable[..., CompletedProcess[str]]
TAKES = (("walk", 1), ("walk", 2), ("kick", 3), ("kick", 4))


@pytest.fixture(scope="module")
def amc_library(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Generated clips as CMU lays them out: ``wN.asf`` and ``wN_01.amc`` side by side."""
    folder = tmp_path_factory.mktemp("amc-library")
    rows = ["file,label"]
    for label, seed in TAKES:
        clip = at_rate(generate_clip(label, np.random.default_rng(seed)), DEFAULT_FPS)
        stem = f"{label}{seed}"
        write_asf_amc(clip, folder / f"{stem}.asf", folder / f"{stem}_01.amc")
        rows.append(f"{stem}_01.amc,{label}")
    (folder / "labels.csv").write_text("\n".join(rows) + "\n")
    return folder


def test_info_pairs_an_amc_with_the_asf_beside_it(mocap: Mocap, amc_library: Path) -> None:
    result = mocap("info", amc_library / "walk1_01.amc", "--json")
    assert result.returncode == 0, result.stderr
    info = json.loads(result.stdout)
    assert info["format"] == "asf-amc" and info["skeleton_file"].endswith("walk1.asf")
    assert info["fps"] == DEFAULT_FPS and info["units"] == "cm" and info["up_axis"] == "+Y"
    assert info["mapping"]["mapped"] == 20


def test_info_on_a_folder_reads_the_amc_files_only(mocap: Mocap, amc_library: Path) -> None:
    result = mocap("info", amc_library)
    assert result.returncode == 0, result.stderr
    assert "4 of 4 files read and mapped" in result.stdout


def test_skeleton_option_for_an_amc_alone(mocap: Mocap, amc_library: Path, tmp_path: Path) -> None:
    lone = tmp_path / "take.amc"
    shutil.copy(amc_library / "kick3_01.amc", lone)
    missing = mocap("info", lone)
    assert missing.returncode == 2
    assert "no ASF skeleton" in missing.stderr and "take.asf" in missing.stderr
    assert "Traceback" not in missing.stderr
    result = mocap("info", lone, "--skeleton", amc_library / "kick3.asf", "--json")
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout)["skeleton_file"].endswith("kick3.asf")


def test_index_build_pairs_the_folder_and_search_takes_a_skeleton(
    mocap: Mocap, amc_library: Path, tmp_path: Path
) -> None:
    index = tmp_path / "index"
    result = mocap(
        "index", "build", amc_library, "--index", index, "--labels", amc_library / "labels.csv"
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["added"] == 4 and not report.get("skipped")
    lone = tmp_path / "query.amc"
    shutil.copy(amc_library / "kick4_01.amc", lone)
    found = mocap(
        "search", lone, "--skeleton", amc_library / "kick4.asf", "--index", index, "-k", "2",
        "--json",
    )  # fmt: skip
    assert found.returncode == 0, found.stderr
    results = json.loads(found.stdout)["results"]
    assert results[0]["source_path"].endswith("kick4_01.amc") and results[0]["label"] == "kick"
