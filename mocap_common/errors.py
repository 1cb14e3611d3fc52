"""The root of every error the project raises on purpose, and the rule that names it on the wire.

An error's ``kind`` is its class name without the ``Error`` suffix: ``LimitExceededError`` is
``LimitExceeded``, ``MotionFormatError`` is ``MotionFormat``. The kind is what the HTTP body's
``error`` field, the websocket's error message and the CLI's ``error (Kind)`` show. Kinds that
read differently before this rule (release 0.1) are listed in :data:`LEGACY_KINDS`; the server
sends the old string beside the new one for one release.
"""

from __future__ import annotations

from typing import Any, ClassVar


def kind_of(cls: type[BaseException]) -> str:
    """The wire name of an error class: its name without the ``Error`` suffix."""
    return cls.__name__.removesuffix("Error") or cls.__name__


class DomainError(Exception):
    """Base of the domain core's, the indexer's, the workers' and the server's own errors."""

    kind: ClassVar[str] = "Domain"

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.kind = kind_of(cls)


LEGACY_KINDS: dict[str, str] = {
    "MotionFormat": "MotionFormatError",
    "SkeletonMapping": "SkeletonMappingError",
    "Normalisation": "NormalisationError",
    "Motion": "MotionError",
    "Bundle": "BundleError",
    "Library": "LibraryError",
    "Synthesis": "SynthesisError",
    "ModelFile": "ModelFileError",
    "CorrectionModel": "CorrectionModelError",
    "Pairs": "PairsError",
    "Job": "JobError",
    "PermanentTask": "PermanentTaskError",
    "Service": "ServiceError",
    "InvalidRequest": "ValidationError",
    "Internal": "InternalError",
    "HTTPStatus": "HTTPError",
}
"""New kind → the string release 0.1 sent for it (only the kinds whose string changed)."""
