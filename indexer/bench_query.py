"""``mocap bench query``: query latency and recall of the default pipeline on a grown library.

The library of an existing index is grown to N clips with perturbed copies of its own clips
(smooth time warp, amplitude scaling, a small turn, joint noise), encoded with the index's own
models into a bundle in a temporary folder (the index itself is not touched). Queries are real
source files of the index, read and normalised as a user's upload would be (BVH in, top 20 out),
then ranked by the default pipeline and by its exact reference (banded DTW against every clip);
recall@20 is the overlap of the two top-20 lists. Each query is ranked a third time with its legs
marked inferred, which takes the reliability-weighted step cost (:mod:`indexer.weighted_steps`):
the cost of a Kinect query whose legs were lost, against the same query fully measured.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import resource
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from indexer.bundle import IndexBundle
from indexer.library_index import LibraryIndex, load_clip, method_manifest
from mocap_common.progress import progress_bar
from motion import skeleton
from motion.normalise import NormalisedMotion


def perturb(motion: NormalisedMotion, rng: np.random.Generator) -> NormalisedMotion:
    """A plausible other take: time warp (0.8–1.25×), amplitude ±10 %, turn ±10°, 1 cm noise."""
    n = motion.n_frames
    speed = float(np.exp(rng.uniform(np.log(0.8), np.log(1.25))))
    count = max(2, round(n / speed))
    t = np.linspace(0.0, 1.0, count)
    warp = t + 0.03 * np.sin(2 * np.pi * t * rng.uniform(0.5, 2.0)) * t * (1 - t) * 4
    src = np.clip(warp, 0.0, 1.0) * (n - 1)
    lo = np.floor(src).astype(np.int64)
    hi = np.minimum(lo + 1, n - 1)
    w = (src - lo)[:, None, None]
    pos = motion.positions[lo] * (1 - w) + motion.positions[hi] * w
    mean = pos.mean(axis=0, keepdims=True)
    pos = mean + (pos - mean) * rng.uniform(0.9, 1.1)
    angle = np.deg2rad(rng.uniform(-10, 10))
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    pos = pos @ rot.T + rng.normal(scale=1.0, size=pos.shape)
    traj = motion.root_trajectory[lo] * (1 - w[:, 0]) + motion.root_trajectory[hi] * w[:, 0]
    traj = traj @ rot.T
    return NormalisedMotion(
        positions=pos,
        root_trajectory=traj,
        fps=motion.fps,
        mode=motion.mode,
        tracking=motion.tracking[lo],
        filled=motion.filled[lo],
        valid=motion.valid[lo],
        transform=motion.transform,
    )


def grow_bundle(index: LibraryIndex, target: Path, n_clips: int, seed: int, progress: bool) -> None:
    """Write a bundle of ``n_clips``: the index's clips, then perturbed copies of them."""
    rng = np.random.default_rng(seed)
    records = index.bundle.clips()
    sources = [load_clip(Path(r.source_path)).motion for r in records]
    with IndexBundle.create(
        target,
        method=method_manifest(index.model, index.params),
        metric="l2",
        dim=index.model.sequences.embedding_dim,
    ) as writer:
        index.model.sequences.save(writer.model_dir / "sequences.npz")
        for k in progress_bar(range(n_clips), f"growing to {n_clips}", enabled=progress):
            j = k % len(sources)
            motion = sources[j] if k < len(sources) else perturb(sources[j], rng)
            sequence = index.model.sequences.sequence(motion)
            writer.add(
                source_path=records[j].source_path,
                content_hash=hashlib.sha256(f"{records[j].content_hash}:{k}".encode()).hexdigest(),
                skeleton=records[j].skeleton,
                fps=motion.fps,
                frames=motion.n_frames,
                vector=index.model.sequences.embed(sequence),
                label=records[j].label,
                sequence=sequence,
            )


LEGS = tuple(
    skeleton.INDEX[n]
    for n in ("HipLeft", "KneeLeft", "AnkleLeft", "FootLeft", "HipRight", "KneeRight",
              "AnkleRight", "FootRight")
)  # fmt: skip
"""The joints a Kinect loses first (out of view, self-occluded)."""


def with_inferred(motion: NormalisedMotion, joints: tuple[int, ...]) -> NormalisedMotion:
    """The same motion with ``joints`` marked inferred (tracking state 1) in every frame."""
    tracking = motion.tracking.copy()
    tracking[:, list(joints)] = 1
    return dataclasses.replace(motion, tracking=tracking)


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _dir_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def bench_query(
    index_dir: Path,
    *,
    n_clips: int,
    n_queries: int = 50,
    k: int = 20,
    candidates: int | None = None,
    seed: int = 0,
    progress: bool = True,
) -> dict[str, Any]:
    """Grow, query, and report medians, p99s, recall@20 and bytes per clip."""
    rng = np.random.default_rng(seed + 1)
    work = Path(tempfile.mkdtemp(prefix="mocap-bench-"))
    try:
        with LibraryIndex(index_dir) as source:
            paths = [Path(r.source_path) for r in source.bundle.clips()]
            start = time.perf_counter()
            grow_bundle(source, work / "index", n_clips, seed, progress)
            grow_s = time.perf_counter() - start
        rss_before = _rss_mb()
        library = LibraryIndex(work / "index")
        if candidates is not None:
            library.params = replace(
                library.params, candidates=candidates, candidate_fraction=0.0, exact_up_to=0
            )
        queries = [
            paths[i] for i in rng.choice(len(paths), min(n_queries, len(paths)), replace=False)
        ]
        library.search(load_clip(queries[0]).motion, k=k)  # compile outside the timings
        fast_ms, search_ms, exact_ms, weighted_ms, recalls = [], [], [], [], []
        for path in progress_bar(queries, "queries", enabled=progress):
            t0 = time.perf_counter()
            motion = load_clip(path).motion
            t_read = time.perf_counter()
            hits, _ = library.search(motion, k=k)
            fast_ms.append((time.perf_counter() - t0) * 1e3)
            search_ms.append((time.perf_counter() - t_read) * 1e3)
            t1 = time.perf_counter()
            exact, _ = library.search(motion, k=k, method="band-dtw")
            exact_ms.append((time.perf_counter() - t1) * 1e3)
            recalls.append(len({h.id for h in hits} & {h.id for h in exact}) / max(len(exact), 1))
            lost_legs = with_inferred(motion, LEGS)
            t2 = time.perf_counter()
            library.search(lost_legs, k=k)
            weighted_ms.append((time.perf_counter() - t2) * 1e3)
        disk = _dir_bytes(work / "index")
        memory_mb = _rss_mb() - rss_before
        library.close()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return {
        "clips": n_clips,
        "queries": len(queries),
        "k": k,
        "p50_ms": float(np.median(fast_ms)),
        "p99_ms": float(np.percentile(fast_ms, 99)),
        "search_p50_ms": float(np.median(search_ms)),
        "exact_p50_ms": float(np.median(exact_ms)),
        "exact_p99_ms": float(np.percentile(exact_ms, 99)),
        "ratio_exact_over_default": float(np.median(exact_ms) / np.median(search_ms)),
        "weighted_search_p50_ms": float(np.median(weighted_ms)),
        "ratio_weighted_over_default": float(np.median(weighted_ms) / np.median(search_ms)),
        "recall_at_20": float(np.mean(recalls)),
        "candidates": library.params.candidate_count(n_clips),
        "bytes_per_clip_disk": disk / n_clips,
        "bytes_per_clip_memory_peak_rss": memory_mb * 1024 * 1024 / n_clips,
        "grow_s": round(grow_s, 1),
        "cores": os.cpu_count(),
        "load_avg_1min": os.getloadavg()[0],
        "timing": "p50/p99: the query file read, normalised and ranked (BVH in, top 20 out); "
        "search_p50 and exact_*: ranking only; weighted_search_p50: ranking the same queries "
        "with their legs marked inferred (reliability-weighted step cost, docs/retrieval.md)",
    }
