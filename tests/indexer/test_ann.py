"""The IVF first stage (indexer.ann) alone and inside real bundles on disk."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import faiss
import numpy as np
import pytest

from indexer import ann
from indexer.ann import AnnPolicy, FirstStageError, IvfSetting
from indexer.bundle import IndexBundle
from indexer.errors import CorruptBundleError

DIM = 16
N = 3000


def clustered(n: int, dim: int = DIM, clusters: int = 40, seed: int = 0) -> np.ndarray:
    """Vectors around ``clusters`` centres, as clip embeddings of a library of takes are."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(scale=4.0, size=(clusters, dim))
    which = rng.integers(clusters, size=n)
    out: np.ndarray = (centres[which] + rng.normal(size=(n, dim))).astype(np.float32)
    return out


def brute(vectors: np.ndarray, ids: np.ndarray, queries: np.ndarray, k: int) -> np.ndarray:
    d = ((queries[:, None, :] - vectors[None, :, :]) ** 2).sum(axis=2)
    out: np.ndarray = ids[np.argsort(d, axis=1, kind="stable")[:, :k]]
    return out


def recall(found: np.ndarray, truth: np.ndarray) -> float:
    return float(
        np.mean([len(set(f) & set(t)) / len(t) for f, t in zip(found, truth, strict=True)])
    )


POLICY = AnnPolicy(flat_up_to=1000, min_nlist=16, min_nprobe=4, train_size=2000)


def clip(i: int, vector: np.ndarray) -> dict[str, Any]:
    return {
        "source_path": f"/library/take{i:05d}.bvh",
        "content_hash": hashlib.sha256(f"clip-{i}".encode()).hexdigest(),
        "label": "even" if i % 2 == 0 else "odd",
        "skeleton": "cmu",
        "fps": 30.0,
        "frames": 40,
        "vector": vector,
        "sequence": np.full((3, 2), float(i), np.float32),
    }


def build(path: Path, vectors: np.ndarray, policy: AnnPolicy = POLICY) -> Path:
    with IndexBundle.create(
        path, method={"pipeline": "test"}, metric="l2", dim=DIM, first_stage=policy
    ) as writer:
        for i, vec in enumerate(vectors):
            writer.add(**clip(i, vec))
    return path


@pytest.fixture(scope="module")
def vectors() -> np.ndarray:
    return clustered(N)


@pytest.fixture(scope="module")
def queries() -> np.ndarray:
    rng = np.random.default_rng(7)
    base = clustered(N)
    out: np.ndarray = (base[rng.choice(N, 50, replace=False)] + rng.normal(size=(50, DIM))).astype(
        np.float32
    )
    return out


@pytest.fixture(scope="module")
def ivf_dir(tmp_path_factory: pytest.TempPathFactory, vectors: np.ndarray) -> Path:
    return build(Path(tmp_path_factory.mktemp("ivf")) / "lib", vectors)


# ---------------------------------------------------------------------------- the policy


def test_policy_keeps_small_libraries_flat_and_sizes_the_lists() -> None:
    policy = AnnPolicy()
    assert policy.setting(0) is None
    assert policy.setting(policy.flat_up_to) is None
    big = policy.setting(1_000_000)
    assert big is not None
    assert big.nlist == 1000 and big.nprobe == 32 and big.trained_on == 1_000_000
    small = AnnPolicy(flat_up_to=0).setting(100)
    assert small is not None and small.nlist <= 100 and 1 <= small.nprobe <= small.nlist


def test_policy_rebuilds_when_the_library_crosses_the_threshold_or_outgrows_training() -> None:
    setting = POLICY.setting(2000)
    assert setting is not None
    assert POLICY.keeps(setting, 2000) and POLICY.keeps(setting, 7000)
    assert not POLICY.keeps(setting, 9000)  # more than 4x what it was trained on
    assert not POLICY.keeps(setting, 900)  # back under the threshold: flat again
    assert POLICY.keeps(None, 500) and not POLICY.keeps(None, 1500)


@pytest.mark.parametrize(
    "entry",
    [
        {"kind": "hnsw"},
        {
            "kind": "ivf-flat",
            "nlist": 10,
            "nprobe": 11,
            "trained_on": 5,
            "train_size": 5,
            "seed": 0,
        },
        {"kind": "ivf-flat", "nlist": 10, "nprobe": 2, "trained_on": 5, "seed": 0},
        {
            "kind": "ivf-flat",
            "nlist": "10",
            "nprobe": 2,
            "trained_on": 5,
            "train_size": 5,
            "seed": 0,
        },
    ],
)
def test_malformed_settings_are_refused(entry: dict[str, Any]) -> None:
    with pytest.raises(FirstStageError):
        ann.setting_of({"first_stage": entry})


def test_a_manifest_without_the_entry_is_flat() -> None:
    assert ann.setting_of({"metric": "l2", "dim": 4}) is None
    assert ann.setting_of({"first_stage": {"kind": "flat"}}) is None


# ---------------------------------------------------------------------------- the index alone


def test_ivf_recall_against_flat_is_high_and_exact_mode_is_exact(
    vectors: np.ndarray, queries: np.ndarray
) -> None:
    ids = np.arange(10, 10 + N, dtype=np.int64) * 3
    setting = POLICY.setting(N)
    assert setting is not None and setting.nprobe < setting.nlist
    index = ann.build_ivf(vectors, ids, faiss.METRIC_L2, setting)
    truth = brute(vectors, ids, queries, 20)
    _, found = ann.search(index, setting, queries, 20)
    assert recall(found, truth) >= 0.9
    one_list = IvfSetting(setting.nlist, 1, setting.trained_on, setting.train_size)
    _, poor = ann.search(index, one_list, queries, 20)
    assert recall(poor, truth) < recall(found, truth)  # nprobe is what is used
    _, exact = ann.search(index, setting, queries, 20, exact=True)
    assert recall(exact, truth) == 1.0
    np.testing.assert_array_equal(ann.stored_ids(index), ids)
    np.testing.assert_allclose(ann.reconstruct(index, ids[[0, 77, -1]]), vectors[[0, 77, -1]])


def test_allowed_ids_restrict_both_the_exact_and_the_scanned_paths(
    vectors: np.ndarray, queries: np.ndarray
) -> None:
    ids = np.arange(N, dtype=np.int64) + 1
    setting = POLICY.setting(N)
    assert setting is not None
    index = ann.build_ivf(vectors, ids, faiss.METRIC_L2, setting)
    for allowed, path_policy in (
        (ids[::50], POLICY),  # 60 clips: compared exactly
        (ids[ids % 3 == 0], AnnPolicy(exact_below=0)),  # a third: the IVF scan with a selector
    ):
        _, found = ann.search(index, setting, queries, 10, allowed=allowed, policy=path_policy)
        assert set(found[found >= 0].tolist()) <= set(allowed.tolist())
        rows = allowed - 1
        truth = brute(vectors[rows], allowed, queries, 10)
        assert recall(found, truth) >= (1.0 if len(allowed) <= POLICY.exact_below else 0.9)
    few = ids[:3]
    _, padded = ann.search(index, setting, queries[:2], 10, allowed=few)
    assert padded.shape == (2, 10) and (padded[:, 3:] == -1).all()


# ---------------------------------------------------------------------------- inside bundles


def test_a_large_bundle_is_ivf_and_records_its_setting(
    ivf_dir: Path, vectors: np.ndarray, queries: np.ndarray
) -> None:
    manifest = json.loads((ivf_dir / "manifest.json").read_text())
    entry = manifest["index"]["first_stage"]
    assert entry == POLICY.setting(N).to_json()  # type: ignore[union-attr]
    assert manifest["index"]["factory"] == f"IVF{entry['nlist']},Flat"
    with IndexBundle.open(ivf_dir) as bundle:
        assert bundle.first_stage == entry
        truth = brute(vectors, bundle.ids, queries, 20)
        found = np.stack([bundle.vector_search(q, 20)[0] for q in queries])
        assert recall(found, truth) >= 0.9
        exact = np.stack([bundle.vector_search(q, 20, exact=True)[0] for q in queries])
        assert recall(exact, truth) == 1.0
        np.testing.assert_allclose(bundle.vectors(bundle.ids[:5]), vectors[:5])
        evens = bundle.ids_matching(None)[::2]  # clip i has id i + 1: the label "even"
        hits, _ = bundle.vector_search(queries[0], 20, allowed_ids=evens)
        assert len(hits) == 20 and set(hits.tolist()) <= set(evens.tolist())
        none, _ = bundle.vector_search(queries[0], 5, allowed_ids=[10**9])
        assert len(none) == 0


def test_a_reopened_policy_does_not_change_how_a_bundle_searches(
    ivf_dir: Path, queries: np.ndarray
) -> None:
    """The manifest's setting is used, not the policy of whoever opens the bundle."""
    with IndexBundle.open(ivf_dir) as first:
        before = [first.vector_search(q, 20)[0] for q in queries[:10]]
    with IndexBundle.open(ivf_dir) as again:
        after = [again.vector_search(q, 20)[0] for q in queries[:10]]
    for a, b in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)


def test_updates_add_to_the_ivf_index_remove_from_it_and_cross_back_to_flat(
    tmp_path: Path, vectors: np.ndarray, queries: np.ndarray
) -> None:
    path = build(tmp_path / "lib", vectors[:2000])
    setting = IndexBundle.open(path).first_stage
    extra = clustered(500, seed=3)
    with IndexBundle.update(path, first_stage=POLICY) as writer:
        for i, vec in enumerate(extra):
            writer.add(**clip(10_000 + i, vec))
    with IndexBundle.open(path) as bundle:
        assert bundle.first_stage == setting  # added to, not retrained
        assert len(bundle) == 2500
        np.testing.assert_allclose(bundle.vectors(bundle.ids[-3:]), extra[-3:])
        gone = bundle.ids[:1700]
    with IndexBundle.update(path, first_stage=POLICY) as writer:
        writer.remove(gone[:100].tolist())
    with IndexBundle.open(path) as bundle:
        assert len(bundle) == 2400 and bundle.first_stage["kind"] == "ivf-flat"
        for q in queries[:10]:
            hits, _ = bundle.vector_search(q, 50)
            assert not set(hits.tolist()) & set(gone[:100].tolist())
    with IndexBundle.update(path, first_stage=POLICY) as writer:
        writer.remove(gone[100:].tolist())
    with IndexBundle.open(path) as bundle:
        assert len(bundle) == 800 and bundle.first_stage == {"kind": "flat"}
        kept = bundle.ids
        rows = np.concatenate([np.arange(1700, 2000), 2000 + np.arange(500)])
        library = np.concatenate([vectors[:2000], extra])[rows]
        truth = brute(library, kept, queries, 10)
        found = np.stack([bundle.vector_search(q, 10)[0] for q in queries])
        assert recall(found, truth) == 1.0


def test_an_old_manifest_without_the_entry_searches_flat(
    tmp_path: Path, vectors: np.ndarray
) -> None:
    path = build(tmp_path / "old", vectors[:300])
    manifest_path = path / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    assert manifest["index"].pop("first_stage") == {"kind": "flat"}
    manifest_path.write_text(json.dumps(manifest))  # as written before the entry existed
    with IndexBundle.open(path) as bundle:
        assert bundle.first_stage == {"kind": "flat"}
        q = vectors[5] + 0.01
        hits, _ = bundle.vector_search(q, 10)
        np.testing.assert_array_equal(hits, brute(vectors[:300], bundle.ids, q[None], 10)[0])


def test_a_first_stage_that_disagrees_with_the_manifest_is_refused(
    tmp_path: Path, vectors: np.ndarray
) -> None:
    path = build(tmp_path / "flat", vectors[:300])
    manifest_path = path / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    manifest["index"]["first_stage"] = POLICY.setting(5000).to_json()  # type: ignore[union-attr]
    manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(CorruptBundleError, match=r"vectors\.faiss"):
        IndexBundle.open(path)
    manifest["index"]["first_stage"] = {"kind": "ivf-flat", "nlist": 4, "nprobe": 9}
    manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(CorruptBundleError, match=r"manifest\.json"):
        IndexBundle.open(path)
