"""The pydantic wire models, the committed JSON Schema, and their agreement with the reader."""

from __future__ import annotations

import ast
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pydantic import ValidationError

from motion.clip import PointMotion
from motion.errors import MotionFormatError
from motion.formats.kinect_jsonl import format_kinect_jsonl, frames_from_records, read_kinect_jsonl
from motion.skeleton import JOINTS
from schemas import SCHEMA_PATH, KinectFrame, KinectRecording, frame_json_schema, schema_text
from schemas.kinect import export_schema

ROOT = Path(__file__).resolve().parents[2]
FRAME = {"timestamp": 0.5, "joints": [[0.1, 1.2, 2.3]] * 20}


def _frame(**change: Any) -> dict[str, Any]:
    return {**FRAME, **change}


def test_committed_schema_is_up_to_date() -> None:
    assert SCHEMA_PATH == ROOT / "schemas" / "kinect-frame.schema.json"
    assert SCHEMA_PATH.read_text(encoding="utf-8") == schema_text(), (
        "schemas/kinect-frame.schema.json is stale: run `python -m schemas`"
    )


def test_export_schema_writes_the_same_text(tmp_path: Path) -> None:
    path = export_schema(tmp_path / "s.json")
    assert path.read_text(encoding="utf-8") == SCHEMA_PATH.read_text(encoding="utf-8")


def test_schema_says_exactly_20_or_25_joints() -> None:
    schema = frame_json_schema()
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["additionalProperties"] is False
    assert schema["required"] == ["timestamp", "joints"]
    joints = schema["properties"]["joints"]
    assert "minItems" not in joints
    assert joints["oneOf"] == [{"minItems": 20, "maxItems": 20}, {"minItems": 25, "maxItems": 25}]
    assert joints["items"]["minItems"] == joints["items"]["maxItems"] == 3
    assert "KinectRecording" in schema["$defs"]


GOOD_FRAMES = [
    _frame(),
    _frame(timestamp=3),
    _frame(tracking=[0, 1, 2] * 6 + [2, 2]),
    _frame(tracking=None),
    _frame(joints=[[0, 0, 0]] * 25, tracking=[2] * 25),
]
BAD_FRAMES = [
    _frame(joints=[[0.0, 0.0, 0.0]] * 21),
    _frame(joints=[[0.0, 0.0]] * 20),
    _frame(joints=[[0.0, 0.0, "1"]] * 20),
    _frame(joints=[[0.0, 0.0, True]] * 20),
    _frame(joints=[[0.0, 0.0, None]] * 20),
    _frame(timestamp="0.5"),
    _frame(timestamp=True),
    _frame(tracking=[3] * 20),
    _frame(tracking=[True] * 20),
    _frame(tracking=[2.0] * 20),
    _frame(tracking=[2] * 25),
    _frame(extra=1),
    {"joints": FRAME["joints"]},
    {"timestamp": 0.0},
]


@pytest.mark.parametrize("record", GOOD_FRAMES)
def test_reader_and_model_accept_the_same_frames(record: dict[str, Any]) -> None:
    text = json.dumps(record)
    KinectFrame.model_validate_json(text)
    assert read_kinect_jsonl(text.encode()).n_frames == 1


@pytest.mark.parametrize("record", BAD_FRAMES)
def test_reader_and_model_reject_the_same_frames(record: dict[str, Any]) -> None:
    text = json.dumps(record)
    with pytest.raises(ValidationError):
        KinectFrame.model_validate_json(text)
    with pytest.raises(MotionFormatError):
        read_kinect_jsonl(text.encode())


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_both_reject_non_finite_numbers(literal: str) -> None:
    text = json.dumps(FRAME).replace("1.2", literal, 1)
    with pytest.raises(ValidationError):
        KinectFrame.model_validate_json(text)
    with pytest.raises(MotionFormatError):
        read_kinect_jsonl(text.encode())


GOOD_HEADERS = [
    {"format": "kinect-jsonl", "version": 1},
    {"format": "kinect-jsonl", "version": 1, "skeleton": "kinect_v1", "fps": 30},
    {"format": "kinect-jsonl", "version": 1, "skeleton": None, "fps": 29.97},
]
BAD_HEADERS = [
    {"format": "kinect-json", "version": 1},
    {"format": "kinect-jsonl"},
    {"format": "kinect-jsonl", "version": 2},
    {"format": "kinect-jsonl", "version": True},
    {"format": "kinect-jsonl", "version": 1.0},
    {"format": "kinect-jsonl", "version": 1, "skeleton": "kinect_v3"},
    {"format": "kinect-jsonl", "version": 1, "fps": 0},
    {"format": "kinect-jsonl", "version": 1, "fps": "30"},
    {"format": "kinect-jsonl", "version": 1, "device": "Kinect"},
]


@pytest.mark.parametrize("header", GOOD_HEADERS)
def test_reader_and_model_accept_the_same_headers(header: dict[str, Any]) -> None:
    KinectRecording.model_validate_json(json.dumps(header))
    frames_from_records([header, FRAME], name="body")


@pytest.mark.parametrize("header", BAD_HEADERS)
def test_reader_and_model_reject_the_same_headers(header: dict[str, Any]) -> None:
    with pytest.raises(ValidationError):
        KinectRecording.model_validate_json(json.dumps(header))
    with pytest.raises(MotionFormatError):
        frames_from_records([header, FRAME], name="body")


def test_writer_output_validates_against_the_models() -> None:
    rng = np.random.default_rng(3)
    motion = PointMotion(
        names=list(JOINTS),
        positions=rng.normal(size=(3, 20, 3)),
        fps=30.0,
        tracking=rng.integers(0, 3, size=(3, 20)).astype(np.int8),
        skeleton="kinect_v1",
        units="m",
    )
    header, *frames = format_kinect_jsonl(motion).splitlines()
    KinectRecording.model_validate_json(header)
    for line in frames:
        KinectFrame.model_validate_json(line)


def _readme_example() -> list[str]:
    readme = (ROOT / "schemas" / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Example", 1)[1]
    block = re.search(r"```json\n(.*?)```", section, re.DOTALL)
    assert block is not None
    return block.group(1).strip().splitlines()


def test_readme_example_reads() -> None:
    lines = _readme_example()
    motion = read_kinect_jsonl("\n".join(lines).encode())
    assert motion.n_frames == 2
    assert motion.fps == 30.0
    assert motion.tracking is not None
    assert motion.tracking[1, JOINTS.index("HandLeft")] == 1
    assert motion.tracking[1, JOINTS.index("FootLeft")] == 0
    KinectRecording.model_validate_json(lines[0])
    for line in lines[1:]:
        KinectFrame.model_validate_json(line)


def test_motion_does_not_import_schemas() -> None:
    for path in sorted((ROOT / "motion").rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                modules = [node.module or ""]
            else:
                continue
            for module in modules:
                top = module.split(".")[0]
                assert top != "schemas", f"{path} imports {module}"
