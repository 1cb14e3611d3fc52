"""Typed errors of posture correction (part of the :class:`~motion.errors.MotionError` tree)."""

from __future__ import annotations

from motion.errors import MotionError, MotionFormatError


class CorrectionModelError(MotionError):
    """A model file that is missing, of another kind or version, or damaged."""


class PairsError(MotionFormatError):
    """A folder of paired recordings that is incomplete or inconsistent (file and line given)."""


class PairFrameCountError(PairsError):
    """The Kinect recording and its ground truth have different numbers of frames."""


class PairJointCountError(PairsError):
    """A pair file that is not on the 20 Kinect v1 joints (or whose two files differ)."""


class PairValueError(PairsError):
    """A pair with values that cannot be scored: NaN or infinite coordinates, or a ground truth
    with missing joints (all-zero, or a tracking state other than tracked)."""


class NoiseFamilyError(MotionError):
    """An unknown noise family, or ``--simulate`` weights that cannot be used."""
