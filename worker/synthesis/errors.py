"""Typed errors of variation synthesis (all :class:`~motion.errors.MotionError`, exit code 2)."""

from __future__ import annotations

from pathlib import Path

from motion.errors import MotionError


class SynthesisError(MotionError):
    """Base of the synthesis errors; carries the file concerned when there is one.

    Parameters
    ----------
    reason : str
    file : str or Path, optional
    """

    def __init__(self, reason: str, *, file: str | Path | None = None) -> None:
        self.reason = reason
        self.file = str(file) if file is not None else None
        super().__init__(self.__str__())

    def __str__(self) -> str:
        return f"{self.file}: {self.reason}" if self.file else self.reason


class TooFewClipsError(SynthesisError):
    """Fewer than two training clips."""


class ClipTooShortError(SynthesisError):
    """A training clip with too few frames for the second-order model."""


class SkeletonMismatchError(SynthesisError):
    """Training clips on different skeletons (names, hierarchy or bone lengths differ)."""


class UnsupportedSkeletonError(SynthesisError):
    """A skeleton the synthesis cannot drive (no position channels on the pelvis, ...)."""


class ModelFileError(SynthesisError):
    """A model file that is missing, corrupt, or of another format or version."""
