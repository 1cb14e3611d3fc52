"""Fixtures of the CLI tests: the console script in a subprocess, generated clips and pairs."""

from __future__ import annotations

import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from motion.clip import BvhClip
from tests.support.correction import sample_pairs as sample_pairs_of
from tests.support.correction import write_pairs as write_pairs_of
from tests.support.correction import write_recording as write_recording_of
from worker.correction.simulator import Camera, SimulatedRecording
from worker.synthesis.sample_set import same_skeleton_clips

Mocap = Callable[..., subprocess.CompletedProcess[str]]
SamplePairs = Callable[[tuple[str, ...], tuple[Camera, ...], int], list[SimulatedRecording]]
WriteRecording = Callable[[Path, np.ndarray, np.ndarray | None], None]
WritePairs = Callable[[Path, list[SimulatedRecording]], Path]


def _mocap(*args: str | Path) -> subprocess.CompletedProcess[str]:
    exe = shutil.which("mocap", path=str(Path(sys.executable).parent))
    command = [exe] if exe else [sys.executable, "-m", "mocap_cli"]
    return subprocess.run(
        [*command, *map(str, args)], capture_output=True, text=True, timeout=120, check=False
    )


@pytest.fixture(scope="session")
def mocap() -> Mocap:
    """``mocap(*args)`` runs the ``mocap`` console script for real, in a subprocess."""
    return _mocap


@pytest.fixture(scope="session")
def walk_clips() -> list[BvhClip]:
    """A training set on one skeleton, from the generated sample motions."""
    return same_skeleton_clips("walk", 4, seed=3)


@pytest.fixture(scope="session")
def sample_pairs() -> SamplePairs:
    """``sample_pairs(labels, cameras, seed)``: simulated Kinect/truth pairs of sample motions."""
    return sample_pairs_of


@pytest.fixture(scope="session")
def write_recording() -> WriteRecording:
    """``write_recording(path, positions, tracking)``: a Kinect JSON lines file at 30 fps."""
    return write_recording_of


@pytest.fixture(scope="session")
def write_pairs() -> WritePairs:
    """``write_pairs(folder, pairs)``: the ``pN.kinect.jsonl``/``pN.truth.jsonl`` files."""
    return write_pairs_of
