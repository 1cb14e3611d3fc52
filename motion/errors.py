"""The domain core's errors, one tree under MotionError; the server maps each class to a status."""

from __future__ import annotations

from pathlib import Path

from mocap_common.errors import DomainError


class MotionError(DomainError):
    """Base class of every error the domain core raises on purpose."""


class MotionFormatError(MotionError):
    """A file that cannot be read as the format it claims to be.

    Parameters
    ----------
    reason : str
        What is wrong, in words a user can act on.
    file : str or Path, optional
        The file (or a name for an in-memory source such as an upload).
    line : int, optional
        1-based line number where the problem was found.
    """

    def __init__(self, reason: str, *, file: str | Path | None = None, line: int | None = None):
        self.reason = reason
        self.file = str(file) if file is not None else None
        self.line = line
        super().__init__(self.__str__())

    def __str__(self) -> str:
        where = self.file or "<input>"
        if self.line is not None:
            where = f"{where}:{self.line}"
        return f"{where}: {self.reason}"


class LimitExceededError(MotionFormatError):
    """An input that is larger than a configured limit (size, joints, frames, nesting)."""


class SkeletonMappingError(MotionError):
    """A source skeleton that cannot be mapped onto the common 20-joint skeleton."""

    def __init__(self, reason: str, *, missing: list[str] | None = None):
        self.reason = reason
        self.missing = list(missing or [])
        detail = reason
        if self.missing:
            detail = f"{reason}; missing joints: {', '.join(self.missing)}"
        super().__init__(detail)


class NormalisationError(MotionError):
    """A motion that cannot be normalised (for example: no valid frame at all)."""
