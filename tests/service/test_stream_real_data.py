"""Data tier: a real MSR Action3D recording replayed by the Kinect bridge, captured by clap."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from indexer.library_build import build_index
from indexer.library_index import read_labels
from tests.support.paths import PROJECT_ROOT
from tests.support.servers import LiveServer, make_settings, start_server, stop_server

ACTIONS = ("a14", "a15", "a16", "a18")  # forward kick, side kick, jogging, tennis serve


@pytest.fixture(scope="module")
def msr_server(shared_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    """A server over an index of four MSR actions performed by subjects 1 to 5."""
    folder = shared_data / "msr-action3d" / "skeleton_real3d"
    files = sorted(p for p in folder.glob("a*_s0[1-5]_e0*_skeleton3D.txt") if p.name[:3] in ACTIONS)
    assert len(files) >= 40
    root = Path(tmp_path_factory.mktemp("msr-server"))
    with (root / "labels.csv").open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["file", "label"])
        writer.writerows([str(p), p.name[:3]] for p in files)
    build_index(
        files, root / "index", labels=read_labels(root / "labels.csv", "label"), progress=False
    )
    server = start_server(make_settings(root, root / "index"), folder)
    yield server
    stop_server(server)


@pytest.mark.data
@pytest.mark.parametrize("encoding", ["json", "msgpack"])
def test_a_replayed_recording_captured_by_clap_finds_its_action(
    msr_server: LiveServer, shared_data: Path, encoding: str
) -> None:
    query = shared_data / "msr-action3d" / "skeleton_real3d" / "a16_s07_e01_skeleton3D.txt"
    cmd = [
        sys.executable,
        str(PROJECT_ROOT / "examples" / "kinect_bridge.py"),
        str(query),
        "--url",
        f"{msr_server.ws_url}/v1/stream",
        "--api-key",
        msr_server.keys["search"],
        "--clap-around",
        "--until-results",
        "--k",
        "5",
        "--speed",
        "4",
        "--timeout",
        "60",
    ]
    if encoding == "msgpack":
        cmd.append("--msgpack")
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    messages = [json.loads(line) for line in run.stdout.splitlines() if line.strip()]
    claps = [m for m in messages if m["type"] == "gesture" and m["name"] == "clap"]
    captures = [m for m in messages if m["type"] == "capture"]
    assert len(claps) == 2
    assert [c["state"] for c in captures] == ["started", "stopped"]
    assert captures[1]["reason"] == "clap" and captures[1]["frames"] > 20
    (results,) = [m for m in messages if m["type"] == "results"]
    labels = [r["label"] for r in results["results"]]
    assert len(labels) == 5 and labels[0] == "a16", labels


@pytest.fixture(scope="module")
def bandai_server(
    shared_data: Path, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[LiveServer]:
    """A server over the 224 Bandai-Namco dataset-2 clips, labelled by ``content``."""
    bandai = shared_data / "bandai-namco"
    files = sorted((bandai / "dataset-2" / "data").glob("*.bvh"))
    assert len(files) == 224
    root = Path(tmp_path_factory.mktemp("bandai-server"))
    labels = read_labels(bandai / "labels.csv", "content")
    build_index(files, root / "index", labels=labels, progress=False)
    server = start_server(make_settings(root, root / "index"), bandai)
    yield server
    stop_server(server)


LOCOMOTION = {"walk", "walk-turn-left", "walk-turn-right", "run"}


def _streamed_top_labels(server: LiveServer, query: Path) -> list[str] | None:
    """Replay one recording through the bridge, clapped around; the results' labels (None
    when the capture got no results: the closing clap was not recognised)."""
    cmd = [
        sys.executable,
        str(PROJECT_ROOT / "examples" / "kinect_bridge.py"),
        str(query),
        "--url",
        f"{server.ws_url}/v1/stream",
        "--api-key",
        server.keys["search"],
        "--clap-around",
        "--until-results",
        "--k",
        "5",
        "--speed",
        "4",
        "--timeout",
        "20",
    ]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert run.returncode in (0, 1), run.stderr  # 1: no results before the timeout
    messages = [json.loads(line) for line in run.stdout.splitlines() if line.strip()]
    results = [m for m in messages if m["type"] == "results"]
    assert len(results) == (run.returncode == 0)
    return [r["label"] for r in results[0]["results"]] if results else None


@pytest.mark.data
def test_real_kinect_walks_streamed_live_find_walks(
    bandai_server: LiveServer, shared_data: Path
) -> None:
    """Issue 13: every UTKinect walk, its rows as unevenly timed as recorded, clapped around.

    Measured 2026-12-22 (docs/retrieval.md): 5 of the 10 find ``walk`` first, 7 a locomotion
    class; s02_e01 and s04_e01 get no results (the closing clap is not recognised) and s01_e02,
    1.2 s of walking between two still pauses, finds hand raises."""
    segments = shared_data / "utkinect-action3d" / "segments"
    walks = sorted(segments.glob("s0[1-5]_e0[12]_walk.jsonl"))
    assert len(walks) == 10
    tops = {w.name: _streamed_top_labels(bandai_server, w) for w in walks}
    firsts = {name: labels[0] if labels else None for name, labels in tops.items()}
    print("\n" + json.dumps(firsts, indent=1))
    assert sum(label == "walk" for label in firsts.values()) >= 5, firsts
    assert sum(label in LOCOMOTION for label in firsts.values()) >= 7, firsts
