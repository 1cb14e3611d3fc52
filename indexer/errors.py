"""The indexer's errors, all in the domain core's :class:`~motion.errors.MotionError` tree.

The server chooses each one's HTTP status by class (``service/errors.py``); ``kind`` is the class
name without ``Error`` (:mod:`mocap_common.errors`).
"""

from __future__ import annotations

from pathlib import Path

from motion.errors import MotionError, MotionFormatError


class LibraryError(MotionFormatError):
    """A labels table or folder that cannot give a labelled library (missing column or file)."""


class QueryTooShortError(MotionError):
    """A query with too few frames for a descriptor."""


class TooShortError(MotionError):
    """A motion with fewer than two frames has no TSR slice."""


class CatalogFormatError(MotionError):
    """Bytes that are not a catalog of this schema (the bundle reports it as a corrupt file)."""


class BundleError(MotionError):
    """A problem with an index bundle (base class of the bundle's errors).

    Parameters
    ----------
    reason : str
        What is wrong, in words a user can act on.
    path : str or Path, optional
        The bundle, or the file in it, concerned.
    """

    def __init__(self, reason: str, *, path: str | Path | None = None) -> None:
        self.reason = reason
        self.path = str(path) if path is not None else None
        super().__init__(self.__str__())

    def __str__(self) -> str:
        return f"{self.path}: {self.reason}" if self.path else self.reason


class CorruptBundleError(BundleError):
    """A bundle that is damaged, incomplete or of another format; it is refused, never served.

    Parameters
    ----------
    reason : str
    bundle : Path
        The bundle directory.
    file : str
        The file in the bundle that shows the problem (e.g. ``"vectors.faiss"``).
    """

    def __init__(self, reason: str, *, bundle: str | Path, file: str) -> None:
        self.bundle = str(bundle)
        self.file = file
        super().__init__(f"{reason}; the bundle is refused", path=Path(bundle) / file)


class DuplicateClipError(BundleError):
    """A clip whose content hash is already in the bundle.

    Attributes
    ----------
    content_hash : str
    existing_id : int
        Id of the clip already holding that hash.
    """

    def __init__(self, content_hash: str, *, existing_id: int, source_path: str) -> None:
        self.content_hash = content_hash
        self.existing_id = existing_id
        super().__init__(
            f"same content (sha256 {content_hash[:12]}…) as clip {existing_id}; not added",
            path=source_path,
        )


class BundleLockedError(BundleError):
    """Another writer holds the bundle's lock beyond the timeout.

    Attributes
    ----------
    timeout : float
        Seconds waited.
    holder : int or None
        Process id recorded by the holder, when readable.
    """

    def __init__(self, lock_path: Path, *, timeout: float, holder: int | None) -> None:
        self.timeout = timeout
        self.holder = holder
        who = f"process {holder}" if holder is not None else "another process"
        super().__init__(
            f"{who} is writing this bundle; gave up after {timeout:g} s", path=lock_path
        )


class ClipNotFoundError(BundleError):
    """A clip id that the bundle does not hold."""

    def __init__(self, clip_id: int, *, bundle: str | Path | None = None) -> None:
        self.clip_id = clip_id
        super().__init__(f"no clip with id {clip_id}", path=bundle)
