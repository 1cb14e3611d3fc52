"""Pydantic models of the Kinect JSON-lines wire format, and the export of its JSON Schema.

The reader in :mod:`motion.formats.kinect_jsonl` does not use these models (the domain core does
not depend on pydantic); the tests check that both accept and refuse the same records. The
format is described in ``schemas/README.md``.

Regenerate the committed schema with ``python -m schemas``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, FiniteFloat, field_validator, model_validator

SCHEMA_PATH = Path(__file__).with_name("kinect-frame.schema.json")
SCHEMA_ID = "https://mocap-service.invalid/schemas/kinect-frame.schema.json"

Point = Annotated[
    list[FiniteFloat],
    Field(min_length=3, max_length=3, description="[x, y, z] in metres, camera space"),
]
# strict int: ``true`` would otherwise pass as 1.
TrackingState = Annotated[int, Field(ge=0, le=2, strict=True)]

_JOINT_COUNTS = (20, 25)

FloorPlane = Annotated[
    list[FiniteFloat],
    Field(
        min_length=4,
        max_length=4,
        description=(
            "The Kinect SDK's floor clip plane [a, b, c, d]: a·x + b·y + c·z + d = 0 in camera "
            "space and metres, the normal (a, b, c) pointing up; all zero: no floor found"
        ),
    ),
]


def _exactly_20_or_25(array_schema: dict[str, Any]) -> None:
    # minItems 20 / maxItems 25 would admit 21-24 joints.
    array_schema.pop("minItems", None)
    array_schema.pop("maxItems", None)
    array_schema["oneOf"] = [{"minItems": n, "maxItems": n} for n in _JOINT_COUNTS]


def _joints_schema(schema: dict[str, Any]) -> None:
    _exactly_20_or_25(schema)


def _tracking_schema(schema: dict[str, Any]) -> None:
    for branch in schema.get("anyOf", []):
        if branch.get("type") == "array":
            _exactly_20_or_25(branch)


class KinectFrame(BaseModel):
    """One frame: a line of a Kinect JSON-lines recording."""

    model_config = ConfigDict(
        extra="forbid",
        strict=True,
        allow_inf_nan=False,
        title="KinectFrame",
        json_schema_extra={
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "$id": SCHEMA_ID,
        },
    )

    timestamp: FiniteFloat = Field(
        description="Seconds, on any origin; non-decreasing from frame to frame"
    )
    joints: list[Point] = Field(
        min_length=20,
        max_length=25,
        description="20 joints in Kinect v1 SDK order or 25 in Kinect v2 SDK order",
        json_schema_extra=_joints_schema,
    )
    tracking: list[TrackingState] | None = Field(
        default=None,
        description="Per joint: 0 not tracked, 1 inferred, 2 tracked; all 2 when absent",
        json_schema_extra=_tracking_schema,
    )
    floor: FloorPlane | None = Field(
        default=None, description="The floor clip plane at this frame, used to level the camera"
    )

    @model_validator(mode="after")
    def _counts(self) -> KinectFrame:
        if len(self.joints) not in _JOINT_COUNTS:
            raise ValueError(f"{len(self.joints)} joints, expected 20 or 25")
        if self.tracking is not None and len(self.tracking) != len(self.joints):
            raise ValueError(f"{len(self.tracking)} tracking states for {len(self.joints)} joints")
        return self


class KinectRecording(BaseModel):
    """The optional header: the first line of a recording."""

    model_config = ConfigDict(
        extra="forbid", strict=True, allow_inf_nan=False, title="KinectRecording"
    )

    format: Literal["kinect-jsonl"]
    version: Literal[1]
    skeleton: Literal["kinect_v1", "kinect_v2"] | None = Field(
        default=None, description="Fixes the joint count (20 or 25); by default the frames decide"
    )
    fps: FiniteFloat | None = Field(
        default=None, gt=0, description="Frames per second; by default 1 / median timestamp step"
    )
    floor: FloorPlane | None = Field(
        default=None,
        description="The floor clip plane of the recording (frames' own planes are then ignored)",
    )

    @field_validator("version", mode="before")
    @classmethod
    def _integer_version(cls, value: object) -> object:
        # Literal[1] alone lets ``true`` and ``1.0`` through.
        if type(value) is not int:
            raise ValueError("version must be the integer 1")
        return value


def frame_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of one frame line.

    The header line's schema rides along as ``$defs/KinectRecording``.
    """
    schema = KinectFrame.model_json_schema()
    schema["$defs"] = {"KinectRecording": KinectRecording.model_json_schema()}
    return schema


def schema_text() -> str:
    """The schema exactly as committed in ``schemas/kinect-frame.schema.json``."""
    return json.dumps(frame_json_schema(), indent=2, ensure_ascii=False) + "\n"


def export_schema(path: Path = SCHEMA_PATH) -> Path:
    """Write the frame schema to ``path`` and return the path."""
    path.write_text(schema_text(), encoding="utf-8")
    return path
