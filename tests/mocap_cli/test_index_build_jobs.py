"""``mocap index build --learn-on N --jobs``: models learned on a sample, clips encoded by
index-add jobs in worker processes; and the clear errors of its options."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from subprocess import CompletedProcess

import numpy as np
import pytest

Mocap = Callable[..., CompletedProcess[str]]


def run(*args: str | Path, env: dict[str, str], timeout: float = 600) -> CompletedProcess[str]:
    exe = shutil.which("mocap", path=str(Path(sys.executable).parent))
    command = [exe] if exe else [sys.executable, "-m", "mocap_cli"]
    return subprocess.run(
        [*command, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
        env={**os.environ, **env},
    )


@pytest.fixture(scope="module")
def library(mocap: Mocap, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("library")
    result = mocap("sample-data", out, "--clips-per-class", "2", "--seed", "3")
    assert result.returncode == 0, result.stderr
    return out


def jobs_env(tmp: Path, index: Path | None = None) -> dict[str, str]:
    env = {
        "MOCAP_DATABASE_URL": f"sqlite:///{tmp}/jobs.db",
        "MOCAP_DATA_DIR": str(tmp / "data"),
    }
    if index is not None:
        env["MOCAP_INDEX_DIR"] = str(index)
    return env


def vectors(index: Path) -> dict[str, np.ndarray]:
    from indexer.bundle import IndexBundle

    with IndexBundle.open(index) as bundle:
        return {Path(r.source_path).name: bundle.vectors([r.id])[0].copy() for r in bundle.clips()}


@pytest.mark.slow
def test_a_build_by_jobs_equals_a_local_build_on_the_same_sample(
    library: Path, tmp_path: Path
) -> None:
    env = jobs_env(tmp_path)
    sharded, local = tmp_path / "lib" / "sharded", tmp_path / "lib" / "local"
    common = ["--labels", library / "labels.csv", "--learn-on", "6", "--seed", "1"]
    result = run(
        "index", "build", library, "--index", sharded, *common,
        "--jobs", "--workers", "2", "--shards", "3", env=env,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["added"] == 16 and report["skipped"] == [] and report["learned_on"] == 6
    assert report["jobs"]["submitted"] == 3 and report["jobs"]["succeeded"] == 3
    assert report["jobs"]["failed"] == [] and report["jobs"]["mode"] == "embedded"
    assert set(report["stages_s"]) == {"learn", "encode", "encode_cpu", "commit"}
    workers = report["worker_processes"]
    assert 1 <= len(workers) <= 2
    assert sum(w["clips"] for w in workers.values()) == 16
    assert report["clips_per_s_per_worker"] > 0 and report["jobs_wall_s"] > 0
    built = run("index", "build", library, "--index", local, *common, env=env)
    assert built.returncode == 0, built.stderr
    assert json.loads(built.stdout)["added"] == 16
    ours, theirs = vectors(sharded), vectors(local)
    assert sorted(ours) == sorted(theirs)
    for name, vector in ours.items():
        np.testing.assert_array_equal(vector, theirs[name], err_msg=name)
    info = json.loads(run("index", "info", "--index", sharded, env=env).stdout)
    assert info["clips"] == 16 and info["labels"]["wave"] == 2


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--learn-on", "0"], "--learn-on"),
        (["--shards", "2"], "needs --jobs"),
        (["--workers", "2"], "needs --jobs"),
        (["--chunk-size", "5"], "needs --jobs"),
        (["--jobs", "--shards", "0"], "--shards"),
        (["--jobs", "--workers", "-1"], "--workers"),
        (["--jobs"], "MOCAP_INDEX_DIR"),
    ],
)
def test_bad_build_options_are_clear_cli_errors(
    library: Path, tmp_path: Path, args: list[str], message: str
) -> None:
    index = tmp_path / "index"
    result = run("index", "build", library, "--index", index, *args, env=jobs_env(tmp_path))
    assert result.returncode == 2, result.stdout + result.stderr
    assert message in result.stderr and "Traceback" not in result.stderr
    assert not index.exists()  # refused before anything was learned or written


def test_the_workers_index_is_the_one_built(library: Path, tmp_path: Path) -> None:
    """With MOCAP_INDEX_DIR naming another folder, no job is submitted: it would fill that one."""
    env = jobs_env(tmp_path, index=tmp_path / "served")
    result = run("index", "build", library, "--index", tmp_path / "other", "--jobs", env=env)
    assert result.returncode == 2 and "MOCAP_INDEX_DIR" in result.stderr


@pytest.mark.parametrize("workers", ["0", "1,x", "", "17"])
def test_bench_index_build_refuses_bad_worker_counts(tmp_path: Path, workers: str) -> None:
    result = run("bench", "index-build", "--workers", workers, env={})
    assert result.returncode == 2, result.stdout + result.stderr
    assert "--workers" in result.stderr and "Traceback" not in result.stderr
