"""Request and response bodies of the HTTP API (``/v1``), as pydantic models.

The OpenAPI schema the server publishes is generated from these models, so each carries an
example. Kinect frames in request bodies use the wire format of :mod:`schemas.kinect`.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from indexer.methods import Method
from motion.limits import MAX_FPS, MIN_FPS
from schemas.kinect import KinectFrame

Scope = Literal["search", "ingest", "jobs", "admin"]
SCOPES: tuple[Scope, ...] = ("search", "ingest", "jobs", "admin")


class ErrorBody(BaseModel):
    """Every error response: the kind of problem and what exactly went wrong."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "error": "MotionFormat",
                    "detail": "query.bvh:12: expected 'ROOT'",
                    "legacy_error": "MotionFormatError",
                },
            ]
        }
    )

    error: str = Field(
        description="The error kind: the error class's name without 'Error', e.g. MotionFormat, "
        "LimitExceeded"
    )
    detail: Any = Field(description="What is wrong, in words a user can act on")
    legacy_error: str | None = Field(
        default=None,
        description="The kind's string in release 0.1, where it differs (kept for one release)",
    )


class ClipOut(BaseModel):
    """One clip of the library."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "id": 12,
                    "label": "walk",
                    "tags": ["sample"],
                    "source_path": "var/sample/walk_03.bvh",
                    "content_hash": "9f2c…",
                    "skeleton": "unreal",
                    "fps": 30.0,
                    "frames": 90,
                    "duration_s": 3.0,
                    "added": "2026-12-12T10:00:00Z",
                }
            ]
        }
    )

    id: int
    label: str | None
    tags: list[str]
    source_path: str
    content_hash: str
    skeleton: str
    fps: float
    frames: int
    duration_s: float
    added: datetime


class ClipPage(BaseModel):
    """A page of clips in id order."""

    items: list[ClipOut]
    total: int = Field(description="Clips matching the filters, over all pages")
    offset: int
    limit: int


class HitOut(BaseModel):
    """One search result; ``score`` is a distance: lower is more similar."""

    rank: int
    id: int
    score: float
    label: str | None
    tags: list[str]
    source_path: str
    duration_s: float
    start_s: float | None = Field(
        None,
        description="Subsequence search: where the matching stretch begins (s, from the "
        "clip's first frame); null for whole-clip ranking",
    )
    end_s: float | None = Field(None, description="Subsequence search: where the stretch ends")


class SearchResponse(BaseModel):
    """Ranked results and where the time went (milliseconds)."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "method": "embed+band-dtw",
                    "k": 2,
                    "query": {"name": "wave.bvh", "frames": 96, "fps": 30.0},
                    "results": [
                        {
                            "rank": 1,
                            "id": 40,
                            "score": 0.21,
                            "label": "wave",
                            "tags": [],
                            "source_path": "var/sample/wave_02.bvh",
                            "duration_s": 3.1,
                        }
                    ],
                    "timings_ms": {"read_ms": 4.1, "encode_ms": 1.2, "total_ms": 9.8},
                }
            ]
        }
    )

    method: str
    k: int
    query: dict[str, Any]
    results: list[HitOut]
    timings_ms: dict[str, float]


class ClipFilterIn(BaseModel):
    """Metadata criteria; a clip must meet every one that is set."""

    # strict: JSON's false is no duration, nor "0.5" a number.
    model_config = ConfigDict(extra="forbid", strict=True)

    label: Annotated[str | None, Field(max_length=200)] = None
    tags: Annotated[
        list[Annotated[str, Field(min_length=1, max_length=100)]] | None, Field(max_length=20)
    ] = None
    source_contains: Annotated[str | None, Field(max_length=500)] = None
    min_duration: Annotated[float | None, Field(ge=0, le=1e6)] = None
    max_duration: Annotated[float | None, Field(ge=0, le=1e6)] = None


BodyIn = (
    Annotated[str, Field(max_length=1000)]
    | Annotated[dict[Annotated[str, Field(max_length=64)], float], Field(max_length=32)]
)
"""A ``body`` field of a JSON request body (``POST /v1/search/variants``): a part's name,
``Joint=weight`` pairs, or an object of joint weights (:func:`indexer.body.parse_body`)."""


class FramesSearchRequest(BaseModel):
    """A search by a Kinect recording sent as JSON (the ``schemas/`` frame format)."""

    model_config = ConfigDict(
        extra="forbid",
        strict=True,
        json_schema_extra={
            "examples": [
                {
                    "fps": 30.0,
                    "k": 10,
                    "frames": [
                        {"timestamp": t, "joints": [[0.0, 1.0, 2.5]] * 20, "tracking": None}
                        for t in (0.0, 1 / 30)
                    ],
                }
            ]
        },
    )

    frames: list[KinectFrame] = Field(
        min_length=2, description="Kinect frames, in time order (a query compares frame pairs)"
    )
    fps: Annotated[float | None, Field(ge=MIN_FPS, le=MAX_FPS)] = None
    k: Annotated[int, Field(ge=1, le=1000)] = 20
    method: Method | None = Field(None, description="Ranking method")
    filters: ClipFilterIn | None = None
    body: (
        Annotated[str, Field(max_length=1000)]
        | Annotated[dict[Annotated[str, Field(max_length=64)], float], Field(max_length=32)]
        | None
    ) = Field(
        None,
        description=(
            "Match this part of the body only (docs/retrieval.md, partial-body search): a "
            "part's name (whole, upper, lower, arms, legs, left-arm, right-arm, left-leg, "
            "right-leg), `Joint=weight` pairs such as `HandRight=1,ElbowRight=0.5`, or an "
            "object of joint weights in [0, 1] (joints of the common skeleton, and "
            "`root_velocity`). Takes precedence over the `body` query parameter. A bad value "
            "is a 422 (`UnknownBodyPart`, `UnknownJoint`, `BodyWeight`, `EmptyBody`, "
            "`BodyMethod`)."
        ),
        examples=["arms", {"HandRight": 1.0, "ElbowRight": 0.5}],
    )
    subsequence: bool | None = Field(
        None,
        description=(
            "Search inside the clips: each hit is the best stretch of a clip, with `start_s` "
            "and `end_s` (docs/retrieval.md, subsequence search). Takes precedence over the "
            "`subsequence` query parameter; with a whole-clip method (`stpm`, "
            "`bag-of-codes`, `stpm+band-dtw`) a 422 `SubsequenceMethod`."
        ),
    )


class MotionOut(BaseModel):
    """A clip's normalised 20-joint motion, for viewers (centimetres, Y up, facing +Z)."""

    id: int
    fps: float
    joints: list[str]
    bones: list[list[int]] = Field(description="[parent, child] joint indices")
    frames: list[list[list[float]]] = Field(description="frames × 20 joints × [x, y, z]")


class IndexInfo(BaseModel):
    """What the loaded index bundle holds."""

    path: str
    clips: int
    method: dict[str, Any]
    created: str | None
    updated: str | None
    generation: int = Field(description="Incremented each time the server loads the bundle")


class AddClipsResponse(BaseModel):
    """What happened to each uploaded file."""

    added: list[ClipOut]
    duplicates: list[dict[str, Any]]
    skipped: list[dict[str, Any]]
    seconds: float


class RemoveClipsRequest(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    ids: list[Annotated[int, Field(ge=0)]] = Field(min_length=1, max_length=10_000)


class RemoveClipsResponse(BaseModel):
    removed: list[int]
    clips: int


class Health(BaseModel):
    status: Literal["ok"]


class Readiness(BaseModel):
    status: Literal["ready", "not ready"]
    checks: dict[str, str]
