"""Statistics measured on Kinect recordings."""

from __future__ import annotations

import numpy as np

from motion import skeleton
from worker.correction.stats import Recording, measure


def _still(n: int = 30) -> np.ndarray:
    return np.broadcast_to(skeleton.rest_pose() / 100.0 + [0, 0, 2.5], (n, 20, 3)).copy()


def test_a_still_pose_has_no_jitter_and_no_bone_variation() -> None:
    pos = _still()
    stats = measure([Recording(pos, np.full((30, 20), 2, np.int8), 30.0)])
    assert stats["jitter_cm"]["median"] == 0.0
    assert stats["bone_length_std_cm"] == 0.0
    assert stats["tracking_fraction"]["tracked"] == 1.0


def test_zero_frames_states_and_jitter_are_counted() -> None:
    rng = np.random.default_rng(0)
    pos = _still(40) + rng.normal(0, 0.01, (40, 20, 3))
    states = np.full((40, 20), 2, np.int8)
    states[:, 3] = 1
    pos[10:14] = 0.0
    states[10:14] = 0
    stats = measure([Recording(pos, states, 30.0)])
    assert stats["zero_frame_fraction"] == 0.1
    assert stats["inferred_fraction_per_joint"]["Head"] == 1.0
    assert stats["tracking_fraction"]["inferred"] == 0.05
    # Second difference of white noise of 1 cm per axis: about sqrt(6 * 3) cm in norm.
    assert 2.5 < stats["jitter_cm"]["median"] < 5.5
