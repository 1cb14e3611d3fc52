"""read_motion / detect_format: choosing the reader by extension or by content."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from motion.clip import BvhClip, PointMotion
from motion.errors import LimitExceededError, MotionFormatError
from motion.formats import FORMATS, Source, detect_format, read_motion, sniff_format
from motion.limits import ReadLimits

BVH = b"""HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  End Site
  {
    OFFSET 0 10 0
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 90 0 0 0 0
1 90 0 0 0 10
"""

TRC_STANDARD = (
    b"PathFileType\t4\t(X/Y/Z)\tx.trc\n"
    b"DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n"
    b"60\t60\t2\t1\tmm\n"
    b"Frame#\tTime\tHead\n"
    b"\t\tX1\tY1\tZ1\n"
    b"\n"
    b"1\t0\t1\t2\t3\n"
    b"2\t0.0167\t1\t2\t3\n"
)
TRC_REDUCED = b"Frame# Time A\nX1 Y1 Z1\n1 0 1 2 3\n2 0.0167 1 2 3\n"
JSONL = (json.dumps({"timestamp": 0.0, "joints": [[0.0, 1.0, 2.0]] * 20}) + "\n").encode()
MSR = b"".join(b"0.1 0.2 2.5 1.0\n" for _ in range(20))

SAMPLES: dict[str, bytes] = {
    "bvh": BVH,
    "trc": TRC_STANDARD,
    "kinect-jsonl": JSONL,
    "msr-action3d": MSR,
}
SUFFIX = {"bvh": ".bvh", "trc": ".trc", "kinect-jsonl": ".jsonl", "msr-action3d": ".txt"}


def test_formats_are_the_five_known() -> None:
    assert set(FORMATS) == {"bvh", "trc", "kinect-jsonl", "msr-action3d", "asf-amc"}


@pytest.mark.parametrize("fmt", list(SAMPLES))
def test_by_extension(tmp_path: Path, fmt: str) -> None:
    path = tmp_path / f"clip{SUFFIX[fmt]}"
    path.write_bytes(SAMPLES[fmt])
    assert detect_format(path) == fmt
    motion = read_motion(path)
    assert isinstance(motion, BvhClip if fmt == "bvh" else PointMotion)
    assert motion.n_frames == (1 if fmt in ("kinect-jsonl", "msr-action3d") else 2)


@pytest.mark.parametrize("fmt", list(SAMPLES))
def test_by_content_of_unnamed_bytes(fmt: str) -> None:
    assert detect_format(SAMPLES[fmt]) == fmt
    assert isinstance(read_motion(SAMPLES[fmt]), BvhClip if fmt == "bvh" else PointMotion)


@pytest.mark.parametrize("fmt", list(SAMPLES))
def test_by_content_of_a_path_without_extension(tmp_path: Path, fmt: str) -> None:
    path = tmp_path / "recording"
    path.write_bytes(SAMPLES[fmt])
    assert detect_format(path) == fmt


def test_ndjson_and_upper_case_extensions(tmp_path: Path) -> None:
    assert detect_format(JSONL, name="a.ndjson") == "kinect-jsonl"
    assert detect_format(BVH, name="A.BVH") == "bvh"
    path = tmp_path / "CLIP.TRC"
    path.write_bytes(TRC_STANDARD)
    assert detect_format(path) == "trc"


def test_upload_name_gives_the_extension() -> None:
    motion = read_motion(TRC_REDUCED, name="take.trc")
    assert isinstance(motion, PointMotion)
    assert motion.names == ["A"]


def test_extension_wins_over_content() -> None:
    with pytest.raises(MotionFormatError) as info:
        read_motion(JSONL, name="clip.bvh")
    assert info.value.file == "clip.bvh"


def test_txt_is_sniffed_then_defaults_to_msr() -> None:
    assert detect_format(BVH, name="clip.txt") == "bvh"
    assert detect_format(b"garbage here\n", name="a01_s01_e01_skeleton3D.txt") == "msr-action3d"
    with pytest.raises(MotionFormatError, match="4 columns"):
        read_motion(b"garbage here\n", name="a01_s01_e01_skeleton3D.txt")


@pytest.mark.parametrize(
    ("text", "fmt"),
    [
        ("\n\n  HIERARCHY\n", "bvh"),
        ("# exported by X\n// note\nHIERARCHY\n", "bvh"),
        ("hierarchy\n", "bvh"),
        ("PathFileType 4 (X/Y/Z) a.trc\n", "trc"),
        ("Frame#\tTime\tA\n", "trc"),
        ('  {"format": "kinect-jsonl"}\n', "kinect-jsonl"),
        ("1 2 3 4\n", "msr-action3d"),
        ("-0.37 0.37 2.67 1.000000\n", "msr-action3d"),
        ("#!OML:ASF x.asf\n:FULLY-SPECIFIED\n:DEGREES\n", "asf-amc"),
        (":DEGREES\n1\n", "asf-amc"),
        (":version 1.10\n:name VICON\n", None),
        ("1 2 3\n", None),
        ("x y z c\n", None),
        ("", None),
    ],
)
def test_sniff_format(text: str, fmt: str | None) -> None:
    assert sniff_format(text) == fmt


@pytest.mark.parametrize(
    ("source", "name", "shown"),
    [
        (b"hello world\n", None, "<upload>"),
        (b"hello world\n", "notes.md", "notes.md"),
        (b"", "empty.dat", "empty.dat"),
    ],
)
def test_unknown_format_names_the_file(source: Source, name: str | None, shown: str) -> None:
    with pytest.raises(MotionFormatError, match="unknown motion format") as info:
        read_motion(source, name=name)
    assert info.value.file == shown


def test_unknown_format_of_a_path_names_the_path(tmp_path: Path) -> None:
    path = tmp_path / "notes"
    path.write_text("hello\n")
    with pytest.raises(MotionFormatError) as info:
        detect_format(path)
    assert info.value.file == str(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(MotionFormatError, match="cannot read"):
        read_motion(tmp_path / "absent")


def test_explicit_fmt_skips_detection() -> None:
    motion = read_motion(TRC_REDUCED, name="weird.bin", fmt="trc")
    assert isinstance(motion, PointMotion)
    with pytest.raises(MotionFormatError, match="unknown format 'fbx'") as info:
        read_motion(TRC_REDUCED, name="weird.bin", fmt="fbx")
    assert info.value.file == "weird.bin"


def test_limits_reach_the_reader() -> None:
    with pytest.raises(LimitExceededError):
        read_motion(MSR * 3, limits=ReadLimits(max_frames=2))
