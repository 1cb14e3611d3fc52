"""BVH reader and writer: accepted dialects, exact round trips and typed, located errors."""

from __future__ import annotations

import itertools
import re
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from motion.clip import BvhClip, BvhJoint
from motion.errors import LimitExceededError, MotionFormatError
from motion.formats import bvh as bvh_module
from motion.formats.bvh import format_bvh, read_bvh, write_bvh
from motion.limits import DEFAULT_LIMITS, ReadLimits

SIX = "Xposition Yposition Zposition Zrotation Xrotation Yrotation"

# The reference file. Line numbers, used by the error tests below:
#  1 HIERARCHY            8 OFFSET 0 10 0        15 }
#  2 ROOT Hips            9 CHANNELS 3 ...       16 MOTION
#  3 {                   10 End Site             17 Frames: 2
#  4 OFFSET 1 2 3        11 {                    18 Frame Time: 0.0333333
#  5 CHANNELS 6 ...      12 OFFSET 0 5 0         19 first frame
#  6 JOINT Spine         13 }                    20 second frame
#  7 {                   14 }
SAMPLE = f"""HIERARCHY
ROOT Hips
{{
\tOFFSET 1 2 3
\tCHANNELS 6 {SIX}
\tJOINT Spine
\t{{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tEnd Site
\t\t{{
\t\t\tOFFSET 0 5 0
\t\t}}
\t}}
}}
MOTION
Frames: 2
Frame Time: 0.0333333
1 2 3 10 20 30 1 2 3
4 5 6 40 50 60 4 5 6
"""

ROW_1 = "1 2 3 10 20 30 1 2 3"
ROW_2 = "4 5 6 40 50 60 4 5 6"


def floats(*values: float) -> np.ndarray:
    return np.array(values, dtype=np.float64)


SAMPLE_CLIP = BvhClip(
    joints=[
        BvhJoint("Hips", -1, floats(1, 2, 3), tuple(SIX.split())),
        BvhJoint(
            "Spine",
            0,
            floats(0, 10, 0),
            ("Zrotation", "Xrotation", "Yrotation"),
            end_site=floats(0, 5, 0),
        ),
    ],
    values=np.array([[1, 2, 3, 10, 20, 30, 1, 2, 3], [4, 5, 6, 40, 50, 60, 4, 5, 6]], dtype=float),
    frame_time=0.0333333,
)


def read_text(text: str, *, limits: ReadLimits = DEFAULT_LIMITS) -> BvhClip:
    return read_bvh(text.encode("utf-8"), name="case.bvh", limits=limits)


def read_error(data: str | bytes, *, limits: ReadLimits = DEFAULT_LIMITS) -> MotionFormatError:
    """The error ``read_bvh`` raises on ``data`` (any other exception fails the test)."""
    raw = data.encode("utf-8") if isinstance(data, str) else data
    with pytest.raises(MotionFormatError) as info:
        read_bvh(raw, name="case.bvh", limits=limits)
    return info.value


def assert_located(err: MotionFormatError, line: int) -> None:
    assert err.file == "case.bvh"
    assert err.line == line, f"expected line {line}: {err}"
    assert f"case.bvh:{line}:" in str(err)


def assert_same_floats(actual: np.ndarray, expected: np.ndarray) -> None:
    """Equal shape, dtype and bits (so 0.0 and -0.0 differ, and nothing is rounded)."""
    assert actual.dtype == np.float64
    np.testing.assert_array_equal(actual, expected)
    assert actual.shape == expected.shape
    assert actual.tobytes() == np.asarray(expected, dtype=np.float64).tobytes()


def assert_clips_identical(actual: BvhClip, expected: BvhClip) -> None:
    assert [j.name for j in actual.joints] == [j.name for j in expected.joints]
    for got, want in zip(actual.joints, expected.joints, strict=True):
        assert got.parent == want.parent, got.name
        assert got.channels == want.channels, got.name
        assert_same_floats(got.offset, want.offset)
        if want.end_site is None:
            assert got.end_site is None, got.name
        else:
            assert got.end_site is not None, got.name
            assert_same_floats(got.end_site, want.end_site)
    assert_same_floats(actual.values, expected.values)
    assert actual.frame_time == expected.frame_time


def replaced(old: str, new: str, text: str = SAMPLE) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


def line_of(text: str, needle: str) -> int:
    """1-based number of the first line containing ``needle``."""
    for number, line in enumerate(text.split("\n"), start=1):
        if needle in line:
            return number
    raise AssertionError(f"{needle!r} not in text")


def chain_bvh(n_joints: int) -> str:
    """A single chain: ROOT j1 > JOINT j2 > ... > JOINT jN, each with 3 rotation channels."""
    lines = ["HIERARCHY"]
    for i in range(1, n_joints + 1):
        lines += [f"{'ROOT' if i == 1 else 'JOINT'} j{i}", "{", "OFFSET 0 1 0"]
        lines.append("CHANNELS 3 Zrotation Xrotation Yrotation")
    lines += ["}"] * n_joints
    lines += ["MOTION", "Frames: 1", "Frame Time: 0.01", " ".join(["0"] * (3 * n_joints))]
    return "\n".join(lines) + "\n"


def flat_bvh(n_joints: int) -> str:
    """A root r0 with n_joints - 1 children c1..c(n-1), each with one rotation channel."""
    lines = ["HIERARCHY", "ROOT r0", "{", "OFFSET 0 0 0", "CHANNELS 1 Yrotation"]
    for i in range(1, n_joints):
        lines += [f"JOINT c{i}", "{", "OFFSET 1 0 0", "CHANNELS 1 Zrotation", "}"]
    lines += ["}", "MOTION", "Frames: 1", "Frame Time: 0.01", " ".join(["0"] * n_joints)]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- dialects


def test_reference_sample_reads_into_the_expected_clip() -> None:
    clip = read_text(SAMPLE)
    assert_clips_identical(clip, SAMPLE_CLIP)
    assert clip.n_frames == 2
    assert clip.joints[1].rotation_order == "ZXY"


def _mixed_whitespace(text: str) -> str:
    return text.replace(" ", " \t  ")


def _no_indentation(text: str) -> str:
    return "\n".join(line.strip() for line in text.split("\n"))


def _trailing_whitespace(text: str) -> str:
    return "\n".join(line + " \t " for line in text.split("\n"))


def _mixed_line_endings(text: str) -> str:
    parts = text.split("\n")
    endings = itertools.cycle(["\r\n", "\n", "\r"])
    return "".join(part + next(endings) for part in parts[:-1]) + parts[-1]


def _comments_and_blank_lines(text: str) -> str:
    text = "# exported by a test\n\n" + text
    text = replaced("ROOT Hips", "// the root\nROOT Hips  # hips", text)
    text = replaced("OFFSET 0 10 0", "OFFSET 0 10 0 // spine offset\n\n# a comment line", text)
    text = replaced("MOTION\n", "MOTION\n\n# header follows\n", text)
    text = replaced("Frame Time: 0.0333333\n", "Frame Time: 0.0333333 # 30 fps\n\n", text)
    text = replaced(ROW_1 + "\n", ROW_1 + " // first frame\n\n   \n# between frames\n", text)
    return text + "\n\n# trailing comment\n\n"


def _lower_case_keywords(text: str) -> str:
    for word in ("HIERARCHY", "ROOT", "OFFSET", "CHANNELS", "JOINT", "End Site", "MOTION"):
        text = text.replace(word, word.lower())
    text = text.replace("Frames:", "frames:").replace("Frame Time:", "FRAME TIME:")
    return re.sub(r"([XYZ])(position|rotation)", lambda m: m.group(0).lower(), text)


def _braces_on_keyword_lines(text: str) -> str:
    return (
        f"HIERARCHY\nROOT Hips {{\n OFFSET 1 2 3\n CHANNELS 6 {SIX}\n"
        " JOINT Spine { OFFSET 0 10 0\n CHANNELS 3 Zrotation Xrotation Yrotation\n"
        " End Site { OFFSET 0 5 0 }\n} }\n" + text[text.index("MOTION") :]
    )


@pytest.mark.parametrize(
    "transform",
    [
        pytest.param(lambda t: t.replace("\t", "    "), id="spaces-instead-of-tabs"),
        pytest.param(_mixed_whitespace, id="tabs-and-spaces-between-tokens"),
        pytest.param(_no_indentation, id="no-indentation"),
        pytest.param(_trailing_whitespace, id="trailing-whitespace"),
        pytest.param(lambda t: t.replace("\n", "\r\n"), id="crlf"),
        pytest.param(lambda t: t.replace("\n", "\r"), id="lone-cr"),
        pytest.param(_mixed_line_endings, id="mixed-line-endings"),
        pytest.param(lambda t: t.rstrip("\n"), id="no-final-newline"),
        pytest.param(lambda t: "\ufeff" + t, id="utf8-bom"),
        pytest.param(_comments_and_blank_lines, id="comments-and-blank-lines"),
        pytest.param(_lower_case_keywords, id="lower-case-keywords-and-channels"),
        pytest.param(_braces_on_keyword_lines, id="braces-on-keyword-lines"),
    ],
)
def test_layout_dialects_read_into_the_same_clip(transform: Callable[[str], str]) -> None:
    assert_clips_identical(read_text(transform(SAMPLE)), SAMPLE_CLIP)


@pytest.mark.parametrize(
    ("frames_line", "frame_time_line"),
    [
        ("Frames:2", "Frame Time:0.0333333"),
        ("Frames:\t2", "Frame Time:\t0.0333333"),
        ("Frames:    2   ", "Frame Time:     0.0333333   "),
        ("Frames : 2", "Frame  Time :0.0333333"),
        ("FRAMES: 2", "frame time: 0.0333333"),
        ("Frames: 02", "Frame Time: 3.33333e-02"),
    ],
)
def test_frames_and_frame_time_header_variations(frames_line: str, frame_time_line: str) -> None:
    text = replaced("Frames: 2", frames_line)
    text = replaced("Frame Time: 0.0333333", frame_time_line, text)
    assert_clips_identical(read_text(text), SAMPLE_CLIP)


def test_frame_time_may_come_before_frames() -> None:
    text = replaced("Frames: 2\nFrame Time: 0.0333333", "Frame Time: 0.0333333\nFrames: 2")
    assert_clips_identical(read_text(text), SAMPLE_CLIP)


def test_zero_frames_give_an_empty_value_table() -> None:
    text = SAMPLE[: SAMPLE.index(ROW_1)].replace("Frames: 2", "Frames: 0")
    clip = read_text(text)
    assert clip.values.shape == (0, 9)
    assert clip.n_frames == 0


def two_joint_bvh(child_channels: tuple[str, ...], root_channels: str = SIX) -> str:
    n_values = len(root_channels.split()) + len(child_channels)
    row = " ".join(str(v) for v in range(1, n_values + 1))
    count = len(child_channels)
    return (
        f"HIERARCHY\nROOT Root\n{{\n OFFSET 0 0 0\n CHANNELS {len(root_channels.split())} "
        f"{root_channels}\n JOINT Child\n {{\n  OFFSET 1 2 3\n"
        f"  CHANNELS {count} {' '.join(child_channels)}\n"
        f" }}\n}}\nMOTION\nFrames: 1\nFrame Time: 0.01\n{row}\n"
    )


ROTATION_ORDERS = ["".join(p) for p in itertools.permutations("XYZ")]


@pytest.mark.parametrize("order", ROTATION_ORDERS)
def test_every_rotation_order_is_kept_in_file_order(order: str) -> None:
    rotations = tuple(f"{axis}rotation" for axis in order)
    clip = read_text(two_joint_bvh(rotations, root_channels=" ".join(("Xposition", *rotations))))
    assert clip.joints[0].channels == ("Xposition", *rotations)
    assert clip.joints[1].channels == rotations
    assert clip.joints[0].rotation_order == order
    assert clip.joints[1].rotation_order == order
    assert_same_floats(clip.values, np.arange(1.0, 8.0)[None, :])


@pytest.mark.parametrize(
    "channels",
    [
        pytest.param(("Zrotation",), id="only-Zrotation"),
        pytest.param(("Yrotation", "Xrotation"), id="two-rotations"),
        pytest.param((), id="no-channels"),
        pytest.param(("Yposition",), id="only-Yposition"),
        pytest.param(tuple(SIX.split()), id="six-channels-on-a-non-root-joint"),
        pytest.param(
            ("Zposition", "Xrotation", "Xposition", "Yrotation", "Yposition", "Zrotation"),
            id="interleaved-positions-and-rotations",
        ),
        pytest.param(
            ("Yrotation", "Zrotation", "Xrotation", "Zposition", "Yposition", "Xposition"),
            id="positions-last-reversed",
        ),
    ],
)
def test_channel_subsets_and_orders_on_a_child_joint(channels: tuple[str, ...]) -> None:
    clip = read_text(two_joint_bvh(channels))
    assert clip.joints[1].channels == channels
    assert clip.values.shape == (1, 6 + len(channels))
    assert clip.channel_slices() == [slice(0, 6), slice(6, 6 + len(channels))]
    assert_same_floats(clip.values, np.arange(1.0, 7.0 + len(channels))[None, :])


def test_three_channel_root_with_six_channel_child() -> None:
    clip = read_text(
        two_joint_bvh(tuple(SIX.split()), root_channels="Yrotation Xrotation Zrotation")
    )
    assert clip.joints[0].channels == ("Yrotation", "Xrotation", "Zrotation")
    assert clip.joints[1].channels == tuple(SIX.split())
    assert clip.values.shape == (1, 9)


def test_several_roots_each_with_children_and_end_sites() -> None:
    text = """HIERARCHY
ROOT Body
{
  OFFSET 0 0 0
  CHANNELS 3 Xposition Yposition Zposition
  JOINT Head
  {
    OFFSET 0 1 0
    CHANNELS 1 Xrotation
    End Site
    {
      OFFSET 0 0.5 0
    }
  }
}
ROOT Prop
{
  OFFSET 5 0 0
  CHANNELS 2 Zrotation Yrotation
  End Site
  {
    OFFSET 1 0 0
  }
}
MOTION
Frames: 1
Frame Time: 0.01
1 2 3 4 5 6
"""
    clip = read_text(text)
    assert clip.joint_names == ["Body", "Head", "Prop"]
    assert [j.parent for j in clip.joints] == [-1, 0, -1]
    assert clip.joints[0].end_site is None
    assert clip.joints[1].end_site is not None
    assert clip.joints[2].end_site is not None
    assert_same_floats(clip.joints[1].end_site, floats(0, 0.5, 0))
    assert_same_floats(clip.joints[2].end_site, floats(1, 0, 0))
    assert_same_floats(clip.joints[2].offset, floats(5, 0, 0))
    assert_same_floats(clip.values, floats(1, 2, 3, 4, 5, 6)[None, :])


def test_end_site_before_a_sibling_joint_belongs_to_its_own_joint() -> None:
    text = """HIERARCHY
ROOT A
{
  OFFSET 0 0 0
  CHANNELS 1 Zrotation
  End Site
  {
    OFFSET 0 0 7
  }
  JOINT B
  {
    OFFSET 0 2 0
    CHANNELS 1 Zrotation
  }
}
MOTION
Frames: 1
Frame Time: 0.01
0 0
"""
    clip = read_text(text)
    assert [j.parent for j in clip.joints] == [-1, 0]
    assert clip.joints[0].end_site is not None
    assert_same_floats(clip.joints[0].end_site, floats(0, 0, 7))
    assert clip.joints[1].end_site is None


@pytest.mark.parametrize(
    "name",
    ["mixamorig:Hips", "Left Up Leg", "Bip01 L Thigh", "joint_Root", "Hüfte", "a.b-c|d", "1"],
)
def test_joint_names_with_spaces_colons_and_punctuation(name: str) -> None:
    text = replaced("ROOT Hips", f"ROOT {name}")
    text = replaced("JOINT Spine", f"JOINT {name}:child", text)
    assert read_text(text).joint_names == [name, f"{name}:child"]


def test_whitespace_inside_a_joint_name_is_collapsed_to_single_spaces() -> None:
    assert read_text(replaced("ROOT Hips", "ROOT  Left \t Up  Leg ")).joint_names[0] == (
        "Left Up Leg"
    )


def test_latin1_bytes_are_decoded_as_latin1() -> None:
    data = replaced("ROOT Hips", "ROOT Hüfte").encode("latin-1")
    assert read_bvh(data).joint_names[0] == "Hüfte"


def test_reading_a_path_uses_the_path_in_errors(tmp_path: Path) -> None:
    good = tmp_path / "good.bvh"
    good.write_text(SAMPLE, encoding="utf-8")
    assert_clips_identical(read_bvh(good), SAMPLE_CLIP)
    assert_clips_identical(read_bvh(str(good)), SAMPLE_CLIP)
    bad = tmp_path / "bad.bvh"
    bad.write_text(replaced("Frames: 2", "Frames: 3"), encoding="utf-8")
    with pytest.raises(MotionFormatError) as info:
        read_bvh(bad)
    assert f"{bad}:20:" in str(info.value)


def test_missing_file_and_directory_are_format_errors(tmp_path: Path) -> None:
    for path in (tmp_path / "absent.bvh", tmp_path):
        with pytest.raises(MotionFormatError) as info:
            read_bvh(path)
        assert str(path) in str(info.value)


# --------------------------------------------------------------------------- round trips

TRICKY_FLOATS = [0.1, 1 / 3, -0.0, 1e-300, 5e-324, 1.7976931348623157e308, -123456789.12345679]


def _tricky_clip() -> BvhClip:
    values = np.array([TRICKY_FLOATS[:6], TRICKY_FLOATS[1:7]], dtype=np.float64)
    return BvhClip(
        joints=[
            BvhJoint("mixamorig:Hips", -1, floats(*TRICKY_FLOATS[:3]), ("Xrotation",)),
            BvhJoint(
                "Left Up Leg",
                0,
                floats(*TRICKY_FLOATS[3:6]),
                ("Zposition", "Yrotation", "Xposition"),
                end_site=floats(-0.0, 2.5e-8, 7.0),
            ),
            BvhJoint("Prop", -1, floats(0, 0, 0), ()),
            BvhJoint("Prop/Tip", 2, floats(1, 0, 0), ("Yposition", "Zrotation")),
        ],
        values=values,
        frame_time=1 / 120,
    )


ROUND_TRIP_CLIPS = {
    "reference-sample": SAMPLE_CLIP,
    "tricky-floats-names-several-roots": _tricky_clip(),
    "zero-frames": BvhClip(
        [BvhJoint("Root", -1, floats(0, 0, 0), ("Zrotation", "Xrotation", "Yrotation"))],
        np.empty((0, 3)),
        0.04,
    ),
    "no-channels-at-all": BvhClip(
        [BvhJoint("Root", -1, floats(1, 2, 3), (), end_site=floats(0, 1, 0))],
        np.empty((4, 0)),
        0.5,
    ),
}


@pytest.mark.parametrize("clip", ROUND_TRIP_CLIPS.values(), ids=ROUND_TRIP_CLIPS.keys())
def test_write_then_read_reproduces_the_clip_exactly(clip: BvhClip, tmp_path: Path) -> None:
    path = write_bvh(clip, tmp_path / "out.bvh")
    assert path == tmp_path / "out.bvh"
    assert_clips_identical(read_bvh(path), clip)
    assert_clips_identical(read_bvh(format_bvh(clip).encode("utf-8")), clip)


@pytest.mark.parametrize("clip", ROUND_TRIP_CLIPS.values(), ids=ROUND_TRIP_CLIPS.keys())
def test_formatting_is_stable_across_a_read(clip: BvhClip) -> None:
    text = format_bvh(clip)
    assert format_bvh(read_text(text)) == text


def test_format_bvh_refuses_joints_out_of_depth_first_order() -> None:
    joints = [
        BvhJoint("Root", -1, floats(0, 0, 0), ()),
        BvhJoint("A", 0, floats(0, 0, 0), ()),
        BvhJoint("B", -1, floats(0, 0, 0), ()),
        BvhJoint("A2", 1, floats(0, 0, 0), ()),  # child of A after another root
    ]
    with pytest.raises(ValueError, match="depth-first"):
        format_bvh(BvhClip(joints, np.empty((1, 0)), 0.1))


# --------------------------------------------------------------------------- errors

ERROR_CASES = [
    # (id, text, line, reason pattern)
    ("missing-MOTION", replaced("MOTION\n", ""), 19, "no MOTION section"),
    ("missing-HIERARCHY", replaced("HIERARCHY\n", ""), 1, "expected 'HIERARCHY', found 'ROOT'"),
    ("misspelt-HIERARCHY", replaced("HIERARCHY", "HIERARCHIE"), 1, "expected 'HIERARCHY'"),
    ("nothing-before-MOTION", SAMPLE[SAMPLE.index("MOTION") :], 1, "no HIERARCHY"),
    ("HIERARCHY-without-ROOT", "HIERARCHY\n" + SAMPLE[SAMPLE.index("MOTION") :], 1, "no ROOT"),
    (
        "bad-channel-name",
        replaced("CHANNELS 3 Zrotation Xrotation", "CHANNELS 3 Zrotation Xrotatoin"),
        9,
        "unknown channel 'Xrotatoin'",
    ),
    (
        "duplicate-channel",
        replaced(
            "CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Xrotation Zrotation"
        ),
        9,
        "appears twice",
    ),
    (
        "too-many-channels",
        replaced("CHANNELS 6 " + SIX, f"CHANNELS 7 {SIX} Xrotation"),
        5,
        "7 channels on one joint",
    ),
    ("more-channel-names-than-count", replaced("CHANNELS 3", "CHANNELS 2"), 9, "found 'Yrotation'"),
    (
        "fewer-channel-names-than-count",
        replaced("CHANNELS 3", "CHANNELS 4"),
        10,
        "unknown channel 'End'",
    ),
    ("channel-count-not-a-number", replaced("CHANNELS 3", "CHANNELS three"), 9, "channel count"),
    ("channel-count-negative", replaced("CHANNELS 3", "CHANNELS -3"), 9, "channel count"),
    ("channel-count-superscript-digit", replaced("CHANNELS 3", "CHANNELS ³"), 9, "channel count"),
    (
        "channel-count-5000-digits",
        replaced("CHANNELS 3", "CHANNELS " + "9" * 5000),
        9,
        "channels on one joint",
    ),
    ("bad-OFFSET-number", replaced("OFFSET 0 10 0", "OFFSET 0 1O 0"), 8, "OFFSET y"),
    ("short-OFFSET", replaced("OFFSET 0 10 0", "OFFSET 0 10"), 9, "OFFSET z, found 'CHANNELS'"),
    ("NaN-in-OFFSET", replaced("OFFSET 0 10 0", "OFFSET 0 nan 0"), 8, "not finite"),
    ("inf-in-End-Site-OFFSET", replaced("OFFSET 0 5 0", "OFFSET 0 5 -inf"), 12, "not finite"),
    ("overflowing-OFFSET", replaced("OFFSET 1 2 3", "OFFSET 1e999 2 3"), 4, "not finite"),
    ("NaN-in-data", replaced(ROW_2, "4 5 6 40 nan 60 4 5 6"), 20, "NaN or infinite"),
    (
        "overflowing-number-in-data",
        replaced(ROW_1, "1 2 3 10 20 1e400 1 2 3"),
        19,
        "NaN or infinite",
    ),
    ("word-in-data", replaced(ROW_2, "4 5 6 40 5O 60 4 5 6"), 20, "not a number: '5O'"),
    (
        "frame-with-too-few-values",
        replaced(ROW_1, "1 2 3 10 20 30 1 2"),
        19,
        "frame 1 has 8 values, the hierarchy declares 9",
    ),
    ("frame-with-too-many-values", replaced(ROW_2, ROW_2 + " 7"), 20, "frame 2 has 10 values"),
    (
        "bad-frame-after-blank-lines-and-comments",
        replaced(ROW_2, "4 5 6", replaced(ROW_1 + "\n", ROW_1 + "\n\n# note\n\n")),
        23,
        "frame 2 has 3 values",
    ),
    (
        "fewer-frames-than-declared",
        replaced("Frames: 2", "Frames: 3"),
        20,
        "3 frames declared, 2 found",
    ),
    ("more-frames-than-declared", replaced("Frames: 2", "Frames: 1"), 20, "more frame lines"),
    ("Frames-negative", replaced("Frames: 2", "Frames: -1"), 17, "whole number"),
    ("Frames-fractional", replaced("Frames: 2", "Frames: 2.0"), 17, "whole number"),
    ("Frames-word", replaced("Frames: 2", "Frames: two"), 17, "whole number"),
    ("Frames-empty", replaced("Frames: 2", "Frames:"), 17, "whole number"),
    ("Frames-superscript-digit", replaced("Frames: 2", "Frames: ²"), 17, "whole number"),
    ("Frame-Time-zero", replaced("Frame Time: 0.0333333", "Frame Time: 0"), 18, "positive"),
    ("Frame-Time-negative", replaced("Frame Time: 0.0333333", "Frame Time: -0.01"), 18, "positive"),
    ("Frame-Time-NaN", replaced("Frame Time: 0.0333333", "Frame Time: nan"), 18, "positive"),
    ("Frame-Time-inf", replaced("Frame Time: 0.0333333", "Frame Time: inf"), 18, "positive"),
    (
        "Frame-Time-word",
        replaced("Frame Time: 0.0333333", "Frame Time: fast"),
        18,
        "must be a number",
    ),
    ("missing-Frame-Time", replaced("Frame Time: 0.0333333\n", ""), 18, "expected 'Frame Time:'"),
    ("missing-Frames", replaced("Frames: 2\n", ""), 18, "expected 'Frames:'"),
    (
        "extra-closing-brace",
        replaced("}\nMOTION", "}\n}\nMOTION"),
        16,
        "expected 'ROOT', found '}'",
    ),
    (
        "missing-closing-brace",
        replaced("\t}\n}\nMOTION", "\t}\nMOTION"),
        14,
        "unexpected end of HIERARCHY",
    ),
    (
        "missing-opening-brace",
        replaced("ROOT Hips\n{\n", "ROOT Hips\n"),
        3,
        "expected '{', found 'OFFSET'",
    ),
    ("End-without-Site", replaced("End Site", "End"), 11, "expected 'Site'"),
    (
        "two-End-Sites",
        replaced("\t\tEnd Site", "\t\tEnd Site { OFFSET 0 0 0 }\n\t\tEnd Site"),
        11,
        "two End Sites",
    ),
    ("unknown-keyword-in-joint", replaced("JOINT Spine", "BONE Spine"), 6, "found 'BONE'"),
    ("ROOT-without-name", replaced("ROOT Hips", "ROOT"), 3, "joint name"),
    ("JOINT-at-top-level", replaced("ROOT Hips", "JOINT Hips"), 2, "expected 'ROOT'"),
    ("truncated-in-hierarchy", SAMPLE[: SAMPLE.index("\t\tCHANNELS 3")], 8, "no MOTION"),
    ("truncated-after-Frames", SAMPLE[: SAMPLE.index("Frame Time")], 17, "no 'Frame Time:'"),
    ("truncated-after-MOTION", SAMPLE[: SAMPLE.index("Frames")], 16, "no 'Frames:'"),
    ("truncated-in-a-frame", SAMPLE[: SAMPLE.index(ROW_2) + 7], 20, "frame 2 has 4 values"),
    ("truncated-before-last-frame", SAMPLE[: SAMPLE.index(ROW_2)], 19, "2 frames declared, 1"),
]


@pytest.mark.parametrize("ending", ["\n", "\r\n", "\r"], ids=["lf", "crlf", "cr"])
@pytest.mark.parametrize(
    ("text", "line", "reason"),
    [pytest.param(text, line, reason, id=case) for case, text, line, reason in ERROR_CASES],
)
def test_malformed_input_raises_a_format_error_at_the_right_line(
    text: str, line: int, reason: str, ending: str
) -> None:
    err = read_error(text.replace("\n", ending))
    expected = LimitExceededError if "channels on one joint" in reason else MotionFormatError
    assert type(err) is expected
    assert_located(err, line)
    assert reason in err.reason


def test_every_truncation_of_the_sample_fails_cleanly_or_reads_a_shorter_clip() -> None:
    n_lines = SAMPLE.count("\n") + 1
    for cut in range(len(SAMPLE) - 1):
        try:
            clip = read_text(SAMPLE[:cut])
        except MotionFormatError as err:
            assert err.line is not None and 1 <= err.line <= n_lines, (cut, str(err))
            assert "case.bvh:" in str(err)
        else:  # only a cut inside the very last number can still parse
            assert cut > SAMPLE.index(ROW_2) + len(ROW_2) - 2, cut
            assert clip.n_frames == 2


@pytest.mark.parametrize(
    "data",
    [
        pytest.param(bytes(range(256)) * 4, id="all-byte-values"),
        pytest.param(SAMPLE.encode("utf-16"), id="utf-16"),
        pytest.param(replaced("Frames: 2", "Frames: \x002").encode(), id="nul-in-header"),
        pytest.param(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", id="png-header"),
    ],
)
def test_binary_input_is_refused_as_binary(data: bytes) -> None:
    err = read_error(data)
    assert type(err) is MotionFormatError
    assert "binary" in err.reason
    assert err.file == "case.bvh"
    assert str(err).startswith("case.bvh")


@pytest.mark.parametrize(
    "data",
    [
        pytest.param(bytes(range(128, 256)) * 8, id="high-bytes-without-nul"),
        pytest.param(b"", id="empty"),
        pytest.param(b"\n\n  \n", id="blank-lines"),
        pytest.param(b"MOTION\n", id="only-MOTION"),
    ],
)
def test_non_bvh_text_is_a_located_format_error(data: bytes) -> None:
    err = read_error(data)
    assert type(err) is MotionFormatError
    assert err.line is not None
    assert f"case.bvh:{err.line}:" in str(err)


# --------------------------------------------------------------------------- limits


def test_a_million_declared_frames_fail_fast_without_allocating() -> None:
    data = replaced("Frames: 2", "Frames: 1000000").encode()
    tracemalloc.start()
    try:
        with pytest.raises(LimitExceededError) as info:
            read_bvh(data, name="case.bvh")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # Refused at the header (line 17), before any frame is read: a memory bound, not a clock.
    assert_located(info.value, 17)
    assert "1000000 frames" in info.value.reason
    assert peak < 50 * 2**20


def test_many_frames_declared_in_a_tiny_file_do_not_allocate_the_declared_table() -> None:
    # 41 joints x 6 channels x 199,999 frames is within the default limits (≈ 390 MB of floats),
    # but a 5 kB file can hold only a few rows: the reader must not allocate for the declaration.
    lines = ["HIERARCHY", "ROOT r", "{", "OFFSET 0 0 0", f"CHANNELS 6 {SIX}"]
    for i in range(40):
        lines += [f"JOINT j{i}", "{", "OFFSET 0 1 0", f"CHANNELS 6 {SIX}", "}"]
    lines += ["}", "MOTION", "Frames: 199999", "Frame Time: 0.01", " ".join(["0"] * 246)]
    data = "\n".join(lines).encode()
    tracemalloc.start()
    try:
        err = read_error(data)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert "199999 frames declared, 1 found" in err.reason
    assert_located(err, len(lines))
    assert peak < 50 * 2**20


def test_declared_frames_times_channels_over_max_values() -> None:
    err = read_error(SAMPLE, limits=ReadLimits(max_values=17))  # 2 frames x 9 channels
    assert isinstance(err, LimitExceededError)
    assert_located(err, 17)
    read_text(SAMPLE, limits=ReadLimits(max_values=18))


def test_frames_over_a_custom_max_frames() -> None:
    err = read_error(SAMPLE, limits=ReadLimits(max_frames=1))
    assert isinstance(err, LimitExceededError)
    assert_located(err, 17)


def test_hierarchy_nested_deeper_than_max_depth() -> None:
    assert len(read_text(chain_bvh(64)).joints) == 64  # the default max_depth
    text = chain_bvh(65)
    err = read_error(text)
    assert isinstance(err, LimitExceededError)
    assert_located(err, line_of(text, "JOINT j65"))
    assert "deeper than 64" in err.reason


def test_custom_max_depth_counts_the_root_as_depth_one() -> None:
    read_text(chain_bvh(3), limits=ReadLimits(max_depth=3))
    text = chain_bvh(4)
    err = read_error(text, limits=ReadLimits(max_depth=3))
    assert isinstance(err, LimitExceededError)
    assert_located(err, line_of(text, "JOINT j4"))


def test_more_joints_than_max_joints() -> None:
    assert len(read_text(flat_bvh(512)).joints) == 512  # the default max_joints
    text = flat_bvh(513)
    err = read_error(text)
    assert isinstance(err, LimitExceededError)
    assert_located(err, line_of(text, "JOINT c512"))
    assert "more than 512 joints" in err.reason


def test_max_joints_counts_the_joints_of_every_root() -> None:
    root_block = SAMPLE[SAMPLE.index("ROOT") : SAMPLE.index("MOTION")]  # lines 2-15
    text = replaced("MOTION", root_block + "MOTION")  # a second Hips > Spine at lines 16-29
    err = read_error(text, limits=ReadLimits(max_joints=3))
    assert isinstance(err, LimitExceededError)
    assert_located(err, 20)  # the second "JOINT Spine", the fourth joint


def test_file_over_max_bytes_is_refused_before_parsing(tmp_path: Path) -> None:
    data = SAMPLE.encode()
    path = tmp_path / "big.bvh"
    path.write_bytes(data)
    limits = ReadLimits(max_bytes=len(data) - 1)
    for source in (data, path):
        with pytest.raises(LimitExceededError) as info:
            read_bvh(source, name="case.bvh", limits=limits)
        assert str(info.value).startswith("case.bvh: ")
        assert f"{len(data)} bytes" in info.value.reason
    assert_clips_identical(read_bvh(path, limits=ReadLimits(max_bytes=len(data))), SAMPLE_CLIP)


def test_data_line_over_max_line_chars() -> None:
    err = read_error(SAMPLE, limits=ReadLimits(max_line_chars=len(ROW_1) - 1))
    assert isinstance(err, LimitExceededError)
    assert_located(err, 19)


def test_channels_over_max_channels_per_joint() -> None:
    err = read_error(SAMPLE, limits=ReadLimits(max_channels_per_joint=3))
    assert type(err) is LimitExceededError
    assert_located(err, 5)
    assert "6 channels on one joint, at most 3" in err.reason


def test_a_file_with_more_lines_than_the_limit_is_refused_before_it_is_split() -> None:
    text = SAMPLE + "#\n" * 50
    err = read_error(text, limits=ReadLimits(max_lines=40))
    assert isinstance(err, LimitExceededError)
    assert "lines, the limit is 40" in err.reason


@pytest.mark.parametrize(
    "change",
    [
        {"name": "Left Arm  Twist"},
        {"name": "Hips{"},
        {"name": "a#b"},
        {"name": ""},
    ],
)
def test_the_writer_refuses_names_the_format_cannot_carry(change: dict[str, str]) -> None:
    clip = read_bvh(SAMPLE.encode())
    first = clip.joints[0]
    clip.joints[0] = BvhJoint(
        change["name"], first.parent, first.offset, first.channels, first.end_site
    )
    with pytest.raises(ValueError, match="cannot be written"):
        format_bvh(clip)


def test_the_writer_refuses_non_finite_values_and_misshapen_tables() -> None:
    clip = read_bvh(SAMPLE.encode())
    clip.values[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        format_bvh(clip)
    clip.values = np.zeros((2, 1))
    with pytest.raises(ValueError, match="columns"):
        format_bvh(clip)


# ----------------------------------------------------------------------------- fast paths


def test_the_usual_layout_is_read_by_the_one_pass_hierarchy_reader() -> None:
    """The sample's hierarchy (and a written clip's) never reaches the token-by-token parser,
    and gives the clip it gives."""
    for text in (SAMPLE, format_bvh(SAMPLE_CLIP)):
        lines = text.split("\n")
        quick = bvh_module._quick_hierarchy(lines[: lines.index("MOTION")], DEFAULT_LIMITS)
        assert quick is not None
        joints, n_channels = quick
        assert n_channels == 9
        assert_clips_identical(
            BvhClip(joints, SAMPLE_CLIP.values, SAMPLE_CLIP.frame_time), SAMPLE_CLIP
        )


@pytest.mark.parametrize(
    "edit",
    [
        lambda t: t.replace("OFFSET 1 2 3", "OFFSET 1 2\n3"),  # another layout
        lambda t: t.replace("ROOT Hips\n{", "ROOT Hips {"),
        lambda t: t.replace("JOINT Spine", "JOINT"),  # wrong: the slow parser names it
        lambda t: t.replace("OFFSET 0 10 0", "OFFSET 0 nan 0"),
    ],
)
def test_other_layouts_and_errors_leave_the_one_pass_reader(edit: Callable[[str], str]) -> None:
    lines = edit(SAMPLE).split("\n")
    assert bvh_module._quick_hierarchy(lines[: lines.index("MOTION")], DEFAULT_LIMITS) is None


def test_exporter_style_decimals_are_parsed_by_the_numba_kernel_bit_for_bit() -> None:
    rng = np.random.default_rng(7)
    table = np.round(rng.uniform(-400, 400, size=(40, 9)), 6)
    rows = [" ".join(f"{v:.6f}" for v in row) for row in table]
    rows[3] = rows[3].replace(" ", "\t", 2) + "  # a comment"
    rows.insert(5, "")
    fast = bvh_module._parse_kernel(rows, 0, 40, 9, DEFAULT_LIMITS)
    assert fast is not None
    np.testing.assert_array_equal(fast, np.array([[float(f"{v:.6f}") for v in r] for r in table]))
    header = SAMPLE[: SAMPLE.index("Frames:")] + "Frames: 40\nFrame Time: 0.01\n"
    data = (header + "\n".join(rows) + "\n").encode()
    assert_same_floats(read_bvh(data).values, read_bvh(data, vectorised=False).values)


def test_a_few_long_mantissas_go_to_float_and_many_to_loadtxt() -> None:
    rows = ["0.1 0.30000000000000004 2.5 1 2 3 4 5 6"] + ["1.5 2 3 4 5 6 7 8 9"] * 15
    fast = bvh_module._parse_kernel(rows, 0, 16, 9, DEFAULT_LIMITS)
    assert fast is not None and fast[0, 1] == 0.30000000000000004
    many = ["0.30000000000000004 " * 8 + "1"] * 4
    assert bvh_module._parse_kernel(many, 0, 4, 9, DEFAULT_LIMITS) is None


@pytest.mark.parametrize(
    ("bad", "reason"),
    [("8O.0367", "not a number"), ("1e999", "NaN or infinite"), ("1.0 2.0", "has 10 values")],
)
def test_a_bad_value_in_an_exporter_style_block_still_names_its_line(bad: str, reason: str) -> None:
    rows = [" ".join(["80.036700"] * 9)] * 30
    rows[17] = rows[17].replace("80.036700", bad, 1)
    header = SAMPLE[: SAMPLE.index("Frames:")] + "Frames: 30\nFrame Time: 0.01\n"
    err = read_error(header + "\n".join(rows) + "\n")
    assert_located(err, 19 + 17)
    assert reason in err.reason


def test_a_hierarchy_over_the_one_pass_size_is_left_to_the_lazy_parser() -> None:
    lines = SAMPLE.split("\n")
    hierarchy = lines[: lines.index("MOTION")]
    padded = [*hierarchy[:1], " " * bvh_module._QUICK_MAX_CHARS, *hierarchy[1:]]
    assert bvh_module._quick_hierarchy(hierarchy, DEFAULT_LIMITS) is not None
    assert bvh_module._quick_hierarchy(padded, DEFAULT_LIMITS) is None
    text = "\n".join(padded) + SAMPLE[SAMPLE.index("\nMOTION") :]
    assert_clips_identical(read_text(text), SAMPLE_CLIP)  # the lazy parser reads it the same
