"""Every error class has a kind by the naming rule and an HTTP status chosen by its class."""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Iterator
from pathlib import Path

import pytest

from indexer.errors import BundleLockedError, ClipNotFoundError
from mocap_common.errors import LEGACY_KINDS, DomainError
from motion.errors import LimitExceededError, MotionError, MotionFormatError
from service.errors import InternalError, error_body, status_for, status_of
from worker.jobs.errors import JobError

PACKAGES = ("motion", "mocap_common", "mocap_db", "indexer", "worker", "service", "schemas")

# Deciding a new error class's status is part of adding it: this table must name it.
EXPECTED_STATUS = {
    "Bundle": 503,
    "BundleLocked": 503,
    "CatalogFormat": 422,
    "ClipNotFound": 404,
    "CorruptBundle": 503,
    "DuplicateClip": 409,
    "Library": 422,
    "QueryTooShort": 422,
    # partial-body search (indexer/body.py): a bad ``body`` is malformed input
    "Body": 422,
    "UnknownBodyPart": 422,
    "UnknownJoint": 422,
    "BodyWeight": 422,
    "EmptyBody": 422,
    "BodyMethod": 422,
    "SubsequenceMethod": 422,
    "TooShort": 422,
    "LimitExceeded": 413,
    "Motion": 422,
    "MotionFormat": 422,
    "Normalisation": 422,
    "SkeletonMapping": 422,
    "BadRequest": 400,
    "Forbidden": 403,
    "HTTPStatus": 400,
    "Internal": 500,
    "InvalidRequest": 422,
    "MethodNotAllowed": 405,
    "ModelUpload": 422,
    "NotFound": 404,
    "NotReady": 503,
    "PayloadTooLarge": 413,
    "RateLimited": 429,
    "Service": 400,
    "TooFewExamples": 422,
    "SubsequenceVariants": 422,  # POST /v1/search/variants trains on whole clips
    "Unauthorised": 401,
    "UnsupportedMediaType": 415,
    "CorrectionModel": 422,
    "Pairs": 422,
    "PairFrameCount": 422,
    "PairJointCount": 422,
    "PairValue": 422,
    "NoiseFamily": 422,
    "BatchTooLarge": 413,
    "IdempotencyConflict": 409,
    "InvalidCursor": 422,
    "InvalidJobParameters": 422,
    "Job": 500,
    "JobCancelled": 500,  # worker-side: stops a running task, never sent to a client
    "JobNotCancellable": 409,
    "JobNotFinished": 409,
    "JobNotFound": 404,
    "JobResultUnavailable": 410,
    "LeaseLost": 500,  # worker-side
    "PermanentTask": 500,  # worker-side
    "TaskTimeLimit": 500,  # worker-side
    "UnknownJobKind": 404,
    "ClipTooShort": 422,
    "ModelFile": 422,
    "SkeletonMismatch": 422,
    "Synthesis": 422,
    "TooFewClips": 422,
    "UnsupportedSkeleton": 422,
}


def _subclasses(cls: type) -> Iterator[type]:
    for sub in cls.__subclasses__():
        yield sub
        yield from _subclasses(sub)


def all_error_classes() -> list[type[DomainError]]:
    for name in PACKAGES:
        package = importlib.import_module(name)
        for info in pkgutil.walk_packages(package.__path__, f"{name}."):
            if ".migrations." not in info.name and not info.name.endswith("__main__"):
                importlib.import_module(info.name)
    return [c for c in _subclasses(DomainError) if c.__module__.split(".")[0] in PACKAGES]


def test_every_error_class_has_a_decided_status() -> None:
    classes = all_error_classes()
    assert len(classes) >= len(EXPECTED_STATUS)
    found = {c.kind: status_for(c) for c in classes}
    assert found == EXPECTED_STATUS
    assert len({c.kind for c in classes}) == len(classes), "two classes share a kind"


def test_the_kind_is_the_class_name_without_error() -> None:
    for cls in all_error_classes():
        assert cls.kind == cls.__name__.removesuffix("Error")


def test_the_status_comes_from_the_nearest_listed_ancestor() -> None:
    class NewFormatError(MotionFormatError):
        pass

    class NewLimitError(LimitExceededError):
        pass

    assert status_for(NewFormatError) == 422 and NewFormatError.kind == "NewFormat"
    assert status_for(NewLimitError) == 413
    assert status_for(ValueError) == 500
    assert status_of(ValueError("boom")) == (500, InternalError.kind)
    assert status_of(ClipNotFoundError(3)) == (404, "ClipNotFound")
    lock = BundleLockedError(Path("x.lock"), timeout=1, holder=None)
    assert status_of(lock) == (503, "BundleLocked")
    assert status_of(JobError("x")) == (500, InternalError.kind)  # worker-side only
    assert status_of(MotionError("x")) == (422, "Motion")


@pytest.mark.parametrize(("kind", "legacy"), sorted(LEGACY_KINDS.items()))
def test_renamed_kinds_carry_their_old_string(kind: str, legacy: str) -> None:
    assert error_body(kind, "d") == {"error": kind, "detail": "d", "legacy_error": legacy}


def test_kinds_that_kept_their_string_have_no_legacy_field() -> None:
    assert error_body("LimitExceeded", "d") == {"error": "LimitExceeded", "detail": "d"}
