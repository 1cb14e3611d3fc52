"""How much each joint of each frame can be believed, for the methods that compare poses.

A joint enters a normalised motion in one of three ways, and this module turns them into one
weight per joint and frame in [0, 1]:

- **measured** (tracking state 2: a joint of the source skeleton, a tracked Kinect joint): 1;
- **estimated** (tracking state 1: a Kinect joint the SDK inferred, a joint the structural
  mapper derived, a joint centre estimated from markers): :data:`ESTIMATED_WEIGHT`;
- **absent** (tracking state 0, or a joint missing from the source and interpolated over time
  by normalisation): :data:`ABSENT_WEIGHT`.

Retrieval (:class:`indexer.sequences.SequenceEncoder`) reads the weights to project a pose onto
its PCA basis by weighted least squares, so that an unreliable joint is filled in from the
reliable ones instead of entering as noise. Posture correction has its own, richer reliability
(``worker/correction/reliability.py``), which reads the same tracking states.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

ESTIMATED_WEIGHT = 0.1
"""An inferred or derived joint is an estimate: it counts a tenth of a measurement.

Chosen on generated queries whose legs were snapped to the pelvis and marked inferred (top-1
0.96 at 0.1, 0.83 at 0.25, 0.67 at 0.5, 0.33 unweighted; 24 clips of 8 classes) and on MSR
Action3D cross-subject, where the choice barely matters (mAP 0.549–0.550 from 0.1 to 0.25, 0.546
at 0.5, 0.537 unweighted); see docs/retrieval.md. A derived joint loses little by it: it is
placed from its measured neighbours (a hand along the forearm), which still count in full.
"""

ABSENT_WEIGHT = 0.05
"""A joint that was not seen at all: its interpolated position is kept only as a weak hint."""


def joint_weights(
    tracking: NDArray[np.integer],
    filled: NDArray[np.bool_],
    *,
    estimated: float = ESTIMATED_WEIGHT,
    absent: float = ABSENT_WEIGHT,
) -> NDArray[np.float64]:
    """Weight of every joint in every frame.

    Parameters
    ----------
    tracking : ndarray of shape (n_frames, n_joints) of int
        Tracking states: 0 not tracked, 1 estimated (inferred or derived), 2 measured.
    filled : ndarray of shape (n_frames, n_joints) of bool
        Joints missing in the source that normalisation interpolated.
    estimated, absent : float
        Weights of estimated and absent joints (a measured joint weighs 1).

    Returns
    -------
    ndarray of shape (n_frames, n_joints), values in [0, 1]
    """
    states = np.asarray(tracking)
    if states.shape != np.shape(filled):
        raise ValueError(
            f"tracking {states.shape} and filled {np.shape(filled)} must have one shape"
        )
    weights = np.where(states >= 2, 1.0, np.where(states == 1, estimated, absent))
    weights[np.asarray(filled, dtype=bool)] = absent
    return np.asarray(weights, dtype=np.float64)
