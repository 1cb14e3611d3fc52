"""Index bundles on real files: round trip, filters, updates, damage, crashes, concurrency."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from indexer import bundle as bundle_mod
from indexer.bundle import IndexBundle, Metric, hash_file
from indexer.catalog import ClipFilter
from indexer.errors import (
    BundleError,
    BundleLockedError,
    ClipNotFoundError,
    CorruptBundleError,
    DuplicateClipError,
)
from motion.errors import MotionError
from tests.support.bundles import D_SEQ, DIM, N_CLIPS, clip_kwargs, content_hash

PROJECT_ROOT = Path(__file__).resolve().parents[2]


def build(path: Path, n: int = N_CLIPS, *, metric: Metric = "l2") -> Path:
    with IndexBundle.create(
        path, method={"pipeline": "clip", "n_atoms": 16}, metric=metric, dim=DIM
    ) as writer:
        for i in range(n):
            writer.add(**clip_kwargs(i))
        (writer.model_dir / "encoder.npz").write_bytes(b"learned dictionary")
    return path


@pytest.fixture
def bundle_dir(tmp_path: Path) -> Path:
    return build(tmp_path / "lib")


def leftovers(path: Path) -> list[str]:
    return sorted(p.name for p in path.parent.iterdir() if ".tmp-" in p.name or ".old-" in p.name)


def run_python(code: str, *args: str) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT)}
    return subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(code), *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for(path: Path, proc: subprocess.Popen[str], timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        if proc.poll() is not None:
            raise AssertionError(f"subprocess ended early: {proc.communicate()[1]}")
        assert time.monotonic() < deadline, "subprocess never reached the point"
        time.sleep(0.02)


# ------------------------------------------------------------------------------ round trip


def test_round_trip_keeps_every_field_and_array(bundle_dir: Path) -> None:
    bundle = IndexBundle.open(bundle_dir)
    assert len(bundle) == N_CLIPS
    assert bundle.ids.tolist() == list(range(1, N_CLIPS + 1))
    for i in range(N_CLIPS):
        want = clip_kwargs(i)
        record = bundle.clip(i + 1)
        assert record.source_path == want["source_path"]
        assert record.content_hash == want["content_hash"]
        assert record.label == want["label"]
        assert list(record.tags) == want["tags"]
        assert (record.skeleton, record.fps, record.frames) == ("cmu", 30.0, want["frames"])
        assert record.duration_s == pytest.approx(want["frames"] / 30.0)
        np.testing.assert_array_equal(bundle.sequence(i + 1), want["sequence"])
        keys, values = bundle.extra("stpm", i + 1)
        np.testing.assert_array_equal(keys, want["extras"]["stpm"][0])
        assert keys.dtype == np.int64 and values.dtype == np.float32
    np.testing.assert_array_equal(
        bundle.vectors([3, 1]), np.stack([clip_kwargs(2)["vector"], clip_kwargs(0)["vector"]])
    )
    assert bundle.model_bytes("encoder.npz") == b"learned dictionary"
    assert bundle.method == {"pipeline": "clip", "n_atoms": 16}
    assert bundle.extra_names == ["stpm"]


def test_sequences_are_read_only_views_of_one_mapped_file(bundle_dir: Path) -> None:
    bundle = IndexBundle.open(bundle_dir)
    a, b = bundle.sequence(2), bundle.sequence(5)
    assert not a.flags.writeable and not a.flags.owndata
    assert a.base is not None and a.base is b.base  # views of the same mapped array


def test_manifest_records_checksums_versions_and_counts(bundle_dir: Path) -> None:
    manifest = json.loads((bundle_dir / "manifest.json").read_text())
    assert (manifest["format"], manifest["version"]) == ("mocap-index", 1)
    assert manifest["counts"] == {"clips": N_CLIPS}
    assert manifest["index"]["metric"] == "l2" and manifest["index"]["dim"] == DIM
    assert set(manifest["software"]) >= {"mocap-service", "numpy", "faiss", "sqlalchemy"}
    on_disk = {
        p.relative_to(bundle_dir).as_posix()
        for p in bundle_dir.rglob("*")
        if p.is_file() and p.name != "manifest.json"
    }
    assert set(manifest["files"]) == on_disk
    for name, entry in manifest["files"].items():
        assert entry["sha256"] == hash_file(bundle_dir / name)
        assert entry["bytes"] == (bundle_dir / name).stat().st_size


def test_filters_combine_label_tags_source_and_duration(bundle_dir: Path) -> None:
    bundle = IndexBundle.open(bundle_dir)

    def ids(**kw: Any) -> list[int]:
        return [c.id for c in bundle.clips(**kw)]

    # clip number i has id i + 1, label LABELS[i % 3], duration (30 + 10 i) / 30 s
    assert ids(label="run") == [2, 5, 8, 11]
    assert ids(tags=["outdoor", "fast"]) == [4, 10]
    assert ids(tags="fast") == [1, 4, 7, 10]
    assert ids(source_contains="/jump/") == [3, 6, 9, 12]
    assert ids(min_duration=2.0, max_duration=3.0) == [4, 5, 6, 7]
    assert ids(label="walk", tags=["fast"], max_duration=3.0) == [1, 4, 7]
    assert ids(label="walk", limit=2, offset=1) == [4, 7]
    assert ids(label="nothing") == []
    filters = ClipFilter(label="walk", tags=["outdoor"])
    assert bundle.ids_matching(filters).tolist() == ids(label="walk", tags=["outdoor"]) == [4, 10]
    assert bundle.ids_matching().tolist() == bundle.ids.tolist()


@pytest.mark.parametrize("metric", ["l2", "l1"])
def test_vector_search_by_metric_and_with_allowed_ids(tmp_path: Path, metric: Metric) -> None:
    bundle = IndexBundle.open(build(tmp_path / "lib", metric=metric))
    stored = np.stack([clip_kwargs(i)["vector"] for i in range(N_CLIPS)])
    query = stored[4] + 0.01
    diff = stored - query
    want = (diff**2).sum(1) if metric == "l2" else np.abs(diff).sum(1)
    ids, dist = bundle.vector_search(query, 3)
    assert ids.tolist() == (np.argsort(want)[:3] + 1).tolist()
    np.testing.assert_allclose(dist, np.sort(want)[:3], rtol=1e-5)

    ids, dist = bundle.vector_search(query, 5, allowed_ids=[2, 9, 11, 99])
    assert sorted(ids.tolist()) == [2, 9, 11]
    np.testing.assert_allclose(dist, np.sort(want[[1, 8, 10]]), rtol=1e-5)
    assert len(bundle.vector_search(query, 5, allowed_ids=[])[0]) == 0

    ids2, dist2 = bundle.vector_search(stored[:2], N_CLIPS + 2)
    assert ids2.shape == (2, N_CLIPS + 2)
    assert (ids2[:, -2:] == -1).all() and np.isinf(dist2[:, -2:]).all()
    assert ids2[:, 0].tolist() == [1, 2]


def test_unknown_ids_raise_clip_not_found(bundle_dir: Path) -> None:
    bundle = IndexBundle.open(bundle_dir)
    for call in (
        lambda: bundle.clip(99),
        lambda: bundle.sequence(99),
        lambda: bundle.extra("stpm", 0),
        lambda: bundle.vectors([1, 99]),
        lambda: bundle.records([3, 99]),
    ):
        with pytest.raises(ClipNotFoundError, match=r"99|id 0"):
            call()
    assert [r.id for r in bundle.records([5, 2])] == [5, 2]
    assert 5 in bundle and 99 not in bundle


# --------------------------------------------------------------------- duplicates, updates


def test_duplicate_content_is_detected_in_a_build_and_in_an_update(tmp_path: Path) -> None:
    path = tmp_path / "lib"
    with IndexBundle.create(path, method={}, metric="l2", dim=DIM) as writer:
        first = writer.add(**clip_kwargs(0))
        with pytest.raises(DuplicateClipError) as info:
            writer.add(**{**clip_kwargs(0), "source_path": "/elsewhere/copy.bvh"})
        assert info.value.existing_id == first
        assert "/elsewhere/copy.bvh" in str(info.value) and f"clip {first}" in str(info.value)
        writer.add(**clip_kwargs(1))
    with IndexBundle.update(path) as writer:
        with pytest.raises(DuplicateClipError) as info:
            writer.add(**clip_kwargs(1))
        assert info.value.existing_id == 2
    assert len(IndexBundle.open(path)) == 2


def test_update_adds_and_removes_without_reusing_ids(bundle_dir: Path) -> None:
    with IndexBundle.update(bundle_dir) as writer:
        writer.remove([3, N_CLIPS])  # the highest id too: it must not come back
        new_id = writer.add(**clip_kwargs(50))
        again = writer.add(**{**clip_kwargs(2), "source_path": "/re-added.bvh"})
        assert len(writer) == N_CLIPS
    assert (new_id, again) == (N_CLIPS + 1, N_CLIPS + 2)

    bundle = IndexBundle.open(bundle_dir)
    kept = [i for i in range(1, N_CLIPS + 1) if i not in (3, N_CLIPS)]
    assert bundle.ids.tolist() == [*kept, new_id, again]
    for clip_id in kept:  # compaction kept every other clip's arrays intact
        want = clip_kwargs(clip_id - 1)
        np.testing.assert_array_equal(bundle.sequence(clip_id), want["sequence"])
        np.testing.assert_array_equal(bundle.extra("stpm", clip_id)[0], want["extras"]["stpm"][0])
        np.testing.assert_array_equal(bundle.vectors([clip_id])[0], want["vector"])
    np.testing.assert_array_equal(bundle.sequence(again), clip_kwargs(2)["sequence"])
    assert bundle.clip(again).source_path == "/re-added.bvh"
    with pytest.raises(ClipNotFoundError):
        bundle.clip(3)
    hits, _ = bundle.vector_search(clip_kwargs(2)["vector"], N_CLIPS + 5)
    assert 3 not in hits.tolist() and again in hits.tolist()
    assert bundle.model_bytes("encoder.npz") == b"learned dictionary"

    with IndexBundle.update(bundle_dir) as writer:
        writer.remove([new_id, again])
    with IndexBundle.update(bundle_dir) as writer:
        assert writer.add(**clip_kwargs(60)) == N_CLIPS + 3
    # a rebuild over the same path goes on from the same counter
    with IndexBundle.create(bundle_dir, method={}, metric="l2", dim=DIM) as writer:
        assert writer.add(**clip_kwargs(0)) == N_CLIPS + 4


def test_remove_of_unknown_id_changes_nothing(bundle_dir: Path) -> None:
    with IndexBundle.update(bundle_dir) as writer:
        with pytest.raises(ClipNotFoundError):
            writer.remove([2, 404])
        assert len(writer) == N_CLIPS
    assert 2 in IndexBundle.open(bundle_dir)
    with IndexBundle.update(bundle_dir) as writer:
        writer.remove([2, 2])
        with pytest.raises(ClipNotFoundError):
            writer.remove([2])
    assert len(IndexBundle.open(bundle_dir)) == N_CLIPS - 1


def test_unchanged_array_data_is_hard_linked_into_the_next_version(bundle_dir: Path) -> None:
    before = (bundle_dir / "arrays" / "sequence.bin").stat().st_ino
    extra_before = (bundle_dir / "arrays" / "extra.stpm.0.bin").stat().st_ino
    with IndexBundle.update(bundle_dir) as writer:
        kwargs = clip_kwargs(70)
        del kwargs["sequence"]
        writer.add(**kwargs)
    assert (bundle_dir / "arrays" / "sequence.bin").stat().st_ino == before
    assert (bundle_dir / "arrays" / "extra.stpm.0.bin").stat().st_ino != extra_before
    bundle = IndexBundle.open(bundle_dir)
    assert bundle.sequence(N_CLIPS + 1).shape == (0, D_SEQ)


def test_bad_values_are_refused_before_anything_is_added(bundle_dir: Path) -> None:
    with IndexBundle.update(bundle_dir) as writer:
        bad: list[dict[str, Any]] = [
            {"vector": np.zeros(DIM + 1)},
            {"vector": np.full(DIM, np.nan)},
            {"sequence": np.zeros((4, D_SEQ + 1))},
            {"extras": {"stpm": (np.arange(3),)}},
            {"extras": {"stpm": (np.arange(3.0), np.ones(3))}},
            {"content_hash": "not-a-hash"},
            {"fps": 0.0},
        ]
        for override in bad:
            with pytest.raises(ValueError):
                writer.add(**{**clip_kwargs(80), **override})
        assert len(writer) == N_CLIPS
        assert writer.add(**clip_kwargs(80)) == N_CLIPS + 1


# ------------------------------------------------------------------------------ corruption


def _rewrite_checksum(path: Path, name: str) -> None:
    manifest_path = path / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    target = path / name
    manifest["files"][name] = {"sha256": hash_file(target), "bytes": target.stat().st_size}
    manifest_path.write_text(json.dumps(manifest))


def truncate_faiss(path: Path) -> None:
    target = path / "vectors.faiss"
    target.write_bytes(target.read_bytes()[:-100])


def flip_catalog_byte(path: Path) -> None:
    target = path / "catalog.sqlite"
    data = bytearray(target.read_bytes())
    data[len(data) // 2] ^= 0x40
    target.write_bytes(bytes(data))


def delete_sequences(path: Path) -> None:
    (path / "arrays" / "sequence.bin").unlink()


def manifest_version_2(path: Path) -> None:
    manifest = json.loads((path / "manifest.json").read_text())
    manifest["version"] = 2
    (path / "manifest.json").write_text(json.dumps(manifest))


def drop_catalog_row(path: Path) -> None:
    with sqlite3.connect(path / "catalog.sqlite") as conn:
        conn.execute("DELETE FROM clips WHERE id = 5")
    _rewrite_checksum(path, "catalog.sqlite")  # a consistent-looking file, with a row missing


def truncate_manifest(path: Path) -> None:
    target = path / "manifest.json"
    target.write_bytes(target.read_bytes()[:200])


def faiss_of_another_bundle(path: Path) -> None:
    other = build(path.parent / "other", n=N_CLIPS - 1)
    (path / "vectors.faiss").write_bytes((other / "vectors.faiss").read_bytes())
    _rewrite_checksum(path, "vectors.faiss")


@pytest.mark.parametrize(
    ("damage", "file", "words"),
    [
        (truncate_faiss, "vectors.faiss", "bytes"),
        (flip_catalog_byte, "catalog.sqlite", "sha256"),
        (delete_sequences, "arrays/sequence.bin", "missing"),
        (manifest_version_2, "manifest.json", "version 2"),
        (drop_catalog_row, "catalog.sqlite", f"{N_CLIPS - 1} clips"),
        (truncate_manifest, "manifest.json", "JSON"),
        (faiss_of_another_bundle, "vectors.faiss", f"{N_CLIPS - 1} vectors"),
    ],
)
def test_damaged_bundle_is_refused_naming_the_file(
    bundle_dir: Path, damage: Callable[[Path], None], file: str, words: str
) -> None:
    damage(bundle_dir)
    with pytest.raises(CorruptBundleError) as info:
        IndexBundle.open(bundle_dir)
    assert info.value.file == file
    assert str(bundle_dir / file) in str(info.value)
    assert words in str(info.value) and "refused" in str(info.value)
    with pytest.raises(CorruptBundleError):
        IndexBundle.update(bundle_dir, lock_timeout=1)  # nor built upon


def test_structural_checks_hold_without_checksum_verification(bundle_dir: Path) -> None:
    drop_catalog_row(bundle_dir)
    with pytest.raises(CorruptBundleError, match=r"catalog\.sqlite"):
        IndexBundle.open(bundle_dir, verify=False)


def test_a_missing_or_foreign_directory_is_not_a_bundle(tmp_path: Path) -> None:
    with pytest.raises(BundleError, match="no index bundle"):
        IndexBundle.open(tmp_path / "nowhere")
    foreign = tmp_path / "docs"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    with pytest.raises(BundleError, match="not an index bundle"):
        IndexBundle.create(foreign, method={}, metric="l2", dim=DIM)
    assert (foreign / "notes.txt").read_text() == "keep me"


# ---------------------------------------------------------------------------------- crashes


def test_exception_inside_the_writer_leaves_the_bundle_as_it_was(bundle_dir: Path) -> None:
    manifest = (bundle_dir / "manifest.json").read_bytes()
    with pytest.raises(RuntimeError, match="boom"), IndexBundle.update(bundle_dir) as writer:
        writer.remove([1, 2])
        writer.add(**clip_kwargs(90))
        raise RuntimeError("boom")
    assert (bundle_dir / "manifest.json").read_bytes() == manifest
    assert len(IndexBundle.open(bundle_dir)) == N_CLIPS
    assert leftovers(bundle_dir) == []
    IndexBundle.update(bundle_dir, lock_timeout=0).abort()  # the lock was released


def test_exception_during_a_first_build_leaves_nothing(tmp_path: Path) -> None:
    path = tmp_path / "lib"
    with pytest.raises(ValueError), IndexBundle.create(path, method={}, metric="l2", dim=DIM) as w:
        w.add(**clip_kwargs(0))
        w.add(**{**clip_kwargs(1), "vector": np.zeros(2)})
    assert not path.exists() and leftovers(path) == []


KILL_AT = """
    import sys, time
    from pathlib import Path
    import indexer.bundle as b
    from tests.support.bundles import clip_kwargs

    point, path, flag = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])
    real = getattr(b, point)

    def stall(*args):
        if point == "_remove_tree" and not args[0].name.startswith("lib.tmp-"):
            return real(*args)
        flag.touch()
        time.sleep(60)

    setattr(b, point, stall)
    with b.IndexBundle.update(path) as writer:
        writer.remove([1])
        writer.add(**clip_kwargs(100))
"""


def test_sigkill_before_the_swap_keeps_the_previous_bundle(bundle_dir: Path) -> None:
    flag = bundle_dir.parent / "reached"
    proc = run_python(KILL_AT, "_swap_into_place", str(bundle_dir), str(flag))
    wait_for(flag, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    left = leftovers(bundle_dir)
    assert len(left) == 1 and left[0].startswith("lib.tmp-")  # the finished, unswapped version
    bundle = IndexBundle.open(bundle_dir)
    assert len(bundle) == N_CLIPS and 1 in bundle
    with IndexBundle.update(bundle_dir, lock_timeout=2) as writer:  # the dead writer's lock is gone
        assert leftovers(bundle_dir) == [writer.tmp_path.name]  # the crashed one's was removed
        writer.add(**clip_kwargs(101))
    assert leftovers(bundle_dir) == []
    assert len(IndexBundle.open(bundle_dir)) == N_CLIPS + 1


def test_sigkill_after_the_swap_leaves_the_new_bundle(bundle_dir: Path) -> None:
    flag = bundle_dir.parent / "reached"
    proc = run_python(KILL_AT, "_remove_tree", str(bundle_dir), str(flag))
    wait_for(flag, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert len(leftovers(bundle_dir)) == 1  # the previous version, swapped out, not yet deleted
    bundle = IndexBundle.open(bundle_dir)
    assert 1 not in bundle and bundle.clip(N_CLIPS + 1).content_hash == content_hash(100)
    IndexBundle.update(bundle_dir, lock_timeout=2).abort()
    assert leftovers(bundle_dir) == []


def test_two_step_swap_where_exchange_is_unavailable(
    bundle_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(bundle_mod, "_exchange", lambda a, b: False)
    with IndexBundle.update(bundle_dir) as writer:
        writer.add(**clip_kwargs(110))
    assert len(IndexBundle.open(bundle_dir)) == N_CLIPS + 1
    assert leftovers(bundle_dir) == []

    # a crash between the two renames: DIR is gone, DIR.old-* holds the last version
    os.rename(bundle_dir, bundle_dir.with_name("lib.old-0123"))
    with pytest.raises(BundleError, match=r"lib\.old-0123 holds the previous version"):
        IndexBundle.open(bundle_dir)
    IndexBundle.update(bundle_dir).abort()  # the next writer puts it back
    assert len(IndexBundle.open(bundle_dir)) == N_CLIPS + 1
    assert leftovers(bundle_dir) == []


def test_leftover_temporary_directory_is_ignored(bundle_dir: Path) -> None:
    junk = bundle_dir.with_name("lib.tmp-deadbeef")
    junk.mkdir()
    (junk / "manifest.json").write_text("{half")
    assert len(IndexBundle.open(bundle_dir)) == N_CLIPS
    IndexBundle.update(bundle_dir).abort()
    assert not junk.exists()


# ------------------------------------------------------------------------ readers, writers


def test_a_reader_keeps_its_version_after_an_update(bundle_dir: Path) -> None:
    reader = IndexBundle.open(bundle_dir)
    old_sequence = reader.sequence(1)
    query = clip_kwargs(0)["vector"]
    search_before = reader.vector_search(query, 4)
    old_inode = (bundle_dir / "arrays" / "sequence.bin").stat().st_ino

    with IndexBundle.update(bundle_dir) as writer:
        writer.remove([1, 2])
        writer.add(**clip_kwargs(120))
    assert (bundle_dir / "arrays" / "sequence.bin").stat().st_ino != old_inode  # old files gone

    assert len(reader) == N_CLIPS and reader.clip(1).content_hash == content_hash(0)
    np.testing.assert_array_equal(reader.sequence(1), clip_kwargs(0)["sequence"])
    np.testing.assert_array_equal(old_sequence, clip_kwargs(0)["sequence"])
    for got, want in zip(reader.vector_search(query, 4), search_before, strict=True):
        np.testing.assert_array_equal(got, want)
    assert [c.id for c in reader.clips(label="walk")] == [1, 4, 7, 10]

    fresh = IndexBundle.open(bundle_dir)
    assert 1 not in fresh and len(fresh) == N_CLIPS - 1
    assert fresh.vector_search(query, 1)[0].tolist() != [1]


def test_open_starts_over_when_its_version_is_swapped_out_midway(
    bundle_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = bundle_mod._Loader.parse_manifest
    calls: list[int] = []

    def commit_an_update_then_parse(self: Any, raw: bytes) -> dict[str, Any]:
        calls.append(len(calls))
        if len(calls) == 1:  # the reader has pinned the old version and read its manifest
            with IndexBundle.update(bundle_dir) as writer:
                writer.add(**clip_kwargs(130))
        result: dict[str, Any] = real(self, raw)
        return result

    monkeypatch.setattr(bundle_mod._Loader, "parse_manifest", commit_an_update_then_parse)
    bundle = IndexBundle.open(bundle_dir)
    assert len(calls) == 3  # the reader, the writer's own open, the reader's second attempt
    assert len(bundle) == N_CLIPS + 1 and bundle.clip(N_CLIPS + 1).content_hash == content_hash(130)


def test_opening_while_updates_swap_never_sees_a_mixed_or_broken_bundle(
    bundle_dir: Path,
) -> None:
    seen: list[int] = []
    failures: list[BaseException] = []
    done = threading.Event()

    def read_repeatedly() -> None:
        while not done.is_set():
            try:
                bundle = IndexBundle.open(bundle_dir)
                assert len(bundle.ids_matching()) == len(bundle)
                seen.append(len(bundle))
            except BaseException as exc:
                failures.append(exc)
                return

    thread = threading.Thread(target=read_repeatedly)
    thread.start()
    try:
        for i in range(6):
            with IndexBundle.update(bundle_dir) as writer:
                writer.add(**clip_kwargs(200 + i))
    finally:
        done.set()
        thread.join()
    assert failures == []
    assert seen and set(seen) <= set(range(N_CLIPS, N_CLIPS + 7))


def test_a_second_writer_waits_then_gives_up_with_bundle_locked(bundle_dir: Path) -> None:
    writer = IndexBundle.update(bundle_dir)
    try:
        with pytest.raises(BundleLockedError) as info:
            IndexBundle.update(bundle_dir, lock_timeout=0.2)
        assert info.value.holder == os.getpid() and "lib.lock" in str(info.value)
        with pytest.raises(BundleLockedError):
            IndexBundle.create(bundle_dir, method={}, metric="l2", dim=DIM, lock_timeout=0)
    finally:
        writer.abort()
    IndexBundle.update(bundle_dir, lock_timeout=0).abort()


UPDATER = """
    import json, sys, time
    from pathlib import Path
    from indexer.bundle import IndexBundle
    from tests.support.bundles import clip_kwargs

    path, number, go = Path(sys.argv[1]), int(sys.argv[2]), Path(sys.argv[3])
    while not go.exists():
        time.sleep(0.005)
    with IndexBundle.update(path, lock_timeout=30) as writer:
        start = time.time()
        clip_id = writer.add(**clip_kwargs(number))
        time.sleep(0.5)
    print(json.dumps({"start": start, "end": time.time(), "id": clip_id}))
"""


def test_two_updating_processes_serialise_through_the_lock(bundle_dir: Path) -> None:
    go = bundle_dir.parent / "go"
    procs = [run_python(UPDATER, str(bundle_dir), str(n), str(go)) for n in (300, 301)]
    time.sleep(0.3)  # let both import and wait on the same signal
    go.touch()
    results = []
    for proc in procs:
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
        results.append(json.loads(out))
    first, second = sorted(results, key=lambda r: r["start"])
    assert first["end"] <= second["start"]  # the second began only after the first committed
    assert {first["id"], second["id"]} == {N_CLIPS + 1, N_CLIPS + 2}
    bundle = IndexBundle.open(bundle_dir)
    assert len(bundle) == N_CLIPS + 2  # neither update was lost


def test_errors_belong_to_the_domain_hierarchy() -> None:
    kinds = set()
    for cls in (
        BundleError,
        CorruptBundleError,
        DuplicateClipError,
        BundleLockedError,
        ClipNotFoundError,
    ):
        assert issubclass(cls, MotionError)
        kinds.add(cls.kind)
    assert len(kinds) == 5
