"""Property tests of the ASF/AMC reader and writer.

(a) A random single-root BVH clip written as ASF + AMC reads back with the positions of its
    forward kinematics.
(b) Any input — mutated valid files (ASF, AMC or both), token soup, random text or bytes — ends
    in a result or a MotionFormatError, quickly and in bounded memory: at most 1 MB, plus 100
    bytes per input byte, plus a few times the positions the result holds (an AMC of few values
    on a skeleton of many bones has more output than input; the limits bound that output).
"""

from __future__ import annotations

import tracemalloc
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from motion.clip import POSITION_CHANNELS, ROTATION_CHANNELS, BvhClip, BvhJoint, PointMotion
from motion.errors import MotionFormatError
from motion.formats.asf_amc import (
    BONE_DOFS,
    AsfSkeleton,
    format_amc,
    format_asf,
    read_asf,
    read_asf_amc,
)
from motion.kinematics import forward_kinematics
from motion.pipeline import warm_up
from tests.motion.formats.test_asf_amc import SMALL_AMC, SMALL_ASF
from tests.support import fuzzing
from tests.support.asf_amc import CMU_BONES, amc_text, asf_text, random_frames

DEADLINE_MS = 2000
MEMORY_BASE = 2**20
MEMORY_PER_INPUT_BYTE = 100
MEMORY_PER_OUTPUT_BYTE = 8  # positions and the world rotations behind them
CMU_ASF = asf_text().encode()
CMU_AMC = amc_text(random_frames(CMU_BONES, 3, seed=1)).encode()
CMU_SKELETON = read_asf(CMU_ASF)
SMALL_SKELETON = read_asf(SMALL_ASF.encode())


@pytest.fixture(scope="module", autouse=True)
def _compiled_kernels() -> None:
    """FK's numba kernel compiled (or loaded from numba's cache) before any example is timed
    against the deadline: a cold compile takes seconds."""
    warm_up()


# ----------------------------------------------------------------------------- (a) round trip

# Bone names the writer can carry; without "/" none can clash with an End Site's "<joint>/End".
_NAMES = st.text(
    alphabet=st.characters(categories=("L", "N"), include_characters="_.-|:"),
    min_size=1,
    max_size=10,
).filter(lambda n: not n.startswith(":") and n != "root")
MODERATE = st.floats(min_value=-500, max_value=500, allow_nan=False)


@st.composite
def single_root_clips(draw: st.DrawFn, max_joints: int = 12, max_frames: int = 4) -> BvhClip:
    """A random tree in depth-first order: the root with positions, the others rotation-only."""
    n_joints = draw(st.integers(1, max_joints))
    parents = [-1]
    path = [0]
    for index in range(1, n_joints):
        depth = draw(st.integers(1, len(path)))
        parents.append(path[depth - 1])
        path = [*path[:depth], index]
    names = draw(st.lists(_NAMES, min_size=n_joints, max_size=n_joints, unique=True))
    vectors = st.lists(MODERATE, min_size=3, max_size=3).map(lambda v: np.array(v))
    joints = []
    for name, parent in zip(names, parents, strict=True):
        turns = tuple(draw(st.permutations(ROTATION_CHANNELS))[: draw(st.integers(0, 3))])
        channels = (POSITION_CHANNELS + turns) if parent < 0 else turns
        end_site = draw(st.none() | vectors)
        joints.append(BvhJoint(name, parent, draw(vectors), channels, end_site))
    n_channels = sum(len(j.channels) for j in joints)
    n_frames = draw(st.integers(1, max_frames))
    values = np.array(
        draw(st.lists(MODERATE, min_size=n_frames * n_channels, max_size=n_frames * n_channels))
    )
    return BvhClip(joints, values.reshape(n_frames, n_channels), frame_time=1 / 30)


@settings(max_examples=200, deadline=DEADLINE_MS, suppress_health_check=[HealthCheck.too_slow])
@given(clip=single_root_clips())
def test_a_written_clip_reads_back_with_its_forward_kinematics(clip: BvhClip) -> None:
    motion = read_asf_amc(format_amc(clip).encode(), skeleton=format_asf(clip).encode())
    fk = forward_kinematics(clip)
    got = motion.positions[:, [motion.names.index(n) for n in fk.names]]
    scale = (
        1.0
        + np.abs(clip.values[:, :3]).max()
        + sum(
            np.abs(j.offset).sum() + (0 if j.end_site is None else np.abs(j.end_site).sum())
            for j in clip.joints
        )
    )
    np.testing.assert_allclose(got, fk.positions, rtol=0, atol=1e-9 * scale)


# ----------------------------------------------------------------------------- (b) bounded failure

TOKENS = [
    b":version 1.10", b":name x", b":units", b"length 0.45", b"length 0", b"angle deg",
    b"angle rad", b":documentation", b":root", b"order TX TY TZ RX RY RZ", b"order", b"axis XYZ",
    b"position 0 0 0", b"orientation 0 0 0", b":bonedata", b"begin", b"end", b"id 1",
    b"name a", b"name root", b"direction 0 1 0", b"direction 0 0 0", b"length 2", b"length -1",
    b"axis 0 0 90 XYZ", b"axis 0 0 0 XXY", b"dof rx ry rz", b"dof l tx", b"dof rq",
    b"limits (-inf inf)", b"(-180 180)", b":hierarchy", b"root a", b"a b", b"b a", b"a a",
    b":FULLY-SPECIFIED", b":DEGREES", b":RADIANS", b":SPEED", b"1", b"2", b"0", b"9" * 30,
    b"9" * 5000, b"root 0 0 0 0 0 0", b"a 1 2 3", b"b 5", b"nan", b"inf", b"-inf", b"1e309",
    b"1e308", b"-1e308", b"#", b"(", b")", b",", b"\n", b"\r", b"\r\n", b"\t", b" ", b"\x00",
    b"\xff\xfe", b"\xef\xbb\xbf", "²".encode(), "٣".encode(), "１".encode(), b"1_0", b":",
    *(d.encode() for d in BONE_DOFS),
]  # fmt: skip
ODD_NUMBERS = [
    b"0", b"1", b"-1", b"+2", b"2.0", b"7", b"199999", b"200001", b"9" * 25, b"9" * 5000,
    "²".encode(), "١".encode(), b"1_0", b"0x10", b"nan", b"-inf", b"1e309", b"1e308", b"", b"x",
]  # fmt: skip


EDITS = ("flip", "insert", "delete", "truncate", "dup-line", "drop-line", "swap-lines", "endings",
         "number")  # fmt: skip


def mutations(data: bytes) -> st.SearchStrategy[bytes]:
    """Apply 1-4 random edits to ``data``, anywhere in it."""
    return fuzzing.mutations(data, tokens=TOKENS, odd_numbers=ODD_NUMBERS, edits=EDITS)


SEPARATORS = [b" ", b" ", b"\t", b"\n", b"\n", b"\r\n"]
TOKEN_SOUP = st.lists(
    st.tuples(st.sampled_from(TOKENS), st.sampled_from(SEPARATORS)).map(b"".join), max_size=200
).map(b"".join)

Outcome = PointMotion | AsfSkeleton | MotionFormatError


def _output_bytes(result: Outcome) -> int:
    if isinstance(result, PointMotion):
        return int(result.positions.nbytes)
    return 0


def within_bounds(read: Callable[..., Outcome], data: bytes, **kwargs: object) -> Outcome:
    """Call ``read(data, ...)`` under tracemalloc; any exception but MotionFormatError escapes."""
    tracemalloc.start()
    try:
        try:
            result: Outcome = read(data, **kwargs)
        except MotionFormatError as exc:
            result = exc
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    size = len(data) + sum(len(v) for v in kwargs.values() if isinstance(v, bytes))
    bound = (
        MEMORY_BASE + MEMORY_PER_INPUT_BYTE * size + MEMORY_PER_OUTPUT_BYTE * _output_bytes(result)
    )
    assert peak < bound, f"{peak / 2**20:.2f} MB traced for {size} bytes of input"
    return result


def assert_valid_outcome(data: bytes, result: Outcome, file: str) -> None:
    kind = result.reason[:28] if isinstance(result, MotionFormatError) else type(result).__name__
    event(kind)
    if isinstance(result, MotionFormatError):
        assert result.file in (file, "<skeleton>")
        if result.line is not None:
            assert 1 <= result.line <= data.count(b"\n") + data.count(b"\r") + 1 or (
                result.file == "<skeleton>"
            )
            assert f"{result.file}:{result.line}: " in str(result)
        return
    if isinstance(result, AsfSkeleton):
        assert result.names[0] == "root" and len(set(result.names)) == len(result.names)
        for k, bone in enumerate(result.bones, start=1):
            assert 0 <= bone.parent < k
            assert np.isfinite(bone.direction).all() and bone.length >= 0
            assert set(bone.dofs) <= set(BONE_DOFS) and len(set(bone.dofs)) == len(bone.dofs)
        return
    motion = result
    assert motion.names[0] == "root" and motion.parents is not None
    assert all(0 <= p < k for k, p in enumerate(motion.parents[1:], start=1))
    assert motion.positions.shape == (motion.n_frames, len(motion.names), 3)
    assert motion.n_frames >= 1 and np.isfinite(motion.positions).all()
    assert motion.units == "cm" and motion.fps == 120.0


FUZZ_SETTINGS = settings(
    deadline=DEADLINE_MS, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large]
)
ASF_SEEDS = st.sampled_from([SMALL_ASF.encode(), CMU_ASF]) | single_root_clips(
    max_joints=6, max_frames=2
).map(lambda clip: format_asf(clip).encode())
AMC_SEEDS = st.sampled_from([(SMALL_AMC.encode(), SMALL_SKELETON), (CMU_AMC, CMU_SKELETON)])


@settings(FUZZ_SETTINGS, max_examples=600)
@given(data=ASF_SEEDS.flatmap(mutations))
def test_mutated_asf_files_read_or_fail_with_a_format_error(data: bytes) -> None:
    assert_valid_outcome(data, within_bounds(read_asf, data, name="fuzz.asf"), "fuzz.asf")


@settings(FUZZ_SETTINGS, max_examples=600)
@given(seed=AMC_SEEDS, rnd=st.data())
def test_mutated_amc_files_read_or_fail_with_a_format_error(
    seed: tuple[bytes, AsfSkeleton], rnd: st.DataObject
) -> None:
    text, skeleton = seed
    data = rnd.draw(mutations(text))
    result = within_bounds(read_asf_amc, data, name="fuzz.amc", skeleton=skeleton)
    assert_valid_outcome(data, result, "fuzz.amc")


@pytest.mark.slow
@settings(FUZZ_SETTINGS, max_examples=2000)
@given(
    pair=st.sampled_from([(SMALL_ASF.encode(), SMALL_AMC.encode()), (CMU_ASF, CMU_AMC)]),
    rnd=st.data(),
)
def test_mutated_pairs_read_or_fail_with_a_format_error(
    pair: tuple[bytes, bytes], rnd: st.DataObject
) -> None:
    asf = rnd.draw(mutations(pair[0]))
    amc = rnd.draw(mutations(pair[1]))
    result = within_bounds(read_asf_amc, amc, name="fuzz.amc", skeleton=asf)
    assert_valid_outcome(amc, result, "fuzz.amc")


@settings(FUZZ_SETTINGS, max_examples=400)
@given(soup=TOKEN_SOUP, amc=TOKEN_SOUP)
def test_token_soup_reads_or_fails_with_a_format_error(soup: bytes, amc: bytes) -> None:
    assert_valid_outcome(soup, within_bounds(read_asf, soup, name="fuzz.asf"), "fuzz.asf")
    data = b":DEGREES\n" + amc
    result = within_bounds(read_asf_amc, data, name="fuzz.amc", skeleton=SMALL_SKELETON)
    assert_valid_outcome(data, result, "fuzz.amc")
    result = within_bounds(read_asf_amc, data, name="fuzz.amc", skeleton=soup)
    assert_valid_outcome(data, result, "fuzz.amc")


@settings(FUZZ_SETTINGS, max_examples=300)
@given(data=st.binary(max_size=4000) | st.text(max_size=2000).map(str.encode))
def test_random_input_reads_or_fails_with_a_format_error(data: bytes) -> None:
    assert_valid_outcome(data, within_bounds(read_asf, data, name="fuzz.asf"), "fuzz.asf")
    result = within_bounds(read_asf_amc, data, name="fuzz.amc", skeleton=CMU_SKELETON)
    assert_valid_outcome(data, result, "fuzz.amc")
