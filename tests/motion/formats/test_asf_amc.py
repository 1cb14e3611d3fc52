"""ASF/AMC reader and writer: kinematics, units, pairing, mapping, the chain, errors and limits."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from motion import skeleton
from motion.clip import BvhClip, BvhJoint
from motion.errors import LimitExceededError, MotionFormatError
from motion.formats import detect_format, motion_files, read_motion, sniff_format
from motion.formats.asf_amc import (
    AsfSkeleton,
    find_skeleton,
    format_amc,
    format_asf,
    read_amc,
    read_asf,
    read_asf_amc,
    skeleton_candidates,
    write_asf_amc,
)
from motion.kinematics import forward_kinematics
from motion.limits import ReadLimits
from motion.mapping import map_to_common
from motion.pipeline import read_common, read_normalised
from motion.sample_data import CLASSES, generate_clip
from tests.support.asf_amc import (
    CMU_BONES,
    Bone,
    amc_text,
    asf_text,
    random_frames,
    reference_positions,
)

SMALL_ASF = """\
:version 1.10
:name small
:units
  mass 1.0
  length 1.0
  angle deg
:root
  order TX TY TZ RX RY RZ
  axis XYZ
  position 0 0 0
  orientation 0 0 0
:bonedata
  begin
    id 1
    name a
    direction 0 1 0
    length 2
    axis 0 0 0 XYZ
    dof rx ry rz
    limits (-180 180)
           (-180 180)
           (-180 180)
  end
  begin
    id 2
    name b
    direction 1 0 0
    length 1
    axis 0 0 0 XYZ
    dof rz
  end
:hierarchy
  begin
    root a
    a b
  end
"""
SMALL_AMC = """\
:FULLY-SPECIFIED
:DEGREES
1
root 0 0 0 0 0 0
a 10 20 30
b 5
2
root 1 0 0 0 0 0
a 10 20 30
b 6
"""


def _line_of(text: str, fragment: str) -> int:
    """1-based line of the first line containing ``fragment``."""
    return next(i for i, line in enumerate(text.splitlines(), 1) if fragment in line)


def _cmu(n_frames: int = 12, seed: int = 0, *, length: float = 0.45) -> tuple[bytes, bytes]:
    """A CMU-style ASF and an AMC of ``n_frames`` for it."""
    frames = random_frames(CMU_BONES, n_frames, seed)
    return asf_text(length=length).encode(), amc_text(frames).encode()


def _write_pair(folder: Path, asf_name: str, amc_name: str) -> Path:
    asf, amc = _cmu(4)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / asf_name).write_bytes(asf)
    (folder / amc_name).write_bytes(amc)
    return folder / amc_name


# ----------------------------------------------------------------------------- reading


def test_a_cmu_style_pair_gives_named_points_with_parents_in_centimetres() -> None:
    asf, amc = _cmu(12)
    motion = read_asf_amc(amc, name="01_01.amc", skeleton=asf)
    assert motion.names[0] == "root" and len(motion.names) == 31
    assert set(motion.names[1:]) == {b.name for b in CMU_BONES}
    assert motion.parents is not None and motion.parents[0] == -1
    for k, parent in enumerate(motion.parents[1:], start=1):
        assert 0 <= parent < k
        bone = next(b for b in CMU_BONES if b.name == motion.names[k])
        assert motion.names[parent] == bone.parent
    assert motion.positions.shape == (12, 31, 3)
    assert motion.units == "cm" and motion.fps == 120.0
    assert motion.skeleton == "cmu_asf"
    np.testing.assert_array_equal(motion.meta["frame_numbers"], np.arange(1, 13))
    assert motion.meta["skeleton_name"] == "VICON" and motion.meta["length_multiplier"] == 0.45


def test_positions_follow_the_asf_amc_kinematics() -> None:
    frames = random_frames(CMU_BONES, 15, seed=4)
    motion = read_asf_amc(amc_text(frames).encode(), skeleton=asf_text().encode())
    names, expected = reference_positions(CMU_BONES, frames)
    got = motion.positions[:, [motion.names.index(n) for n in names]]
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


def test_the_root_order_may_interleave_translations_and_rotations() -> None:
    order = ("RZ", "TX", "RY", "TY", "RX", "TZ")
    frames = random_frames(CMU_BONES, 6, seed=5, root_order=order)
    text = amc_text(frames, root_order=order).encode()
    motion = read_asf_amc(text, skeleton=asf_text(root_order=order).encode())
    names, expected = reference_positions(CMU_BONES, frames, root_order=order)
    got = motion.positions[:, [motion.names.index(n) for n in names]]
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


def test_lengths_are_inches_times_the_length_multiplier() -> None:
    for length in (0.45, 1.0):
        asf, amc = _cmu(2, length=length)
        motion = read_asf_amc(amc, skeleton=asf)
        rest = motion.meta["rest"]
        assert isinstance(rest, np.ndarray) and rest.shape == (31, 3)
        knee, hip = rest[motion.names.index("lfemur")], rest[motion.names.index("lhipjoint")]
        femur = np.linalg.norm(knee - hip)
        assert femur == pytest.approx(7.2 * 2.54 / length)


def test_radians_and_degrees_give_the_same_positions() -> None:
    frames = random_frames(CMU_BONES, 5, seed=2)
    asf = asf_text().encode()
    degrees = read_asf_amc(amc_text(frames).encode(), skeleton=asf)
    radians = read_asf_amc(amc_text(frames, radians=True).encode(), skeleton=asf)
    np.testing.assert_allclose(radians.positions, degrees.positions, rtol=0, atol=1e-9)
    # Without an AMC header the ASF's angle unit applies (to its own axis angles too).
    headless = amc_text(frames, radians=True).replace(":RADIANS\n", "").encode()
    bones = [replace(b, axis=tuple(np.radians(b.axis).tolist())) for b in CMU_BONES]
    in_radians = read_asf_amc(headless, skeleton=asf_text(bones, angle="rad").encode())
    np.testing.assert_allclose(in_radians.positions, degrees.positions, rtol=0, atol=1e-9)


def test_length_and_translation_dofs_move_the_bone_end_along_its_axes() -> None:
    asf = SMALL_ASF.replace("    dof rz\n", "    dof l tx\n").replace(
        "    direction 1 0 0\n    length 1\n    axis 0 0 0 XYZ",
        "    direction 0 1 0\n    length 1\n    axis 0 0 90 XYZ",
    )
    amc = ":DEGREES\n1\nroot 0 0 0 0 0 0\na 0 0 0\nb 2 3\n"
    motion = read_asf_amc(amc.encode(), skeleton=asf.encode())
    # b starts at a's end (0, 2, 0); its x axis is world y after 90° about z.
    expected = np.array([0, 2 + 3 + 3, 0]) * 2.54
    np.testing.assert_allclose(motion.positions[0, 2], expected, rtol=0, atol=1e-12)


def test_fps_is_a_keyword_because_amc_has_none() -> None:
    asf, amc = _cmu(3)
    assert read_asf_amc(amc, skeleton=asf, fps=60.0).fps == 60.0
    with pytest.raises(ValueError, match="fps"):
        read_asf_amc(amc, skeleton=asf, fps=0.0)


def test_read_asf_and_read_amc_separately() -> None:
    skel = read_asf(SMALL_ASF.encode(), name="small.asf")
    assert isinstance(skel, AsfSkeleton)
    assert skel.names == ["root", "a", "b"] and skel.parents == [-1, 0, 1]
    assert skel.bones[0].dofs == ("rx", "ry", "rz") and skel.bones[1].dofs == ("rz",)
    assert skel.bones[0].limits == ((-180.0, 180.0),) * 3
    frames = read_amc(SMALL_AMC.encode(), skel, name="small.amc")
    assert frames.values.shape == (2, 10) and frames.degrees
    assert frames.frame_lines == [3, 7]
    np.testing.assert_array_equal(frames.values[1], [1, 0, 0, 0, 0, 0, 10, 20, 30, 6])


# ----------------------------------------------------------------------------- writer


@pytest.mark.parametrize("label", CLASSES[:4])
def test_a_written_clip_reads_back_with_forward_kinematics_positions(
    tmp_path: Path, label: str
) -> None:
    clip = generate_clip(label, np.random.default_rng(CLASSES.index(label)))
    asf, amc = write_asf_amc(clip, tmp_path / "gen.asf", tmp_path / "gen_01.amc")
    motion = read_asf_amc(amc, fps=clip.fps)
    fk = forward_kinematics(clip)
    got = motion.positions[:, [motion.names.index(n) for n in fk.names]]
    scale = np.abs(fk.positions).max()
    np.testing.assert_allclose(got, fk.positions, rtol=1e-6, atol=1e-6 * scale)
    assert asf.name == "gen.asf" and motion.meta["skeleton_file"] == str(asf)


def test_read_normalised_maps_a_written_clip_onto_the_common_joints(tmp_path: Path) -> None:
    clip = generate_clip("walk", np.random.default_rng(7))
    _, amc = write_asf_amc(clip, tmp_path / "walk.asf", tmp_path / "walk_01.amc")
    normalised = read_normalised(amc)
    assert normalised.positions.shape == (clip.n_frames, skeleton.N_JOINTS, 3)
    assert np.isfinite(normalised.positions).all()
    assert normalised.transform.units == "cm" and normalised.transform.up.label == "+Y"
    common = read_common(amc)
    assert common.report.table == "unreal" and common.report.complete


def test_units_of_the_writer_become_the_length_multiplier(tmp_path: Path) -> None:
    clip = generate_clip("wave", np.random.default_rng(1))
    metres = BvhClip(
        joints=[
            BvhJoint(
                j.name,
                j.parent,
                j.offset / 100,
                j.channels,
                None if j.end_site is None else j.end_site / 100,
            )
            for j in clip.joints
        ],
        values=np.concatenate([clip.values[:, :3] / 100, clip.values[:, 3:]], axis=1),
        frame_time=clip.frame_time,
    )
    assert "length 0.0254" in format_asf(metres, units="m")
    _, amc = write_asf_amc(metres, tmp_path / "m.asf", tmp_path / "m.amc", units="m")
    motion, fk = read_asf_amc(amc), forward_kinematics(clip)
    got = motion.positions[:, [motion.names.index(n) for n in fk.names]]
    np.testing.assert_allclose(got, fk.positions, rtol=0, atol=1e-9)


def test_the_writer_refuses_what_asf_cannot_carry() -> None:
    clip = generate_clip("kick", np.random.default_rng(0))
    two_roots = BvhClip(
        [*clip.joints, BvhJoint("b", -1, np.zeros(3), ())], clip.values, clip.frame_time
    )
    with pytest.raises(ValueError, match="one root"):
        format_asf(two_roots)
    moved = list(clip.joints)
    moved[1] = BvhJoint(moved[1].name, 0, moved[1].offset, ("Xposition", *moved[1].channels[1:]))
    with pytest.raises(ValueError, match="position channels"):
        format_amc(BvhClip(moved, clip.values, clip.frame_time))
    renamed = list(clip.joints)
    renamed[2] = BvhJoint("left arm", renamed[2].parent, renamed[2].offset, renamed[2].channels)
    with pytest.raises(ValueError, match="cannot be an ASF bone name"):
        format_asf(BvhClip(renamed, clip.values, clip.frame_time))
    with pytest.raises(ValueError, match="unknown unit"):
        format_asf(clip, units="furlong")


# ----------------------------------------------------------------------------- pairing


def test_an_amc_path_finds_the_asf_named_before_its_last_underscore(tmp_path: Path) -> None:
    amc = _write_pair(tmp_path / "subjects" / "01", "01.asf", "01_01.amc")
    (amc.parent / "02.asf").write_text(":version 1.10\n")  # another skeleton, not chosen
    assert find_skeleton(amc) == amc.parent / "01.asf"
    motion = read_motion(amc)
    assert motion.n_frames == 4 and motion.meta["skeleton_file"] == str(amc.parent / "01.asf")


def test_pairing_prefers_the_same_name_then_longer_prefixes(tmp_path: Path) -> None:
    amc = Path("HDM_bd_walk_001_120.amc")
    assert skeleton_candidates(amc) == [
        "HDM_bd_walk_001_120.asf", "HDM_bd_walk_001.asf", "HDM_bd_walk.asf", "HDM_bd.asf",
        "HDM.asf",
    ]  # fmt: skip
    amc = _write_pair(tmp_path, "HDM_bd.asf", "HDM_bd_walk_001_120.amc")
    (tmp_path / "HDM_tr.asf").write_text(":version 1.10\n")
    assert find_skeleton(amc) == tmp_path / "HDM_bd.asf"
    (tmp_path / "HDM_bd_walk_001_120.asf").write_bytes((tmp_path / "HDM_bd.asf").read_bytes())
    assert find_skeleton(amc) == tmp_path / "HDM_bd_walk_001_120.asf"


def test_the_only_asf_of_the_folder_is_taken(tmp_path: Path) -> None:
    amc = _write_pair(tmp_path, "skeleton.ASF", "take.amc")
    assert find_skeleton(amc) == tmp_path / "skeleton.ASF"
    assert read_motion(amc).n_frames == 4


def test_a_missing_or_ambiguous_skeleton_names_the_amc_and_what_was_looked_for(
    tmp_path: Path,
) -> None:
    amc = tmp_path / "01_02.amc"
    amc.write_bytes(_cmu(2)[1])
    with pytest.raises(MotionFormatError, match=r"looked for 01_02\.asf or 01\.asf") as info:
        read_motion(amc)
    assert info.value.file == str(amc) and "no .asf file" in info.value.reason
    (tmp_path / "a.asf").write_text(":version 1.10\n")
    (tmp_path / "b.asf").write_text(":version 1.10\n")
    with pytest.raises(MotionFormatError, match=r"ambiguous.*2 \.asf files \(a\.asf, b\.asf\)"):
        read_motion(amc)


def test_an_explicit_skeleton_overrides_pairing(tmp_path: Path) -> None:
    amc = _write_pair(tmp_path, "01.asf", "01_01.amc")
    (tmp_path / "01.asf").write_text("not a skeleton\n")
    own = tmp_path / "elsewhere.asf"
    own.write_bytes(_cmu()[0])
    assert read_motion(amc, skeleton=own).n_frames == 4
    assert read_motion(amc, skeleton=own.read_bytes()).n_frames == 4
    with pytest.raises(MotionFormatError, match="expected a keyword") as info:
        read_motion(amc)
    assert info.value.file == str(tmp_path / "01.asf") and info.value.line == 1


def test_bytes_need_a_skeleton() -> None:
    asf, amc = _cmu(3)
    with pytest.raises(MotionFormatError, match="needs its ASF skeleton") as info:
        read_motion(amc, name="01_01.amc")
    assert info.value.file == "01_01.amc"
    assert read_motion(amc, name="01_01.amc", skeleton=asf).n_frames == 3
    assert read_motion(amc, skeleton=read_asf(asf)).n_frames == 3  # sniffed, parsed skeleton
    with pytest.raises(MotionFormatError) as bad:
        read_motion(amc, name="x.amc", skeleton=b":root\n  order TQ\n")
    assert bad.value.file == "<skeleton>" and bad.value.line == 2


def test_amc_content_is_sniffed_and_asf_content_is_named(tmp_path: Path) -> None:
    assert sniff_format("#!OML:ASF F:\\x.asf\n:FULLY-SPECIFIED\n:DEGREES\n1\n") == "asf-amc"
    assert sniff_format(":degrees\n1\nroot 0 0 0\n") == "asf-amc"
    assert sniff_format(":version 1.10\n") is None
    assert detect_format(b"1\n", name="take.AMC") == "asf-amc"
    path = tmp_path / "01.asf"
    path.write_bytes(_cmu()[0])
    with pytest.raises(MotionFormatError, match="an ASF skeleton, not a motion") as info:
        read_motion(path)
    assert info.value.file == str(path)


def test_motion_files_lists_amc_but_not_asf(tmp_path: Path) -> None:
    amc = _write_pair(tmp_path / "lib", "01.asf", "01_01.amc")
    other = _write_pair(tmp_path / "lib" / "02", "02.asf", "02_05.amc")
    assert motion_files([tmp_path / "lib"]) == sorted([amc, other])


# ----------------------------------------------------------------------------- mapping


def test_a_cmu_style_skeleton_maps_completely_with_bone_ends() -> None:
    asf, amc = _cmu(6)
    motion = read_asf_amc(amc, skeleton=asf)
    common = map_to_common(motion)
    assert common.report.table == "cmu_asf" and common.report.complete
    sources = common.report.sources
    assert sources["ElbowLeft"] == "lhumerus" and sources["KneeRight"] == "rfemur"
    assert sources["HipLeft"] == "lhipjoint" and sources["ShoulderCenter"] == "thorax"
    elbow = motion.positions[:, motion.names.index("lhumerus")]
    np.testing.assert_array_equal(common.positions[:, skeleton.INDEX["ElbowLeft"]], elbow)
    # The elbow is the humerus's length from the shoulder (the clavicle's end).
    shoulder = motion.positions[:, motion.names.index("lclavicle")]
    np.testing.assert_allclose(np.linalg.norm(elbow - shoulder, axis=1), 5.1 * 2.54 / 0.45)


def test_a_cmu_style_pair_goes_through_the_whole_chain(tmp_path: Path) -> None:
    amc = _write_pair(tmp_path, "86.asf", "86_01.amc")
    normalised = read_normalised(amc)
    assert normalised.transform.units == "cm" and normalised.transform.up.label == "+Y"
    assert normalised.positions.shape == (4, skeleton.N_JOINTS, 3)


def test_a_skeleton_with_other_names_maps_by_its_structure() -> None:
    """Parents and the rest pose let the structural mapper find the joints without names."""
    names = {b.name: f"seg{i}" for i, b in enumerate(CMU_BONES)}
    bones = [replace(b, name=names[b.name], parent=names.get(b.parent, "root")) for b in CMU_BONES]
    frames = amc_text(random_frames(bones, 8, seed=3)).encode()
    motion = read_asf_amc(frames, skeleton=asf_text(bones).encode())
    assert motion.skeleton is None
    common = map_to_common(motion)
    assert common.report.table == "structure" and common.report.complete
    expected = {"KneeLeft": "lfemur", "ElbowRight": "rhumerus", "HipLeft": "lhipjoint",
                "AnkleRight": "rtibia"}  # fmt: skip
    for joint, bone in expected.items():
        assert common.report.sources[joint] == names[bone], joint
    assert common.report.sources["HipCenter"] == "root"


def test_a_skeleton_without_cmu_names_declares_no_table() -> None:
    bones = [Bone("spine", "root", (0, 1, 0), 4.0, dofs=("rx",))]
    motion = read_asf_amc(
        amc_text(random_frames(bones, 2)).encode(), skeleton=asf_text(bones).encode()
    )
    assert motion.skeleton is None


# ----------------------------------------------------------------------------- errors

# (text replaced, replacement, reason, line of the error in the changed SMALL_ASF)
ASF_ERRORS = [
    ("    a b\n", "    a c\n", "bone 'c', never defined", 35),
    ("    root a\n", "    root a\n    root b\n", "second parent (first on line 35)", 36),
    ("    root a\n", "    b a\n", "cycle: a → b → a", 34),
    ("    a b\n", "    b b\n", "cycle: b → b", 35),
    ("    name b\n", "    name a\n", "'a' is defined twice", 24),
    ("    dof rz\n", "    dof rq\n", "unknown dof 'rq'", 30),
    ("    dof rz\n", "    dof rz RZ\n", "appears twice", 30),
    ("limits (-180 180)", "limits (-180 180) (1 2)", "limits has 8 numbers", 20),
    ("    length 2\n", "    length nan\n", "length must be a finite number", 17),
    ("    length 2\n", "    length -2\n", "must not be negative", 17),
    ("direction 0 1 0", "direction 0 one 0", "direction must be a number", 16),
    ("direction 0 1 0", "direction 0 0 0", "a length but a zero direction", 16),
    ("direction 0 1 0", "direction 0 1", "direction needs 3 numbers", 16),
    ("    dof rz\n", "    dof rz\n    colour red\n", "unknown bone field 'colour'", 31),
    ("    dof rz\n  end\n", "    dof rz\n", "begins on line 24 has no 'end'", 30),
    ("order TX TY TZ RX RY RZ", "order TX TY TQ", "unknown root order 'tq'", 8),
    ("    name b\n", "    name root\n", "cannot be named 'root'", 26),
    ("axis 0 0 0 XYZ\n    dof rz", "axis 0 0 0 XYQ\n    dof rz", "order of X, Y and Z", 29),
    ("  length 1.0\n", "  length 0\n", "units length must be positive", 5),
    ("  angle deg\n", "  angle grad\n", "deg or rad", 6),
    (":name small\n", ":name small\nhello\n", "unexpected 'hello' after :name", 3),
    (":root\n", ":units\n:root\n", "a second :units section", 7),
    ("    a b\n  end\n", "    a b\n", "the :hierarchy section has no 'end'", 35),
    ("  begin\n    root a", "    root a", "expected 'begin', found 'root'", 33),
    ("  begin\n    id 1\n", "    id 1\n", "expected 'begin' of a bone, found 'id'", 13),
]


@pytest.mark.parametrize(("old", "new", "message", "line"), ASF_ERRORS)
def test_asf_errors_name_the_file_and_line(old: str, new: str, message: str, line: int) -> None:
    assert old in SMALL_ASF
    text = SMALL_ASF.replace(old, new, 1)
    with pytest.raises(MotionFormatError) as info:
        read_asf_amc(SMALL_AMC.encode(), skeleton=text.encode())
    assert message in info.value.reason
    assert (info.value.file, info.value.line) == ("<skeleton>", line)


def test_asf_without_root_or_hierarchy() -> None:
    no_root = SMALL_ASF.replace(SMALL_ASF[SMALL_ASF.index(":root") : SMALL_ASF.index(":bone")], "")
    with pytest.raises(MotionFormatError, match="no :root section"):
        read_asf(no_root.encode())
    with pytest.raises(MotionFormatError, match="no :hierarchy section"):
        read_asf(SMALL_ASF[: SMALL_ASF.index(":hierarchy")].encode())
    unlinked = SMALL_ASF.replace("    a b\n", "")
    with pytest.raises(MotionFormatError, match="'b' is not connected to the root") as info:
        read_asf(unlinked.encode())
    assert info.value.line == _line_of(unlinked, "id 2") - 1


# (text replaced, replacement, reason, line of the error in the changed SMALL_AMC)
AMC_ERRORS = [
    ("b 5\n", "b 5 6\n", "bone 'b' has 2 values, its dof declare 1", 6),
    ("b 5\n", "b nan\n", "must be a finite number", 6),
    ("b 5\n", "b -inf\n", "must be a finite number", 6),
    ("b 5\n", "b five\n", "must be a number, found 'five'", 6),
    ("b 5\n", "c 5\n", "unknown bone 'c'", 6),
    ("b 5\n", "", "frame 1 has no values for 'b'", 3),
    ("b 5\n", "b 5\nb 5\n", "'b' appears twice in frame 1", 7),
    ("2\n", "3\n", "frame 3 follows frame 1", 7),
    ("2\n", "2.5\n", "a frame number is a whole number", 7),
    ("1\nroot", "root 0 0 0 0 0 0\n1\nroot", "before the first frame number", 3),
    (":DEGREES\n", ":DEGREES\n:SPEED 2\n", "unknown AMC keyword ':SPEED 2'", 3),
    ("b 6\n", "b 6\n:RADIANS\n", ":RADIANS after the first frame", 11),
    (":DEGREES\n", ":DEGREES\n:RADIANS\n", "both :DEGREES and :RADIANS", 3),
]


@pytest.mark.parametrize(("old", "new", "message", "line"), AMC_ERRORS)
def test_amc_errors_name_the_file_and_line(old: str, new: str, message: str, line: int) -> None:
    assert old in SMALL_AMC
    text = SMALL_AMC.replace(old, new, 1)
    with pytest.raises(MotionFormatError) as info:
        read_asf_amc(text.encode(), name="small.amc", skeleton=SMALL_ASF.encode())
    assert message in info.value.reason
    assert (info.value.file, info.value.line) == ("small.amc", line)


def test_a_line_of_a_bone_without_dof_does_not_stand_in_for_a_missing_bone() -> None:
    bone_c = "  begin\n    id 3\n    name c\n    direction 0 0 1\n    length 1\n  end\n"
    asf = SMALL_ASF.replace(":hierarchy", bone_c + ":hierarchy").replace("a b\n", "a b c\n")
    with_c = SMALL_AMC.replace("b 5\n", "b 5\nc\n")
    assert read_asf_amc(with_c.encode(), skeleton=asf.encode()).n_frames == 2
    with pytest.raises(MotionFormatError, match="frame 1 has no values for 'b'") as info:
        read_asf_amc(SMALL_AMC.replace("b 5\n", "c\n").encode(), skeleton=asf.encode())
    assert info.value.line == 3


def test_an_amc_without_frames() -> None:
    with pytest.raises(MotionFormatError, match="no frames") as info:
        read_asf_amc(b":FULLY-SPECIFIED\n:DEGREES\n", skeleton=SMALL_ASF.encode())
    assert info.value.line == 2


@pytest.mark.parametrize(
    ("limits", "message", "in_asf"),
    [
        (ReadLimits(max_joints=2), "more than 2 joints", True),
        (ReadLimits(max_depth=2), "nested deeper than 2", True),
        (ReadLimits(max_channels_per_joint=2), "6 degrees of freedom, at most 2", True),
        (ReadLimits(max_frames=1), "2 frames found, the limit is 1", False),
        (ReadLimits(max_values=10), "2 frames x 10 values", False),
        (ReadLimits(max_line_chars=20), "longer than 20 characters", True),
        (ReadLimits(max_bytes=100), "bytes, the limit is 100", True),
        (ReadLimits(max_lines=10), "11 lines, the limit is 10", False),
    ],
)
def test_limits_apply_to_both_files(limits: ReadLimits, message: str, in_asf: bool) -> None:
    with pytest.raises(LimitExceededError, match=message) as info:
        read_asf_amc(
            SMALL_AMC.encode(), name="small.amc", skeleton=SMALL_ASF.encode(), limits=limits
        )
    assert info.value.file == ("<skeleton>" if in_asf else "small.amc")
