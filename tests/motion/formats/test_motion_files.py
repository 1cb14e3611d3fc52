"""motion_files / format_suffixes: finding the motion files named by files and folders."""

from __future__ import annotations

from pathlib import Path

import pytest

from motion.formats import (
    FORMATS,
    MOTION_SUFFIXES,
    format_suffixes,
    looks_like_motion,
    motion_files,
    split_motion_files,
)


def touch(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("")
    return path


def test_every_format_has_a_suffix_and_every_suffix_a_format() -> None:
    assert sorted(MOTION_SUFFIXES) == [".amc", ".bvh", ".jsonl", ".ndjson", ".trc", ".txt"]
    assert format_suffixes(*FORMATS) == MOTION_SUFFIXES
    assert all(format_suffixes(fmt) for fmt in FORMATS)


def test_format_suffixes_of_a_subset() -> None:
    assert format_suffixes("bvh", "trc") == {".bvh", ".trc"}
    assert format_suffixes("kinect-jsonl", "msr-action3d") == {".jsonl", ".ndjson", ".txt"}
    assert format_suffixes() == frozenset()


def test_format_suffixes_refuses_an_unknown_format() -> None:
    with pytest.raises(ValueError, match="'fbx'"):
        format_suffixes("bvh", "fbx")


def test_folders_are_searched_recursively_and_sorted_in_place(tmp_path: Path) -> None:
    lib = tmp_path / "lib"
    walk = touch(lib / "b" / "walk.bvh")
    run = touch(lib / "a" / "run.TRC")
    take = touch(lib / "take.jsonl")
    msr = touch(lib / "a01_s01_e01.txt")
    amc = touch(lib / "asf" / "01_01.amc")
    touch(lib / "asf" / "01.asf")  # a skeleton, not a motion
    touch(lib / "labels.csv")
    touch(lib / "notes.md")
    first = touch(tmp_path / "first.csv")  # named directly: kept whatever its suffix
    last = tmp_path / "missing.bvh"  # named directly: kept even if it does not exist
    found = motion_files([first, lib, last])
    assert found == [first, *sorted([walk, run, take, msr, amc]), last]


def test_only_the_given_suffixes_are_taken_from_folders(tmp_path: Path) -> None:
    bvh = touch(tmp_path / "walk.bvh")
    touch(tmp_path / "take.jsonl")
    jsonl = touch(tmp_path / "other.jsonl")
    assert motion_files([tmp_path], format_suffixes("bvh")) == [bvh]
    assert motion_files([tmp_path, jsonl], {".bvh"}) == [bvh, jsonl]


def test_duplicates_are_kept_and_an_empty_folder_gives_nothing(tmp_path: Path) -> None:
    clip = touch(tmp_path / "lib" / "walk.bvh")
    (tmp_path / "empty").mkdir()
    assert motion_files([tmp_path / "lib", clip]) == [clip, clip]
    assert motion_files([tmp_path / "empty"]) == []
    assert motion_files([]) == []


def test_text_files_that_are_not_motion_are_set_apart(tmp_path: Path) -> None:
    """Issue 15: a dataset's cfg/*.txt beside its takes are not motions."""
    lib = tmp_path / "lib"
    take = lib / "a01_s01_e01_skeleton3D.txt"
    take.parent.mkdir(parents=True)
    take.write_text("0.1 0.2 2.5 1\n" * 20)
    walk = touch(lib / "walk.bvh")  # an empty .bvh: its suffix is trusted, the reader decides
    empty = touch(lib / "empty.txt")  # empty: left to the reader, which says why
    cfg = lib / "cfg" / "camera.txt"
    cfg.parent.mkdir()
    cfg.write_text("fps 30\nexposure 4\n")
    notes = lib / "notes.TXT"
    notes.write_text("recorded on a Tuesday\n")
    named = tmp_path / "named.txt"  # named directly: kept, whatever it holds
    named.write_text("not a motion\n")
    assert not looks_like_motion(cfg) and looks_like_motion(take) and looks_like_motion(walk)
    found, others = split_motion_files([lib, named])
    assert found == [take, empty, walk, named]
    assert others == sorted([cfg, notes])
