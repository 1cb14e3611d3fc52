"""Per-frame feature vectors for retrieval, from normalised motions (SPEC §1: R^60 per frame)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from motion import skeleton
from motion.normalise import NormalisedMotion
from motion.reliability import joint_weights

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FrameFeatures:
    """How a normalised motion becomes one vector per frame.

    Attributes
    ----------
    root_velocity : bool
        Append the root's velocity (3 dims, clip-mode motions only) to the 60 joint coordinates.
    velocity_seconds : float
        The velocity (cm/s) is multiplied by this many seconds, so that it weighs like a
        displacement in cm next to the joint positions.
    """

    root_velocity: bool = True
    velocity_seconds: float = 0.1

    @property
    def n_features(self) -> int:
        return 63 if self.root_velocity else 60

    def __call__(self, motion: NormalisedMotion) -> FloatArray:
        """Feature vectors of shape (n_frames, n_features)."""
        flat = motion.positions.reshape(motion.n_frames, -1)
        if not self.root_velocity:
            return np.ascontiguousarray(flat, dtype=np.float64)
        velocity = motion.root_velocity() * self.velocity_seconds
        return np.ascontiguousarray(np.concatenate([flat, velocity], axis=1), dtype=np.float64)

    def weights(self, motion: NormalisedMotion) -> FloatArray:
        """Reliability of every feature (:func:`motion.reliability.joint_weights`).

        A joint's three coordinates share its weight; the root velocity takes the root's.

        Returns
        -------
        ndarray of shape (n_frames, n_features), values in [0, 1]
        """
        joints = joint_weights(motion.tracking, motion.filled)
        per_coordinate = np.repeat(joints, 3, axis=1)
        if not self.root_velocity:
            return np.ascontiguousarray(per_coordinate)
        root = np.repeat(joints[:, skeleton.ROOT : skeleton.ROOT + 1], 3, axis=1)
        return np.ascontiguousarray(np.concatenate([per_coordinate, root], axis=1))
