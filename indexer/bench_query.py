"""``mocap bench query``: query latency and recall of the default pipeline on a grown library.

The library of an existing index is grown to N clips with perturbed copies of its own clips,
written into a bundle in a temporary folder (the index itself is not touched): by default
(``grow="motion"``) the normalised motion is perturbed (smooth time warp, amplitude scaling, a
small turn, joint noise) and encoded with the index's own models; ``grow="sequence"`` perturbs
the stored per-frame sequences instead (time warp, per-component scaling, noise), ≈ 50× cheaper,
which is how 10⁶ clips are grown on one machine. A hard-linked copy of that bundle gets an IVF
first stage (:mod:`indexer.ann`), so the same clips, sequences and re-ranking are searched
through a flat (exact) and an IVF first stage side by side in one process.

Queries are real source files of the index, read and normalised as a user's upload would be
(BVH in, top 20 out). The reference is the flat first stage with 1,000 candidates
(``reference_candidates``) and the DTW re-ranking; ``recall_at_20`` is the IVF pipeline's
final top 20 against the reference's, and ``target`` gathers the issue's figures for the
default first stage at N (p50/p99 BVH in, its two stages, recall@20, memory). The same
queries are ranked again with 100, 200, 400 and 1,000 candidates (``candidate_sweep``), and
their candidates re-ranked in full and with early abandoning (``early_abandoning``: the
speed-up and whether the top 20 is the same); up to ``exhaustive_up_to`` clips they are also
compared with banded DTW against every clip. Each query is ranked once more with its legs
marked inferred, which takes the reliability-weighted step cost
(:mod:`indexer.weighted_steps`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import resource
import shutil
import tempfile
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from indexer.ann import DEFAULT_POLICY, AnnPolicy
from indexer.bundle import IndexBundle
from indexer.library_build import method_manifest
from indexer.library_index import Hit, LibraryIndex, load_clip
from mocap_common.progress import progress_bar
from motion import skeleton
from motion.normalise import NormalisedMotion


def _time_warp(
    n: int, rng: np.random.Generator
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """A random time warp of ``n`` frames (0.8–1.25×, a gentle wobble): for each new frame the
    two source frames and the weight of the second."""
    speed = float(np.exp(rng.uniform(np.log(0.8), np.log(1.25))))
    count = max(2, round(n / speed))
    t = np.linspace(0.0, 1.0, count)
    warp = t + 0.03 * np.sin(2 * np.pi * t * rng.uniform(0.5, 2.0)) * t * (1 - t) * 4
    src = np.clip(warp, 0.0, 1.0) * (n - 1)
    lo = np.floor(src).astype(np.int64)
    return lo, np.minimum(lo + 1, n - 1), src - lo


def perturb(motion: NormalisedMotion, rng: np.random.Generator) -> NormalisedMotion:
    """A plausible other take: time warp (0.8–1.25×), amplitude ±10 %, turn ±10°, 1 cm noise."""
    n = motion.n_frames
    lo, hi, frac = _time_warp(n, rng)
    w = frac[:, None, None]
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


def perturb_sequence(
    sequence: NDArray[np.float32], rng: np.random.Generator, spread: float | None = None
) -> NDArray[np.float32]:
    """A perturbed copy made in the sequence space (for libraries too large to re-encode).

    The same smooth time warp (0.8–1.25×) as :func:`perturb`, each component's deviation from
    the clip's mean scaled by 0.9–1.1, and Gaussian noise of 3 % of the sequence's spread
    (its standard deviation, ``spread`` when given).
    """
    n = sequence.shape[0]
    lo, hi, frac = _time_warp(n, rng)
    w = frac[:, None]
    seq = sequence[lo] * (1 - w) + sequence[hi] * w
    mean = seq.mean(axis=0, keepdims=True)
    seq = mean + (seq - mean) * rng.uniform(0.9, 1.1, size=(1, seq.shape[1]))
    spread = float(sequence.std()) if spread is None else spread
    seq = seq + rng.normal(scale=0.03 * spread + 1e-6, size=seq.shape)
    return np.ascontiguousarray(seq, dtype=np.float32)


FLAT_ONLY = AnnPolicy(flat_up_to=2**62)
"""A policy that keeps every bundle's first stage flat (the exact reference)."""

Grow = Literal["motion", "sequence"]


def grow_bundle(
    index: LibraryIndex,
    target: Path,
    n_clips: int,
    seed: int,
    progress: bool,
    *,
    grow: Grow = "motion",
    first_stage: AnnPolicy = FLAT_ONLY,
) -> None:
    """Write a bundle of ``n_clips``: the index's clips, then perturbed copies of them.

    ``grow="motion"`` perturbs the normalised motion and encodes it with the index's models
    (:func:`perturb`; ≈ 4 ms a clip); ``"sequence"`` perturbs the stored per-frame sequence
    and embeds it (:func:`perturb_sequence`; for 10⁶ clips), the queries being real files
    either way.
    """
    rng = np.random.default_rng(seed)
    records = index.bundle.clips()
    encoder = index.model.sequences
    if grow == "motion":
        sources = [load_clip(Path(r.source_path)).motion for r in records]
    else:
        stored = [np.asarray(index.bundle.sequence(r.id)) for r in records]
        spreads = [float(s.std()) for s in stored]
    with IndexBundle.create(
        target,
        method=method_manifest(index.model, index.params),
        metric="l2",
        dim=encoder.embedding_dim,
        first_stage=first_stage,
    ) as writer:
        encoder.save(writer.model_dir / "sequences.npz")
        for k in progress_bar(range(n_clips), f"growing to {n_clips}", enabled=progress):
            j = k % len(records)
            if grow == "motion":
                motion = sources[j] if k < len(sources) else perturb(sources[j], rng)
                sequence = encoder.sequence(motion)
                fps, frames = motion.fps, motion.n_frames
            else:
                sequence = (
                    stored[j] if k < len(stored) else perturb_sequence(stored[j], rng, spreads[j])
                )
                fps = records[j].fps
                frames = max(1, round(records[j].frames * len(sequence) / len(stored[j])))
            writer.add(
                source_path=records[j].source_path,
                content_hash=hashlib.sha256(f"{records[j].content_hash}:{k}".encode()).hexdigest(),
                skeleton=records[j].skeleton,
                fps=fps,
                frames=frames,
                vector=encoder.embed(sequence),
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


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _rss_mb() -> float:
    """The resident set now (VmRSS), MiB."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return _peak_rss_mb()  # pragma: no cover - not Linux


def _dir_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _link_copy(source: Path, target: Path) -> None:
    """A copy of a bundle whose files are hard links (committed files never change)."""
    shutil.copytree(source, target, copy_function=os.link)


def _stats(values: list[float]) -> dict[str, float]:
    return {
        "p50_ms": round(float(np.median(values)), 2),
        "p99_ms": round(float(np.percentile(values, 99)), 2),
    }


def _overlap(found: list[Hit], reference: list[Hit]) -> float:
    return len({h.id for h in found} & {h.id for h in reference}) / max(len(reference), 1)


@contextlib.contextmanager
def _candidates(lib: LibraryIndex, count: int | None) -> Iterator[LibraryIndex]:
    """``lib`` re-ranking exactly ``count`` candidates (None: its own count) while inside."""
    saved = lib.params
    if count is not None:
        lib.params = replace(saved, candidates=count, candidate_fraction=0.0, exact_up_to=0)
    try:
        yield lib
    finally:
        lib.params = saved


_STAMP = "grown.json"


def _grown_here(work: Path, stamp: dict[str, Any]) -> bool:
    """Whether ``work`` holds the flat and IVF bundles of this very growth (a kept run's)."""
    try:
        found = json.loads((work / _STAMP).read_text())
    except (OSError, ValueError):
        return False
    return bool(found == stamp and (work / "flat").is_dir() and (work / "ivf").is_dir())


def _rerank_pair(
    lib: LibraryIndex, motion: NormalisedMotion, count: int, k: int
) -> tuple[float, float, bool]:
    """Re-rank the same ``count`` candidates in full and with early abandoning (top ``k``):
    (full ms, abandoning ms, same top ``k``)."""
    code = lib.encode(motion)
    ids, _ = lib.bundle.vector_search(code.embedding, count)
    cand = ids[ids >= 0].astype(np.int64)
    t0 = time.perf_counter()
    full = lib._dtw(code, cand)
    t1 = time.perf_counter()
    kept = lib._dtw(code, cand, keep=k)
    t2 = time.perf_counter()
    same = bool(
        np.array_equal(np.argsort(full, kind="stable")[:k], np.argsort(kept, kind="stable")[:k])
    )
    return (t1 - t0) * 1e3, (t2 - t1) * 1e3, same


def bench_query(
    index_dir: Path,
    *,
    n_clips: int,
    n_queries: int = 50,
    k: int = 20,
    candidates: int | None = None,
    reference_candidates: int = 1000,
    candidate_sweep: tuple[int, ...] = (100, 200, 400, 1000),
    seed: int = 0,
    grow: Grow = "motion",
    policy: AnnPolicy = DEFAULT_POLICY,
    exhaustive_up_to: int = 100_000,
    nprobe_sweep: tuple[int, ...] = (4, 8, 16, 32, 64),
    keep_grown: Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Grow, then query the same library with a flat and an IVF first stage, in one process.

    The flat bundle is the exact first stage; the IVF bundle is a hard-linked copy of it whose
    vector index is rebuilt as IVF with ``policy``'s setting for ``n_clips`` (its
    ``flat_up_to`` ignored, so the comparison runs at every size). Both rank every query with
    the same :class:`~indexer.engine.RankingParams`, re-ranking ``candidates`` (None: the
    index's own count for ``n_clips``). The reference is the flat first stage with
    ``reference_candidates`` and the same DTW re-ranking; ``candidate_sweep`` ranks every
    query again through the default first stage with each of those counts.

    ``keep_grown``: grow into this folder and keep it; a folder that already holds this growth
    (same index, size, seed and growth) is reused as it is.
    """
    rng = np.random.default_rng(seed + 1)
    ivf_policy = dataclasses.replace(policy, flat_up_to=0)
    ivf_setting = ivf_policy.setting(n_clips)
    stamp = {
        "index": str(Path(index_dir).resolve()),
        "clips": n_clips,
        "seed": seed,
        "grow": grow,
        "ivf": ivf_setting.to_json() if ivf_setting is not None else None,
    }
    work = Path(tempfile.mkdtemp(prefix="mocap-bench-")) if keep_grown is None else keep_grown
    reused = keep_grown is not None and _grown_here(work, stamp)
    grow_s = ivf_build_s = 0.0
    try:
        with LibraryIndex(index_dir) as source:
            paths = [Path(r.source_path) for r in source.bundle.clips()]
            if not reused:
                (work / _STAMP).unlink(missing_ok=True)
                for name in ("flat", "ivf"):
                    shutil.rmtree(work / name, ignore_errors=True)
                work.mkdir(parents=True, exist_ok=True)
                start = time.perf_counter()
                grow_bundle(source, work / "flat", n_clips, seed, progress, grow=grow)
                grow_s = time.perf_counter() - start
        if not reused:
            _link_copy(work / "flat", work / "ivf")
            start = time.perf_counter()
            with IndexBundle.update(work / "ivf", verify=False, first_stage=ivf_policy):
                pass
            ivf_build_s = time.perf_counter() - start
            if keep_grown is not None:
                (work / _STAMP).write_text(json.dumps(stamp))
        rss = {"start": _rss_mb()}
        flat = LibraryIndex(work / "flat")
        rss["flat_open"] = _rss_mb()
        ivf = LibraryIndex(work / "ivf")
        rss["ivf_open"] = _rss_mb()
        if candidates is not None:
            for lib in (flat, ivf):
                lib.params = replace(
                    lib.params, candidates=candidates, candidate_fraction=0.0, exact_up_to=0
                )
        n_cand = max(k, flat.params.candidate_count(n_clips))
        n_ref = min(max(k, reference_candidates), n_clips)
        sweep = tuple(c for c in candidate_sweep if k <= c <= n_clips)
        default = ivf if policy.setting(n_clips) is not None else flat
        queries = [
            paths[i] for i in rng.choice(len(paths), min(n_queries, len(paths)), replace=False)
        ]
        warm = load_clip(queries[0]).motion
        for lib in (flat, ivf):
            lib.search(warm, k=k)  # compile and page in outside the timings
        times: dict[str, list[float]] = {
            name: []
            for name in (
                "read", "flat", "ivf", "flat_first", "ivf_first", "flat_rerank", "ivf_rerank",
                "exhaustive", "weighted", "reference", "rerank_full", "rerank_kept",
                "flat_cpu", "ivf_cpu",
            )
        }  # fmt: skip
        recall: dict[str, list[float]] = {"ivf": [], "flat": []}  # against the reference
        recall_ivf_flat, recall_flat_exh, recall_ivf_exh = [], [], []
        same_top: list[bool] = []
        cand_recall: dict[int, list[float]] = {p: [] for p in nprobe_sweep}
        by_count: dict[int, dict[str, list[float]]] = {
            c: {"recall": [], "recall_exhaustive": [], "search": [], "rerank": []} for c in sweep
        }
        run_exhaustive = n_clips <= exhaustive_up_to
        for path in progress_bar(queries, "queries", enabled=progress):
            t0, c0 = time.perf_counter(), time.process_time()
            motion = load_clip(path).motion
            times["read"].append((time.perf_counter() - t0) * 1e3)
            cpu_read = time.process_time() - c0
            found: dict[str, list[Hit]] = {}
            for name, lib in (("ivf", ivf), ("flat", flat)):
                t1, c1 = time.perf_counter(), time.process_time()
                found[name], stages = lib.search(motion, k=k)
                times[name].append((time.perf_counter() - t1) * 1e3)
                times[f"{name}_cpu"].append((cpu_read + time.process_time() - c1) * 1e3)
                times[f"{name}_first"].append(stages["first_stage_ms"])
                times[f"{name}_rerank"].append(stages["rerank_ms"])
            if n_ref == n_cand:
                reference = found["flat"]
            else:
                with _candidates(flat, n_ref):
                    t1 = time.perf_counter()
                    reference, _ = flat.search(motion, k=k)
                    times["reference"].append((time.perf_counter() - t1) * 1e3)
            recall["ivf"].append(_overlap(found["ivf"], reference))
            recall["flat"].append(_overlap(found["flat"], reference))
            recall_ivf_flat.append(_overlap(found["ivf"], found["flat"]))
            exact: list[Hit] = []
            if run_exhaustive:
                t2 = time.perf_counter()
                exact, _ = flat.search(motion, k=k, method="band-dtw")
                times["exhaustive"].append((time.perf_counter() - t2) * 1e3)
                recall_flat_exh.append(_overlap(found["flat"], exact))
                recall_ivf_exh.append(_overlap(found["ivf"], exact))
            for count in sweep:
                with _candidates(default, count):
                    t2 = time.perf_counter()
                    hits, stages = default.search(motion, k=k)
                row = by_count[count]
                row["search"].append((time.perf_counter() - t2) * 1e3)
                row["rerank"].append(stages["rerank_ms"])
                row["recall"].append(_overlap(hits, reference))
                if run_exhaustive:
                    row["recall_exhaustive"].append(_overlap(hits, exact))
            full_ms, kept_ms, same = _rerank_pair(default, motion, n_cand, k)
            times["rerank_full"].append(full_ms)
            times["rerank_kept"].append(kept_ms)
            same_top.append(same)
            t3 = time.perf_counter()
            default.search(with_inferred(motion, LEGS), k=k)
            times["weighted"].append((time.perf_counter() - t3) * 1e3)
            embedding = flat.encode(motion).embedding
            first_ref, _ = flat.bundle.vector_search(embedding, n_cand)
            for p in nprobe_sweep:
                got, _ = ivf.bundle.vector_search(embedding, n_cand, nprobe=p)
                cand_recall[p].append(len(np.intersect1d(got, first_ref)) / max(len(first_ref), 1))
        rss["after_queries"] = _rss_mb()
        first_stage = ivf.bundle.first_stage
        vectors_bytes = {
            name: (work / name / "vectors.faiss").stat().st_size for name in ("flat", "ivf")
        }
        disk = _dir_bytes(work / "flat")
        flat.close()
        ivf.close()
    finally:
        if keep_grown is None:
            shutil.rmtree(work, ignore_errors=True)
    bvh_in = {
        name: [r + t for r, t in zip(times["read"], times[name], strict=True)]
        for name in ("flat", "ivf")
    }
    default_name = "ivf" if default is ivf else "flat"

    def p50(values: list[float]) -> float:
        return round(float(np.median(values)), 2)

    result: dict[str, Any] = {
        "clips": n_clips,
        "grow": grow,
        "queries": len(queries),
        "k": k,
        "candidates": n_cand,
        "reference_candidates": n_ref,
        "default_first_stage": default_name,
        "ivf": first_stage,
        "target": {
            "p50_ms": _stats(bvh_in[default_name])["p50_ms"],
            "p99_ms": _stats(bvh_in[default_name])["p99_ms"],
            "cpu_p50_ms": p50(times[f"{default_name}_cpu"]),
            "cpu_p99_ms": _stats(times[f"{default_name}_cpu"])["p99_ms"],
            "read_p50_ms": p50(times["read"]),
            "search_p50_ms": p50(times[default_name]),
            "first_stage_p50_ms": p50(times[f"{default_name}_first"]),
            "rerank_p50_ms": p50(times[f"{default_name}_rerank"]),
            "recall_at_20": round(float(np.mean(recall[default_name])), 4),
            "recall_at_20_min": round(float(np.min(recall[default_name])), 4),
            "peak_rss_mb": round(_peak_rss_mb(), 1),
            "definition": "the default first stage for N with the default candidates: p50/p99 "
            "BVH in (read + normalise + rank, top 20; wall clock); cpu_p50/p99: the process's "
            "CPU time for the same (both cores' DTW threads summed: an upper bound of the wall "
            "time on an idle machine, unlike the wall clock, unaffected by other processes); "
            "recall@20 against the reference (flat first stage, reference_candidates, same DTW "
            "re-ranking) in this run",
        },
        "recall_at_20": round(float(np.mean(recall["ivf"])), 4),
        "recall_at_20_min": round(float(np.min(recall["ivf"])), 4),
        "recall_at_20_ivf_vs_flat": round(float(np.mean(recall_ivf_flat)), 4),
        "recall_definition": "final top-20 of the IVF first stage + DTW re-ranking of "
        "`candidates` against the final top-20 of the flat (exact) first stage + the same "
        "re-ranking of `reference_candidates` (recall_at_20_ivf_vs_flat: of `candidates`), "
        "same queries",
        "candidate_sweep": {
            str(c): {
                "recall_at_20": round(float(np.mean(row["recall"])), 4),
                "recall_at_20_min": round(float(np.min(row["recall"])), 4),
                **(
                    {"recall_at_20_exhaustive": round(float(np.mean(row["recall_exhaustive"])), 4)}
                    if run_exhaustive
                    else {}
                ),
                "search_p50_ms": p50(row["search"]),
                "rerank_p50_ms": p50(row["rerank"]),
            }
            for c, row in by_count.items()
        },
        "early_abandoning": {
            "candidates": n_cand,
            "rerank_full_p50_ms": p50(times["rerank_full"]),
            "rerank_abandoning_p50_ms": p50(times["rerank_kept"]),
            "speedup_p50": round(
                float(np.median(times["rerank_full"]) / max(np.median(times["rerank_kept"]), 1e-9)),
                2,
            ),
            "same_top_k": round(float(np.mean(same_top)), 4),
            "definition": "the default first stage's candidates re-ranked by DTW in full and "
            "with early abandoning against the running k-th best (exact top k), same query, "
            "back to back",
        },
        "candidate_recall_by_nprobe": {
            str(p): round(float(np.mean(v)), 4) for p, v in cand_recall.items()
        },
        "flat": {
            **_stats(bvh_in["flat"]),
            "search_p50_ms": p50(times["flat"]),
            "first_stage_p50_ms": p50(times["flat_first"]),
            "rerank_p50_ms": p50(times["flat_rerank"]),
        },
        "ivf_timing": {
            **_stats(bvh_in["ivf"]),
            "search_p50_ms": p50(times["ivf"]),
            "first_stage_p50_ms": p50(times["ivf_first"]),
            "rerank_p50_ms": p50(times["ivf_rerank"]),
        },
        "read_p50_ms": p50(times["read"]),
        "weighted_search_p50_ms": p50(times["weighted"]),
        "ratio_weighted_over_default": round(
            float(np.median(times["weighted"]) / np.median(times[default_name])), 3
        ),
        "build_s": {
            "grow_flat": round(grow_s, 1),
            "ivf_rebuild": round(ivf_build_s, 1),
            "reused": reused,
        },
        "memory": {
            "rss_flat_open_mb": round(rss["flat_open"] - rss["start"], 1),
            "rss_ivf_open_mb": round(rss["ivf_open"] - rss["flat_open"], 1),
            "rss_after_queries_mb": round(rss["after_queries"], 1),
            "peak_rss_mb": round(_peak_rss_mb(), 1),
            "disk_bundle_bytes": disk,
            "disk_bytes_per_clip": round(disk / n_clips, 1),
            "vectors_faiss_bytes": vectors_bytes,
        },
        "cores": os.cpu_count(),
        "load_avg_1min": round(os.getloadavg()[0], 2),
        "timing": "p50/p99: the query file read, normalised and ranked (BVH in, top 20 out); "
        "search_p50: ranking only; first_stage/rerank: the ranking's two stages; "
        "weighted_search_p50: the default first stage ranking the same queries with their legs "
        "marked inferred",
    }
    if times["reference"]:
        result["reference_search_p50_ms"] = p50(times["reference"])
    if run_exhaustive:
        result["exhaustive"] = {
            **_stats(times["exhaustive"]),
            "recall_at_20_flat": round(float(np.mean(recall_flat_exh)), 4),
            "recall_at_20_ivf": round(float(np.mean(recall_ivf_exh)), 4),
            "definition": "banded DTW against every clip (method band-dtw)",
        }
    return result
