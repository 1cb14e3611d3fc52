"""Typed errors of posture correction (part of the :class:`~motion.errors.MotionError` tree)."""

from __future__ import annotations

from motion.errors import MotionError, MotionFormatError


class CorrectionModelError(MotionError):
    """A model file that is missing, of another kind or version, or damaged."""


class PairsError(MotionFormatError):
    """A folder of paired recordings that is incomplete or inconsistent (file and line given)."""
