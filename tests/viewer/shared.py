"""What the viewer and add-on tests share: one live server over a generated library (started by
the first of them in a session), and synthesis training clips."""

from __future__ import annotations

import contextlib
import subprocess
import sys
from pathlib import Path

import pytest

from indexer.library_build import build_index
from indexer.library_index import read_labels
from motion.clip import BvhClip
from motion.formats.bvh import write_bvh
from motion.sample_data import generate_library
from tests.support.servers import LiveServer, serving
from worker.synthesis.sample_set import same_skeleton_clips

TRAINING_FRAMES = 48
"""Frames of each synthesis training clip: training time barely depends on it, so keep it short."""


def sample_library(root: Path) -> tuple[Path, Path, Path]:
    """``mocap sample-data``'s generated clips (2 per class), an index bundle over them and a
    small posture-correction model (trained by ``mocap correction train`` while the index
    builds), so that the live page has corrected frames to draw."""
    lib = root / "lib"
    generate_library(lib, clips_per_class=2, seed=11)
    model = root / "correction.npz"
    training = subprocess.Popen(
        [
            sys.executable, "-m", "mocap_cli", "correction", "train",
            str(lib / "walk_00.bvh"), str(lib / "wave_00.bvh"),
            "--validation", str(lib / "walk_01.bvh"),
            "--model", str(model), "--n-inducing", "8", "--n-hyper", "20",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    labels = read_labels(lib / "labels.csv", "label")
    build_index([lib], root / "index", labels=labels, progress=False)
    _out, err = training.communicate(timeout=600)
    assert training.returncode == 0, err[-2000:]
    return lib, root / "index", model


def training_clips(out: Path, n: int = 2) -> list[Path]:
    """Short generated walks on one skeleton, as a synthesis job needs them."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, clip in enumerate(same_skeleton_clips("walk", n, 0)):
        short = BvhClip(
            joints=clip.joints, values=clip.values[:TRAINING_FRAMES], frame_time=clip.frame_time
        )
        paths.append(write_bvh(short, out / f"walk_{i:02d}.bvh"))
    return paths


_SERVERS: dict[str, LiveServer] = {}


def session_server(request: pytest.FixtureRequest, factory: pytest.TempPathFactory) -> LiveServer:
    """The session's server, with the embedded worker (synthesis jobs); stopped at its end."""
    if "live" not in _SERVERS:
        root = Path(factory.mktemp("viewer"))
        lib, index, model = sample_library(root)
        (root / "server").mkdir()
        stack = contextlib.ExitStack()
        _SERVERS["live"] = stack.enter_context(
            serving((lib, index), root / "server", local_worker=True, correction_model=model)
        )

        def stop() -> None:
            stack.close()
            _SERVERS.clear()

        request.session.config.add_cleanup(stop)
    return _SERVERS["live"]
