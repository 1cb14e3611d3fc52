"""Index bundles built from motion files: build, search, add without relearning, remove."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from indexer.bundle import IndexBundle, hash_file
from indexer.catalog import ClipFilter
from indexer.errors import CorruptBundleError, QueryTooShortError
from indexer.library_build import add_to_index, remove_from_index
from indexer.library_index import LibraryIndex, load_clip, motion_hash
from indexer.methods import METHODS
from motion.formats.asf_amc import DEFAULT_FPS, write_asf_amc
from motion.formats.bvh import write_bvh
from motion.sample_data import generate_clip, generate_library
from tests.support.asf_amc import at_rate


def test_every_method_finds_the_query_clip_first(built: tuple[Path, Path]) -> None:
    lib, index = built
    query = load_clip(lib / "kick_01.bvh").motion
    with LibraryIndex(index) as library:
        for method in METHODS:
            hits, timings = library.search(query, k=5, method=method)
            assert hits[0].source_path.endswith("kick_01.bvh"), method
            assert hits[0].label == "kick"
            assert timings["total_ms"] > 0


def test_filters_and_exclusion(built: tuple[Path, Path]) -> None:
    lib, index = built
    query = load_clip(lib / "walk_00.bvh").motion
    with LibraryIndex(index) as library:
        hits, _ = library.search(query, k=50, filters=ClipFilter(label="run"))
        assert hits and {h.label for h in hits} == {"run"}
        first, _ = library.search(query, k=1)
        hits, _ = library.search(query, k=3, exclude=[first[0].id])
        assert first[0].id not in {h.id for h in hits}


def test_add_keeps_the_models_and_duplicates_are_reported(
    built: tuple[Path, Path], tmp_path: Path
) -> None:
    lib, index = built
    copy = tmp_path / "index"
    copy_bundle(index, copy)
    before = IndexBundle.open(copy)
    model_sha = before.manifest["files"]
    before.close()
    extra = tmp_path / "extra"
    generate_library(extra, clips_per_class=1, seed=99)
    report = add_to_index([extra / "clap_00.bvh", lib / "walk_00.bvh"], copy, progress=False)
    assert len(report.added) == 1 and len(report.duplicates) == 1
    with IndexBundle.open(copy) as after:
        assert len(after) == 25
        for name, entry in model_sha.items():
            if name.startswith("model/"):
                assert after.manifest["files"][name] == entry
    assert remove_from_index(report.added, copy) == 1
    with IndexBundle.open(copy) as after:
        assert len(after) == 24


def copy_bundle(src: Path, dst: Path) -> None:
    import shutil

    shutil.copytree(src, dst)


def test_a_damaged_bundle_is_refused(built: tuple[Path, Path], tmp_path: Path) -> None:
    _, index = built
    copy = tmp_path / "index"
    copy_bundle(index, copy)
    target = next(p for p in (copy / "model").iterdir())
    data = bytearray(target.read_bytes())
    data[len(data) // 2] ^= 0xFF
    target.write_bytes(bytes(data))
    with pytest.raises(CorruptBundleError):
        LibraryIndex(copy)


def test_a_bundle_from_before_stretch_matching_ranks_whole_clips(
    built: tuple[Path, Path], tmp_path: Path
) -> None:
    _, index = built
    with LibraryIndex(index) as library:
        assert library.params.subsequence_ratio == 2.0
    copy = tmp_path / "index"
    copy_bundle(index, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    for name in ("subsequence_ratio", "subsequence_hop_s", "subsequence_reduce"):
        del manifest["method"]["ranking"][name]
    (copy / "manifest.json").write_text(json.dumps(manifest))
    with LibraryIndex(copy) as library:
        assert library.params.subsequence_ratio is None


def test_a_one_frame_query_is_a_typed_error(built: tuple[Path, Path]) -> None:
    lib, index = built
    query = load_clip(lib / "walk_00.bvh").motion
    one = type(query)(
        **{
            **query.__dict__,
            "positions": query.positions[:1],
            "root_trajectory": query.root_trajectory[:1],
            "tracking": query.tracking[:1],
            "filled": query.filled[:1],
            "valid": query.valid[:1],
        }
    )
    with LibraryIndex(index) as library, pytest.raises(QueryTooShortError):
        library.search(one, k=3, method="stpm")
    assert np.isfinite(query.positions).all()


def test_one_amc_under_two_skeletons_is_two_motions(tmp_path: Path) -> None:
    """The content hash of an AMC covers its ASF: the same frames under another skeleton file
    are not a duplicate of the first."""
    clip = at_rate(generate_clip("walk", np.random.default_rng(1)), DEFAULT_FPS)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    asf, amc = write_asf_amc(clip, tmp_path / "a" / "w.asf", tmp_path / "a" / "w_01.amc")
    other, _ = write_asf_amc(clip, tmp_path / "b" / "w.asf", tmp_path / "b" / "w_01.amc", units="m")
    first = load_clip(amc)
    assert first.content_hash == motion_hash(amc, skeleton=asf) != hash_file(amc)
    assert load_clip(amc, skeleton=other).content_hash != first.content_hash
    bvh = tmp_path / "w.bvh"
    write_bvh(clip, bvh)
    assert load_clip(bvh).content_hash == hash_file(bvh)
