"""Training sets on one skeleton, from the generated sample motions (no real data)."""

from __future__ import annotations

import pytest

from motion.clip import BvhClip
from worker.synthesis.sample_set import same_skeleton_clips


@pytest.fixture(scope="session")
def walk_clips() -> list[BvhClip]:
    return same_skeleton_clips("walk", 4, seed=3)
