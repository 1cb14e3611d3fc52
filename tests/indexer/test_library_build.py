"""Building and adding in two steps: encoding without the lock, committing under it (issue 19).

What is pinned: the split path stores exactly what the models encode (the old path's
definition), reports what the old one reported in the same order, and a bundle learned on a
seeded sample and filled in shards holds the same encodings as one built in one go.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from indexer.bundle import IndexBundle
from indexer.library_build import (
    BuildReport,
    add_encoded,
    add_to_index,
    build_index,
    create_bundle,
    encode_files,
    learn_models,
    load_models,
    model_fingerprint,
)
from indexer.library_index import load_clip, motion_files
from indexer.retrieval_eval import learning_sample
from motion.formats.bvh import read_bvh, write_bvh
from motion.sample_data import generate_library

Stored = dict[str, tuple[np.ndarray, np.ndarray, tuple[np.ndarray, ...], tuple[np.ndarray, ...]]]


def stored(index: Path) -> Stored:
    """Per source file: the vector, the sequence, the STPM parts and the bag of a bundle."""
    with IndexBundle.open(index) as bundle:
        out: Stored = {}
        for record in bundle.clips():
            i = record.id
            out[Path(record.source_path).name] = (
                bundle.vectors([i])[0].copy(),
                np.asarray(bundle.sequence(i)).copy(),
                tuple(np.asarray(a).copy() for a in bundle.extra("stpm", i)),
                tuple(np.asarray(a).copy() for a in bundle.extra("bag", i)),
            )
        return out


def assert_same_models(a: Path, b: Path) -> None:
    """The two bundles' models have the same learned arrays (the files' bytes differ: zip
    entries carry their time)."""
    (ma, _), (mb, _) = load_models(a), load_models(b)
    np.testing.assert_array_equal(ma.sequences.components_, mb.sequences.components_)
    np.testing.assert_array_equal(ma.sequences.mean_, mb.sequences.mean_)
    assert ma.pyramid is not None and mb.pyramid is not None
    np.testing.assert_array_equal(
        ma.pyramid.dictionary_.components_, mb.pyramid.dictionary_.components_
    )


def assert_same(a: Stored, b: Stored) -> None:
    assert sorted(a) == sorted(b)
    for name in a:
        for x, y in zip(a[name][:2], b[name][:2], strict=True):
            np.testing.assert_array_equal(x, y, err_msg=name)
        for parts_x, parts_y in zip(a[name][2:], b[name][2:], strict=True):
            for x, y in zip(parts_x, parts_y, strict=True):
                np.testing.assert_array_equal(x, y, err_msg=name)


@pytest.fixture(scope="module")
def extra(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Eight clips that are not in the ``built`` bundle, one unreadable file, one 1-frame clip."""
    root = Path(tmp_path_factory.mktemp("extra"))
    generate_library(root, clips_per_class=1, seed=99)
    (root / "labels.csv").unlink()
    (root / "aa_broken.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")
    one = read_bvh(root / "wave_00.bvh")
    one.values = one.values[:1]
    write_bvh(one, root / "ab_one_frame.bvh")
    return root


def test_added_clips_hold_what_the_models_encode(
    built: tuple[Path, Path], extra: Path, tmp_path: Path
) -> None:
    _, index = built
    copy = tmp_path / "index"
    shutil.copytree(index, copy)
    model, _ = load_models(copy)
    report = add_to_index([extra], copy, progress=False)
    assert len(report.added) == 8 and not report.duplicates
    # The old order: the unreadable files first, then the clips too short to encode.
    assert [Path(f).name for f, _ in report.skipped] == ["aa_broken.bvh", "ab_one_frame.bvh"]
    assert set(report.stages) == {"encode", "encode_cpu", "commit"}
    held = stored(copy)
    for path in sorted(extra.glob("*_0*.bvh")):
        code = model.encode(load_clip(path).motion)
        vector, sequence, stpm, bag = held[path.name]
        np.testing.assert_array_equal(vector, code.embedding)
        np.testing.assert_array_equal(sequence, code.sequence)
        assert code.descriptor is not None and code.bag is not None
        np.testing.assert_array_equal(stpm[0], code.descriptor.keys)
        np.testing.assert_array_equal(stpm[1], code.descriptor.values)
        np.testing.assert_array_equal(bag[0], code.bag.astype(np.float32))


def test_encoding_then_committing_is_adding(
    built: tuple[Path, Path], extra: Path, tmp_path: Path
) -> None:
    lib, index = built
    one, two = tmp_path / "one", tmp_path / "two"
    shutil.copytree(index, one)
    shutil.copytree(index, two)
    files = [*motion_files([extra]), lib / "walk_00.bvh"]  # the last one is in already
    labels = {(extra / "kick_00.bvh").resolve(): "kick"}
    added = add_to_index(files, one, labels=labels, tags=["t"], progress=False)
    model, models = load_models(two)
    batch = encode_files(files, model, models=models)
    assert batch.files == files and len(batch.clips) == 9 and batch.seconds > 0
    assert [Path(f).name for f, _ in batch.unreadable] == ["aa_broken.bvh"]
    assert [Path(f).name for f, _ in batch.too_short] == ["ab_one_frame.bvh"]
    committed = add_encoded(two, batch, labels=labels, tags=["t"])

    def comparable(report: BuildReport) -> dict[str, object]:
        return {k: v for k, v in report.as_dict().items() if k not in ("seconds", "stages_s")}

    assert comparable(committed) == comparable(added)
    assert committed.duplicates == added.duplicates and len(committed.duplicates) == 1
    assert_same(stored(one), stored(two))
    with IndexBundle.open(one) as a, IndexBundle.open(two) as b:
        ra = [(r.source_path, r.label, r.tags, r.content_hash) for r in a.clips()]
        rb = [(r.source_path, r.label, r.tags, r.content_hash) for r in b.clips()]
    assert ra == rb
    assert ("kick" in {r[1] for r in ra}) and all(r[2] == ("t",) for r in ra[-8:])


def test_a_batch_encoded_before_a_rebuild_is_encoded_again_with_the_new_models(
    built: tuple[Path, Path], extra: Path, tmp_path: Path
) -> None:
    lib, index = built
    target = tmp_path / "index"
    shutil.copytree(index, target)
    model, models = load_models(target)
    batch = encode_files([extra / "run_00.bvh", extra / "jump_00.bvh"], model, models=models)
    # Meanwhile the bundle is rebuilt with models learned on four clips only.
    build_index([lib], target, learn_on=4, seed=7, progress=False)
    new_model, new_models = load_models(target)
    with IndexBundle.open(target) as bundle:
        assert model_fingerprint(bundle.manifest) == new_models != models
    report = add_encoded(target, batch)
    assert len(report.added) == 2
    held = stored(target)
    for name in ("run_00.bvh", "jump_00.bvh"):
        code = new_model.encode(load_clip(extra / name).motion)
        np.testing.assert_array_equal(held[name][0], code.embedding)


def test_learning_on_a_sample_is_seeded(built: tuple[Path, Path]) -> None:
    lib, _ = built
    files = motion_files([lib])
    chosen = []
    for seed in (3, 3, 4):
        report = BuildReport()
        learned = learn_models(files, report, learn_on=5, seed=seed, progress=False)
        assert len(learned.clips) == 5 and set(report.stages) == {"learn"}
        chosen.append(sorted(learned.clips))
    assert chosen[0] == chosen[1] != chosen[2]
    with pytest.raises(ValueError, match="learn_on"):
        learn_models(files, BuildReport(), learn_on=0, progress=False)
    # `mocap eval retrieval --learn-on` draws the same sample of a readable library
    evaluated = [files[i] for i in learning_sample(len(files), 5, 3)]
    assert sorted(evaluated) == chosen[0]
    assert learning_sample(len(files), None, 3) == learning_sample(len(files), 99, 3)
    with pytest.raises(ValueError, match="learn_on"):
        learning_sample(len(files), 0, 3)


def test_a_sample_skips_unreadable_files_and_still_learns_on_n(extra: Path) -> None:
    files = [extra / "aa_broken.bvh", *sorted(extra.glob("*_00.bvh"))[:3]]
    report = BuildReport()
    learned = learn_models(files, report, learn_on=3, seed=0, progress=False)
    assert len(learned.clips) == 3
    assert learned.unreadable == {extra / "aa_broken.bvh"}
    assert [Path(f).name for f, _ in report.skipped] == ["aa_broken.bvh"]


def test_a_bundle_filled_in_shards_equals_one_built_in_one_go(
    built: tuple[Path, Path], tmp_path: Path
) -> None:
    lib, _ = built
    whole = tmp_path / "whole"
    report = build_index([lib], whole, learn_on=8, seed=2, progress=False)
    assert len(report.added) == 24 and set(report.stages) == {"learn", "encode", "commit"}
    files = motion_files([lib])
    learned = learn_models(files, BuildReport(), learn_on=8, seed=2, progress=False)
    sharded = tmp_path / "sharded"
    create_bundle(sharded, learned.model)
    with IndexBundle.open(sharded) as empty, IndexBundle.open(whole) as full:
        assert len(empty) == 0
        assert empty.method == full.method
    assert_same_models(sharded, whole)
    for shard in (files[12:], files[:12]):  # in any order
        assert len(add_to_index(shard, sharded, progress=False).added) == 12
    assert_same(stored(whole), stored(sharded))


def test_learning_on_every_clip_is_the_default(built: tuple[Path, Path], tmp_path: Path) -> None:
    lib, index = built
    again = tmp_path / "again"
    build_index([lib], again, learn_on=1000, progress=False)
    assert_same_models(index, again)
    assert_same(stored(index), stored(again))
