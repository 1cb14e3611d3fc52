"""Joint weights from tracking states and interpolated joints."""

from __future__ import annotations

import numpy as np
import pytest

from motion.reliability import ABSENT_WEIGHT, ESTIMATED_WEIGHT, joint_weights


def test_measured_estimated_and_absent_joints_get_their_weights() -> None:
    tracking = np.array([[2, 1, 0], [2, 2, 2]], dtype=np.int8)
    filled = np.array([[False, False, False], [False, True, False]])
    weights = joint_weights(tracking, filled)
    assert weights.tolist() == [
        [1.0, ESTIMATED_WEIGHT, ABSENT_WEIGHT],
        [1.0, ABSENT_WEIGHT, 1.0],  # interpolated: absent, whatever the state says
    ]
    assert 0 < ABSENT_WEIGHT < ESTIMATED_WEIGHT < 1


def test_mismatched_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match="one shape"):
        joint_weights(np.full((3, 20), 2), np.zeros((2, 20), dtype=bool))
