"""Fixtures of the posture-correction tests: simulated pairs from generated sample motions."""

from __future__ import annotations

import numpy as np
import pytest

from motion.mapping import map_to_common
from motion.normalise import normalise
from motion.pipeline import to_points
from motion.sample_data import generate_clip
from worker.correction.model import CorrectionModel
from worker.correction.simulator import Camera, SimulatedRecording, simulate
from worker.correction.training import train_model


def clean_sample(label: str, seed: int) -> tuple[np.ndarray, float]:
    """A generated clip's common-skeleton positions (Y-up cm, floor at 0) and its fps."""
    clip = generate_clip(label, np.random.default_rng(seed))
    norm = normalise(map_to_common(to_points(clip)), mode="clip")
    world = norm.world_positions.copy()
    world[..., 1] += norm.transform.origin[0, 1]
    world[..., 1] -= world[..., 1].min()
    return world, float(clip.fps)


def sample_pairs(
    labels: tuple[str, ...], cameras: tuple[Camera, ...], seed: int
) -> list[SimulatedRecording]:
    out = []
    for i, label in enumerate(labels):
        clean, fps = clean_sample(label, seed + i)
        for k, camera in enumerate(cameras):
            out.append(simulate(clean, fps=fps, camera=camera, seed=seed + 10 * i + k, name=label))
    return out


TRAIN_LABELS = ("wave", "punch", "clap", "squat", "walk", "kick")
TRAIN_CAMERAS = (Camera(2.5, 0.8, 0.0), Camera(2.5, 0.8, 40.0))


@pytest.fixture(scope="session")
def train_pairs() -> list[SimulatedRecording]:
    return sample_pairs(TRAIN_LABELS, TRAIN_CAMERAS, seed=1)


@pytest.fixture(scope="session")
def small_model(train_pairs: list[SimulatedRecording]) -> CorrectionModel:
    """A small model fitted on generated motions (fast; not for accuracy claims)."""
    return train_model(train_pairs, n_inducing=16, n_hyper=40, seed=0)
