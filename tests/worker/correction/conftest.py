"""Fixtures of the posture-correction tests: simulated pairs from generated sample motions."""

from __future__ import annotations

import pytest

from tests.support.correction import TRAIN_CAMERAS, TRAIN_LABELS, sample_pairs
from worker.correction.model import CorrectionModel
from worker.correction.simulator import SimulatedRecording
from worker.correction.training import train_model


@pytest.fixture(scope="session")
def train_pairs() -> list[SimulatedRecording]:
    return sample_pairs(TRAIN_LABELS, TRAIN_CAMERAS, seed=1)


@pytest.fixture(scope="session")
def small_model(train_pairs: list[SimulatedRecording]) -> CorrectionModel:
    """A small model fitted on generated motions (fast; not for accuracy claims)."""
    return train_model(train_pairs, n_inducing=16, n_hyper=40, seed=0, data_term="mixture")
