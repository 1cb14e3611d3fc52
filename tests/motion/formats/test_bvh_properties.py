"""Property tests of the BVH reader and writer, and of forward kinematics on generated clips.

(a) ``read_bvh(format_bvh(clip))`` reproduces any representable clip bit for bit.
(b) Any input — mutated valid files, token soup, random text or bytes — ends in a BvhClip or a
    MotionFormatError, quickly and in bounded memory.
(c) Forward kinematics keeps bone lengths, gives proper rotations, and reduces to summed
    translations when every angle is zero.
"""

from __future__ import annotations

import re
import tracemalloc

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from motion.clip import ALL_CHANNELS, BvhClip, BvhJoint
from motion.errors import MotionFormatError
from motion.formats.bvh import format_bvh, read_bvh
from motion.kinematics import END_SITE_SUFFIX, forward_kinematics, global_transforms
from motion.pipeline import warm_up
from tests.support import fuzzing

MEMORY_CAP = 64 * 2**20  # bytes traced while reading one input, at most...
MEMORY_PER_INPUT_BYTE = 100  # ...and no more than 1 MB plus this many bytes per input byte
DEADLINE_MS = 2000


@pytest.fixture(scope="module", autouse=True)
def _compiled_kernels() -> None:
    """The reader's and FK's numba kernels compiled (or loaded from numba's cache) before any
    example is timed against the deadline: a cold compile takes seconds."""
    warm_up()


# ----------------------------------------------------------------------------- strategies

# Joint names the format can carry: words of letters, digits and a few separators, joined by
# single spaces (the reader collapses runs of whitespace; '#', '//' and braces are syntax).
_NAME_WORD = st.text(
    alphabet=st.characters(categories=("L", "N"), include_characters="_:.-|"),
    min_size=1,
    max_size=8,
)
JOINT_NAMES = st.lists(_NAME_WORD, min_size=1, max_size=3).map(" ".join)


def _channel_layouts() -> st.SearchStrategy[tuple[str, ...]]:
    return st.tuples(st.permutations(ALL_CHANNELS), st.integers(0, 6)).map(
        lambda drawn: tuple(drawn[0][: drawn[1]])
    )


@st.composite
def clips(
    draw: st.DrawFn,
    *,
    max_joints: int = 30,
    max_frames: int = 5,
    numbers: st.SearchStrategy[float] | None = None,
) -> BvhClip:
    """A random forest in depth-first order, with random channels, offsets and values."""
    if numbers is None:
        numbers = st.floats(allow_nan=False, allow_infinity=False)
    n_joints = draw(st.integers(1, max_joints))
    parents = [-1]
    path = [0]  # the joints the next joint may hang from: the last joint and its ancestors
    for index in range(1, n_joints):
        depth = draw(st.integers(0, len(path)))  # 0: a new root
        parents.append(path[depth - 1] if depth else -1)
        path = [*path[:depth], index]
    vectors = st.lists(numbers, min_size=3, max_size=3).map(lambda v: np.array(v, dtype=np.float64))
    joints = [
        BvhJoint(
            name=draw(JOINT_NAMES),
            parent=parent,
            offset=draw(vectors),
            channels=draw(_channel_layouts()),
            end_site=draw(st.none() | vectors),
        )
        for parent in parents
    ]
    n_channels = sum(len(j.channels) for j in joints)
    n_frames = draw(st.integers(0, max_frames))
    values = draw(hnp.arrays(np.float64, (n_frames, n_channels), elements=numbers))
    frame_time = draw(st.floats(min_value=0.0, exclude_min=True, allow_infinity=False))
    return BvhClip(joints=joints, values=values, frame_time=frame_time)


def assert_bits_equal(actual: np.ndarray, expected: np.ndarray) -> None:
    assert actual.dtype == np.float64
    assert actual.shape == expected.shape
    assert actual.tobytes() == expected.tobytes()


def assert_clips_identical(actual: BvhClip, expected: BvhClip) -> None:
    assert len(actual.joints) == len(expected.joints)
    for got, want in zip(actual.joints, expected.joints, strict=True):
        assert (got.name, got.parent, got.channels) == (want.name, want.parent, want.channels)
        assert_bits_equal(got.offset, want.offset)
        assert (got.end_site is None) == (want.end_site is None)
        if got.end_site is not None and want.end_site is not None:
            assert_bits_equal(got.end_site, want.end_site)
    assert_bits_equal(actual.values, expected.values)
    assert actual.frame_time == expected.frame_time


# ----------------------------------------------------------------------------- (a) round trip


@settings(max_examples=300, deadline=DEADLINE_MS, suppress_health_check=[HealthCheck.too_slow])
@given(clip=clips())
def test_format_then_read_reproduces_any_clip_exactly(clip: BvhClip) -> None:
    assert_clips_identical(read_bvh(format_bvh(clip).encode("utf-8")), clip)


@settings(max_examples=100, deadline=DEADLINE_MS)
@given(clip=clips(max_joints=8), ending=st.sampled_from(["\r\n", "\r"]))
def test_round_trip_survives_other_line_endings(clip: BvhClip, ending: str) -> None:
    data = format_bvh(clip).replace("\n", ending).encode("utf-8")
    assert_clips_identical(read_bvh(data), clip)


# ----------------------------------------------------------------------------- (b) bounded failure

# Small valid files in other dialects, as further seeds for mutation.
DIALECT_SEEDS = [
    b"HIERARCHY\r\nROOT mixamorig:Hips\r\n{\r\n\tOFFSET 0 0 0\r\n\tCHANNELS 6 Xposition Yposition "
    b"Zposition Zrotation Xrotation Yrotation\r\n\tJOINT Left Leg\r\n\t{\r\n\t\tOFFSET 1 -2 0\r\n"
    b"\t\tCHANNELS 3 Zrotation Xrotation Yrotation\r\n\t\tEnd Site\r\n\t\t{\r\n\t\t\tOFFSET 0 -3 0"
    b"\r\n\t\t}\r\n\t}\r\n}\r\nMOTION\r\nFrames: 2\r\nFrame Time: 0.0333333\r\n"
    b"0 90 0 10 20 30 1 2 3\r\n0 91 0 11 21 31 4 5 6\r\n",
    b"# comment\nHIERARCHY\nROOT a {\n OFFSET 1 2 3 // c\n CHANNELS 1 Zrotation\n"
    b" End Site { OFFSET 0 1 0 }\n}\nROOT b {\n OFFSET 0 0 0\n CHANNELS 2 Yposition Xrotation\n}\n"
    b"MOTION\nFrames:3\nFrame Time:0.01\n1 2 3\n\n# between\n4 5 6\n7 8 9 // last\n",
]

TOKENS = [
    b"{", b"}", b"{ }", b"nan", b"NaN", b"inf", b"-inf", b"1e309", b"-1e999", b"9" * 30,
    b"99999999", b"1000000", b"-1", b"0", b"0.0", b"1.5", b"ROOT", b"ROOT x", b"JOINT",
    b"JOINT j", b"End Site", b"End", b"Site", b"OFFSET", b"OFFSET 0 0 0", b"CHANNELS",
    b"CHANNELS 6", b"CHANNELS 3 Zrotation Xrotation Yrotation", b"CHANNELS 999", b"Xrotation",
    b"Yposition", b"MOTION", b"HIERARCHY", b"Frames:", b"Frames: 1000000", b"Frames: 199999",
    b"Frame Time:", b"Frame Time: 0", b"\n", b"\r", b"\r\n", b"\t", b" ", b"#", b"//", b"\x00",
    b"\xff\xfe", b"\xef\xbb\xbf", b"\xc3", b"\xe2\x80\xa8", "²".encode(), "٣".encode(), b":",
]  # fmt: skip

# Replacements for a count or a number: limits, signs, digits int() refuses, overflow.
ODD_NUMBERS = [
    b"0", b"1", b"-1", b"+2", b"2.0", b"7", b"199999", b"200001", b"1000000", b"9" * 25,
    b"9" * 5000, "²".encode(), "٣".encode(), "１".encode(), b"1_0", b"0x10", b"nan", b"-inf",
    b"1e309", b"", b"x",
]  # fmt: skip
_COUNT = re.compile(rb"(?<=Frames:)[ \t]*\S*|(?<=CHANNELS)[ \t]+\S+")


BVH_EDITS = (
    "flip", "insert", "delete", "truncate", "dup-line", "drop-line", "endings", "number", "count",
)  # fmt: skip


def mutations(data: bytes) -> st.SearchStrategy[bytes]:
    """Apply 1-4 random edits to ``data``, anywhere in it."""
    return fuzzing.mutations(
        data, tokens=TOKENS, odd_numbers=ODD_NUMBERS, edits=BVH_EDITS, counts=_COUNT
    )


@st.composite
def mutated_files(draw: st.DrawFn) -> bytes:
    if draw(st.booleans()):
        seed = format_bvh(draw(clips(max_joints=8, max_frames=3))).encode("utf-8")
    else:
        seed = draw(st.sampled_from(DIALECT_SEEDS))
    return draw(mutations(seed))


SEPARATORS = [b" ", b" ", b"\t", b"\n", b"\r\n", b"\r"]
# Tokens with random separators, so that keywords such as MOTION can stand on their own line.
TOKEN_SOUP = st.lists(
    st.tuples(st.sampled_from(TOKENS), st.sampled_from(SEPARATORS)).map(b"".join), max_size=200
).map(b"".join)


def read_within_bounds(data: bytes) -> BvhClip | MotionFormatError:
    """Read ``data`` with tracemalloc on; any exception but MotionFormatError propagates."""
    tracemalloc.start()
    try:
        try:
            result: BvhClip | MotionFormatError = read_bvh(data, name="fuzz.bvh")
        except MotionFormatError as exc:
            result = exc
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    bound = min(MEMORY_CAP, 2**20 + MEMORY_PER_INPUT_BYTE * len(data))
    assert peak < bound, f"{peak / 2**20:.2f} MB traced for {len(data)} bytes of input"
    return result


def assert_valid_outcome(data: bytes, result: BvhClip | MotionFormatError) -> None:
    # Outcome kinds for --hypothesis-show-statistics: how deep the inputs get into the reader.
    event("read" if isinstance(result, BvhClip) else result.reason[:28])
    if isinstance(result, MotionFormatError):
        assert result.file == "fuzz.bvh"
        assert str(result).startswith("fuzz.bvh")
        if result.line is not None:
            # CR, LF and CRLF each end at most one line; every line has one of them but the last
            assert 1 <= result.line <= data.count(b"\n") + data.count(b"\r") + 1
            assert f"fuzz.bvh:{result.line}: " in str(result)
        return
    clip = result
    assert clip.joints
    n_channels = 0
    for index, joint in enumerate(clip.joints):
        assert -1 <= joint.parent < index
        assert joint.name
        assert len(set(joint.channels)) == len(joint.channels) <= 6
        assert set(joint.channels) <= set(ALL_CHANNELS)
        assert joint.offset.shape == (3,) and np.isfinite(joint.offset).all()
        assert joint.end_site is None or np.isfinite(joint.end_site).all()
        n_channels += len(joint.channels)
    assert clip.values.shape == (clip.n_frames, n_channels)
    assert np.isfinite(clip.values).all()
    assert np.isfinite(clip.frame_time) and clip.frame_time > 0


FUZZ_SETTINGS = settings(
    deadline=DEADLINE_MS, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large]
)


@pytest.mark.slow
@settings(FUZZ_SETTINGS, max_examples=3000)
@given(data=mutated_files())
def test_mutated_valid_files_read_or_fail_with_a_format_error(data: bytes) -> None:
    assert_valid_outcome(data, read_within_bounds(data))


@settings(FUZZ_SETTINGS, max_examples=800)
@given(
    data=TOKEN_SOUP
    | TOKEN_SOUP.map(lambda soup: b"HIERARCHY\nROOT r {\n" + soup)
    | st.tuples(TOKEN_SOUP, TOKEN_SOUP).map(
        lambda parts: b"HIERARCHY\nROOT r {\n" + parts[0] + b"\nMOTION\n" + parts[1]
    )
)
def test_token_soup_reads_or_fails_with_a_format_error(data: bytes) -> None:
    assert_valid_outcome(data, read_within_bounds(data))


@settings(FUZZ_SETTINGS, max_examples=500)
@given(data=st.binary(max_size=4000))
def test_random_bytes_read_or_fail_with_a_format_error(data: bytes) -> None:
    assert_valid_outcome(data, read_within_bounds(data))


@settings(FUZZ_SETTINGS, max_examples=500)
@given(text=st.text(max_size=2000))
def test_random_text_reads_or_fails_with_a_format_error(text: str) -> None:
    data = text.encode("utf-8")
    assert_valid_outcome(data, read_within_bounds(data))


def _outcome(data: bytes, *, vectorised: bool) -> tuple[str, object]:
    try:
        clip = read_bvh(data, name="fuzz.bvh", vectorised=vectorised)
    except MotionFormatError as exc:
        return "error", (type(exc).__name__, str(exc))
    joints = [
        (
            j.name,
            j.parent,
            j.offset.tobytes(),
            j.channels,
            None if j.end_site is None else j.end_site.tobytes(),
        )
        for j in clip.joints
    ]
    return "clip", (clip.values.shape, clip.values.tobytes(), joints, clip.frame_time)


@settings(FUZZ_SETTINGS, max_examples=400)
@given(data=mutated_files())
def test_the_vectorised_reader_reads_as_the_line_by_line_parser_does(data: bytes) -> None:
    """Same hierarchy and values bit for bit, or the same error at the same line: a hierarchy
    the one-pass reader does not take, or a frame block the numba parser and np.loadtxt do not
    take whole, goes to the token-by-token and line-by-line parsers."""
    assert _outcome(data, vectorised=True) == _outcome(data, vectorised=False)


# Values as exporters write them (short decimals, the numba parser's exact path) and the ones
# it leaves to float() or to the slower paths: long mantissas, big exponents, odd spellings.
FRAME_VALUES = [
    b"0.000000", b"-0.000000", b"-0.872149", b"80.0367", b"12", b"-7", b"+3.5", b".5", b"5.",
    b"-.25", b"1e3", b"1E-3", b"2.5e+02", b"-1e-22", b"1e22", b"1e23", b"3e-25", b"0e999",
    b"0.30000000000000004", b"123456789012345678901", b"9007199254740993", b"1e309", b"-1e999",
    b"nan", b"inf", b"1_0", b"0x10", b".", b"-", b"e5", b"1e", b"1e+", b"1.2.3", b"1-2", b"00012",
    b"0.0000000000000000000000001", "١".encode(), b"\xa0", "\u00a0".encode(),
    b"1/2", b"#", b"//", b"/",
]  # fmt: skip
FRAME_SEPARATORS = [b" ", b" ", b" ", b"\t", b"  "]
FRAME_ENDS = [b"\n", b"\n", b"\n", b"\r\n", b" \n", b"\n\n", b" # note\n", b"// x\n", b""]


@st.composite
def frame_blocks(draw: st.DrawFn) -> bytes:
    """A small hierarchy and a frame block of mostly well-formed rows, some of them odd."""
    width = draw(st.integers(1, 4))
    channels = " ".join(["Xposition", "Yposition", "Zposition", "Zrotation"][:width])
    rows = []
    for _ in range(draw(st.integers(0, 5))):
        count = width if draw(st.integers(0, 9)) else draw(st.integers(0, width + 1))
        good = st.sampled_from(FRAME_VALUES[:18])
        values = [
            draw(good if draw(st.integers(0, 7)) else st.sampled_from(FRAME_VALUES))
            for _ in range(count)
        ]
        seps = [draw(st.sampled_from(FRAME_SEPARATORS)) for _ in values]
        row = b"".join(s + v for s, v in zip(seps, values, strict=True))
        rows.append(row + draw(st.sampled_from(FRAME_ENDS)))
    declared = len(rows) if draw(st.integers(0, 5)) else draw(st.integers(0, 6))
    return (
        f"HIERARCHY\nROOT r\n{{\n OFFSET 0 0 0\n CHANNELS {width} {channels}\n}}\n"
        f"MOTION\nFrames: {declared}\nFrame Time: 0.01\n"
    ).encode() + b"".join(rows)


@settings(FUZZ_SETTINGS, max_examples=600)
@given(data=frame_blocks())
def test_the_numba_frame_parser_reads_as_the_line_by_line_parser_does(data: bytes) -> None:
    assert _outcome(data, vectorised=True) == _outcome(data, vectorised=False)


# ----------------------------------------------------------------------------- (c) kinematics

MODERATE = st.floats(min_value=-1000, max_value=1000, allow_nan=False)


def local_translations(clip: BvhClip) -> np.ndarray:
    """(F, J, 3): each joint's offset, with its position channels replacing components."""
    out = np.empty((clip.n_frames, len(clip.joints), 3))
    for j, (joint, cols) in enumerate(zip(clip.joints, clip.channel_slices(), strict=True)):
        out[:, j] = joint.offset
        for axis, name in enumerate(("Xposition", "Yposition", "Zposition")):
            if name in joint.channels:
                out[:, j, axis] = clip.values[:, cols][:, joint.channels.index(name)]
    return out


@settings(max_examples=150, deadline=DEADLINE_MS)
@given(clip=clips(numbers=MODERATE, max_frames=4).filter(lambda c: c.n_frames > 0))
def test_fk_bone_lengths_equal_local_translation_lengths(clip: BvhClip) -> None:
    motion = forward_kinematics(clip)
    pos = motion.positions
    scale = 1.0 + np.abs(clip.values).sum() + sum(np.abs(j.offset).sum() for j in clip.joints)
    tol = 1e-12 * scale * (1 + len(clip.joints))
    lengths = np.linalg.norm(local_translations(clip), axis=2)
    for j, joint in enumerate(clip.joints):
        if joint.parent < 0:
            continue
        bone = np.linalg.norm(pos[:, j] - pos[:, joint.parent], axis=1)
        np.testing.assert_allclose(bone, lengths[:, j], rtol=0, atol=tol)
        if not any(c.endswith("position") for c in joint.channels):  # rotation-only joint
            np.testing.assert_allclose(bone, np.linalg.norm(joint.offset), rtol=0, atol=tol)
    assert motion.parents is not None
    for k, name in enumerate(motion.names[len(clip.joints) :], start=len(clip.joints)):
        j = motion.parents[k]
        assert name == clip.joints[j].name + END_SITE_SUFFIX
        site = clip.joints[j].end_site
        assert site is not None
        np.testing.assert_allclose(
            np.linalg.norm(pos[:, k] - pos[:, j], axis=1), np.linalg.norm(site), rtol=0, atol=tol
        )


@settings(max_examples=60, deadline=DEADLINE_MS)
@given(clip=clips(numbers=MODERATE, max_frames=3).filter(lambda c: c.n_frames > 0))
def test_fk_world_rotations_are_proper_rotations(clip: BvhClip) -> None:
    rotations, _ = global_transforms(clip)
    identity = np.broadcast_to(np.eye(3), rotations.shape)
    np.testing.assert_allclose(rotations @ np.swapaxes(rotations, -1, -2), identity, atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(rotations), 1.0, atol=1e-9)


@settings(max_examples=60, deadline=DEADLINE_MS)
@given(clip=clips(numbers=MODERATE, max_frames=3).filter(lambda c: c.n_frames > 0))
def test_fk_with_all_angles_zero_places_joints_at_summed_offsets(clip: BvhClip) -> None:
    rotation_columns = [
        cols.start + i
        for joint, cols in zip(clip.joints, clip.channel_slices(), strict=True)
        for i, name in enumerate(joint.channels)
        if name.endswith("rotation")
    ]
    values = clip.values.copy()
    values[:, rotation_columns] = 0.0
    clip = BvhClip(clip.joints, values, clip.frame_time)
    positions = forward_kinematics(clip, end_sites=False).positions
    expected = local_translations(clip)
    for j, joint in enumerate(clip.joints):
        if joint.parent >= 0:
            expected[:, j] += expected[:, joint.parent]
    np.testing.assert_allclose(positions, expected, rtol=0, atol=1e-9)
