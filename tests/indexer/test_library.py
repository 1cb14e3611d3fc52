"""Loading labelled libraries: labels.csv tables, filters, groups, MSR file names, errors."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest

from indexer.errors import LibraryError
from indexer.library import load_labelled, parse_filters
from motion.errors import MotionFormatError
from motion.formats.msr_action3d import MSR_JOINTS
from motion.mapping import map_to_common
from motion.pipeline import to_points
from motion.sample_data import CLASSES, generate_clip, generate_library
from motion.skeleton import INDEX

CLIPS_PER_CLASS = 2
COMMON_OF_MSR = dict(
    zip(
        MSR_JOINTS,
        (
            "ShoulderLeft", "ShoulderRight", "ShoulderCenter", "Spine", "HipLeft", "HipRight",
            "HipCenter", "ElbowLeft", "ElbowRight", "WristLeft", "WristRight", "HandLeft",
            "HandRight", "KneeLeft", "KneeRight", "AnkleLeft", "AnkleRight", "FootLeft",
            "FootRight", "Head",
        ),
        strict=True,
    )
)  # fmt: skip


@pytest.fixture(scope="module")
def sample(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sample")
    generate_library(out, clips_per_class=CLIPS_PER_CLASS, seed=0)
    return out


def _labels_csv(folder: Path) -> list[dict[str, str]]:
    with (folder / "labels.csv").open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _write_csv(path: Path, header: list[str], rows: list[list[str]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)
    return path


def _write_msr(path: Path, label: str, seed: int) -> None:
    """An MSR Action3D Real3D file (metres, MSR joint order) of a generated clip."""
    common = map_to_common(to_points(generate_clip(label, np.random.default_rng(seed))))
    rows = common.positions[:, [INDEX[COMMON_OF_MSR[j]] for j in MSR_JOINTS]] / 100.0
    lines = [f"{x:.6f} {y:.6f} {z:.6f} 1" for x, y, z in rows.reshape(-1, 3)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


# --- tables --------------------------------------------------------------------------------------


def test_loads_a_generated_library_with_its_labels_csv(sample: Path) -> None:
    library = load_labelled(sample, progress=False)
    rows = _labels_csv(sample)
    assert len(library) == len(CLASSES) * CLIPS_PER_CLASS == len(rows)
    assert library.labels == [r["label"] for r in rows]
    assert [p.name for p in library.paths] == [r["file"] for r in rows]
    assert library.classes == sorted(CLASSES)
    assert library.groups is None and library.skipped == []
    assert all(m.mode == "clip" for m in library.motions)
    assert library.motions[0].frame_vectors().shape[1] == 63
    # The same with the table given explicitly, or as the source itself, or in frame mode.
    assert load_labelled(sample, sample / "labels.csv", progress=False).labels == library.labels
    assert load_labelled(sample / "labels.csv", progress=False).labels == library.labels
    framed = load_labelled(sample, mode="frame", progress=True)
    assert all(m.mode == "frame" for m in framed.motions)


def test_files_resolve_relative_to_the_table_then_to_src(sample: Path, tmp_path: Path) -> None:
    table = _write_csv(
        tmp_path / "elsewhere" / "table.csv", ["file", "label"], [["walk_00.bvh", "walk"]]
    )
    library = load_labelled(sample, table, progress=False)
    assert library.paths == [sample / "walk_00.bvh"]
    # A file beside the table wins over one of the same name in src.
    shutil.copy(sample / "run_00.bvh", tmp_path / "elsewhere" / "walk_00.bvh")
    library = load_labelled(sample, table, progress=False)
    assert library.paths == [tmp_path / "elsewhere" / "walk_00.bvh"]


@pytest.fixture()
def nested(sample: Path, tmp_path: Path) -> Path:
    """A Bandai-like layout: ``root/labels.csv`` lists ``set-*/data/*.bvh`` with more columns."""
    rows = []
    for k, row in enumerate(_labels_csv(sample)):
        dataset = f"set-{k % 2 + 1}"
        target = tmp_path / "root" / dataset / "data" / row["file"]
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(sample / row["file"], target)
        rows.append([f"{dataset}/data/{row['file']}", dataset, row["label"], f"g{k % 3}"])
    header = ["file", "dataset", "content", "session_group"]
    _write_csv(tmp_path / "root" / "labels.csv", header, rows)
    return tmp_path / "root"


def test_filters_and_group_column(nested: Path) -> None:
    library = load_labelled(
        nested,
        label_column="content",
        group_column="session_group",
        filters={"dataset": "set-2"},
        progress=False,
    )
    assert len(library) == len(CLASSES) * CLIPS_PER_CLASS // 2
    assert all(p.parent.parent.name == "set-2" for p in library.paths)
    assert library.groups is not None and set(library.groups) == {"g0", "g1", "g2"}
    everything = load_labelled(nested, label_column="content", progress=False)
    assert len(everything) == len(CLASSES) * CLIPS_PER_CLASS
    both = load_labelled(
        nested, label_column="content", filters={"dataset": "set-1", "content": "walk"}
    )
    assert both.labels == ["walk"]


def test_parse_filters() -> None:
    assert parse_filters(["dataset=dataset-2", " style = normal "]) == {
        "dataset": "dataset-2",
        "style": "normal",
    }
    assert parse_filters(["note=a=b"]) == {"note": "a=b"}
    for bad in ("dataset", "=x"):
        with pytest.raises(ValueError, match="COLUMN=VALUE"):
            parse_filters([bad])


# --- errors --------------------------------------------------------------------------------------


def test_a_missing_listed_file_is_a_clear_error(sample: Path, tmp_path: Path) -> None:
    table = _write_csv(
        tmp_path / "labels.csv",
        ["file", "label"],
        [["walk_00.bvh", "walk"], ["walk_99.bvh", "walk"]],
    )
    with pytest.raises(LibraryError, match=r"labels\.csv:3: .*'walk_99\.bvh' not found"):
        load_labelled(sample, table, progress=False)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"label_column": "content"}, "no column 'content'; the columns are file, label"),
        ({"group_column": "subject"}, "no column 'subject'"),
        ({"filters": {"dataset": "x"}}, "no column 'dataset'"),
        ({"filters": {"label": "nothing"}}, "no clip left after the filters label=nothing"),
    ],
)
def test_unusable_columns_and_filters(
    sample: Path, kwargs: dict[str, object], message: str
) -> None:
    with pytest.raises(LibraryError, match=message):
        load_labelled(sample, progress=False, **kwargs)  # type: ignore[arg-type]


def test_an_empty_label_is_an_error(sample: Path, tmp_path: Path) -> None:
    table = _write_csv(tmp_path / "t.csv", ["file", "label"], [["walk_00.bvh", " "]])
    with pytest.raises(LibraryError, match=r"t\.csv:2: empty 'label' for walk_00\.bvh"):
        load_labelled(sample, table, progress=False)


def test_a_folder_without_labels_is_an_error(tmp_path: Path) -> None:
    (tmp_path / "clip.bvh").write_text("HIERARCHY\n", encoding="utf-8")
    with pytest.raises(LibraryError, match=r"no labels\.csv and no file named by a known scheme"):
        load_labelled(tmp_path, progress=False)
    with pytest.raises(LibraryError, match="not a folder"):
        load_labelled(tmp_path / "missing", progress=False)
    with pytest.raises(LibraryError, match="labels CSV not found"):
        load_labelled(tmp_path, tmp_path / "nope.csv", progress=False)


def test_unreadable_files_raise_the_domain_error(sample: Path, tmp_path: Path) -> None:
    library = tmp_path / "lib"
    library.mkdir()
    shutil.copy(sample / "walk_00.bvh", library / "walk_00.bvh")
    (library / "broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n", encoding="utf-8")
    _write_csv(
        library / "labels.csv",
        ["file", "label"],
        [["walk_00.bvh", "walk"], ["broken.bvh", "walk"]],
    )
    with pytest.raises(MotionFormatError) as caught:
        load_labelled(library, progress=False)
    assert not isinstance(caught.value, LibraryError)
    assert any("broken.bvh" in note for note in caught.value.__notes__)
    loaded = load_labelled(library, progress=False, skip_unreadable=True)
    assert [p.name for p in loaded.paths] == ["walk_00.bvh"] and loaded.labels == ["walk"]
    assert [p.name for p, _ in loaded.skipped] == ["broken.bvh"]


# --- MSR Action3D file names ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def msr(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("msr")
    for action, label in ((1, "wave"), (13, "squat")):
        for subject in (1, 2):
            name = f"a{action:02d}_s{subject:02d}_e01_skeleton3D.txt"
            _write_msr(folder / name, label, seed=action * 10 + subject)
    (folder / "README.txt").write_text("not a recording\n", encoding="utf-8")
    return folder


def test_msr_labels_come_from_file_names(msr: Path) -> None:
    library = load_labelled(msr, label_column="action", group_column="subject", progress=False)
    assert library.labels == ["a01", "a01", "a13", "a13"]
    assert library.groups == ["s01", "s02", "s01", "s02"]
    assert all(m.fps == 15.0 for m in library.motions)
    by_subject = load_labelled(msr, label_column="subject", filters={"action": "a13"})
    assert by_subject.labels == ["s01", "s02"]


def test_msr_names_have_no_label_column(msr: Path) -> None:
    with pytest.raises(LibraryError, match="no column 'label'; the columns are file, action"):
        load_labelled(msr, progress=False)
