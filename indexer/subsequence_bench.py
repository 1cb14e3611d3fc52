"""``mocap bench subsequence``: a 3-s query inside hours of long takes (issue 19).

The takes of an existing index (e.g. the Bandai-Namco long takes of ``mocap eval
assemble-bandai``, indexed by ``mocap index build``) are grown to ``hours`` of motion as
``mocap bench query --grow sequence`` grows libraries (:func:`indexer.bench_query.grow_bundle`:
the takes, then perturbed copies of their stored sequences), in a temporary folder; the
first-stage windows are recorded beside the grown bundle (``subsequence.json``). Queries are
real files, read and normalised as an upload would be, cut to their middle ``query_s``
seconds. Each query is answered by the default subsequence search (segment costs of every
stretch, then banded DTW of the best few thousand) and, in the same process on the same
library, by the exhaustive scan of every stretch of every clip (``method="band-dtw"``), the
reference: ``recall_at_20`` is the share of the exhaustive top 20 hits that the default's top
20 holds (a hit of the same clip whose interval has IoU ≥ 0.5 with it).
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from indexer.bench_query import _dir_bytes, _peak_rss_mb, _rss_mb, _stats, grow_bundle
from indexer.library_index import Hit, LibraryIndex, load_clip
from indexer.subsequence import SubsequenceParams
from indexer.subsequence_eval import iou
from indexer.subsequence_search import _searcher, record_windows
from mocap_common.progress import progress_bar
from motion.normalise import NormalisedMotion


def middle(motion: NormalisedMotion, seconds: float) -> NormalisedMotion:
    """The middle ``seconds`` of a motion (all of it when it is shorter)."""
    n = min(motion.n_frames, max(2, round(seconds * motion.fps) + 1))
    a = (motion.n_frames - n) // 2
    cut = slice(a, a + n)
    return dataclasses.replace(
        motion,
        positions=motion.positions[cut],
        root_trajectory=motion.root_trajectory[cut],
        tracking=motion.tracking[cut],
        filled=motion.filled[cut],
        valid=motion.valid[cut],
    )


def hit_recall(found: Sequence[Hit], reference: Sequence[Hit], min_iou: float = 0.5) -> float:
    """Share of ``reference`` hits matched by a hit of ``found`` (same clip, IoU ≥ min_iou)."""
    if not reference:
        return 1.0
    matched = 0
    for r in reference:
        span = (float(r.start_s or 0.0), float(r.end_s or 0.0))
        matched += any(
            f.id == r.id and iou((float(f.start_s or 0.0), float(f.end_s or 0.0)), span) >= min_iou
            for f in found
        )
    return matched / len(reference)


def bench_subsequence(
    index_dir: Path,
    queries: Sequence[Path],
    *,
    hours: float = 10.0,
    n_queries: int = 20,
    query_s: float = 3.0,
    k: int = 20,
    seed: int = 0,
    params: SubsequenceParams | None = None,
    exhaustive: bool = True,
    progress: bool = True,
    body: str | None = None,
) -> dict[str, Any]:
    """Grow the index's takes to ``hours``, then time the default subsequence search of
    ``n_queries`` real queries against the exhaustive scan, in one process.

    ``params``: the searcher's settings (default :class:`SubsequenceParams`); ``body``: match
    a part of the body only (:func:`indexer.body.parse_body`: ``"arms"``, ``"right-arm"``, …),
    the exhaustive reference on the same part.
    """
    if not queries:
        raise ValueError("no query files")
    rng = np.random.default_rng(seed + 1)
    work = Path(tempfile.mkdtemp(prefix="mocap-bench-sub-"))
    try:
        with LibraryIndex(index_dir) as source:
            records = source.bundle.clips()
            source_h = sum(r.duration_s for r in records) / 3600.0
            n_clips = max(len(records), math.ceil(hours / max(source_h, 1e-9) * len(records)))
            t0 = time.perf_counter()
            grow_bundle(source, work / "lib", n_clips, seed, progress, grow="sequence")
            grow_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        windows = record_windows(work / "lib")
        windows_s = time.perf_counter() - t0
        rss = {"start": _rss_mb()}
        library = LibraryIndex(work / "lib")
        searcher = _searcher(library)
        if params is not None:
            searcher.params = params
            params.validate()
        fps = searcher.fps
        frames = int(searcher.sizes.sum())
        rss["open"] = _rss_mb()
        picked = [queries[i] for i in rng.permutation(len(queries))[:n_queries]]
        motions = [middle(load_clip(p).motion, query_s) for p in picked]
        t0 = time.perf_counter()
        library.search(motions[0], k=k, subsequence=True, body=body)
        first_query_s = time.perf_counter() - t0
        rss["after_first_query"] = _rss_mb()
        times: dict[str, list[float]] = {
            n: []
            for n in (
                "default",
                "encode",
                "first",
                "dtw",
                "exhaustive",
                "stretches",
                "exhaustive_stretches",
            )
        }
        recall: list[float] = []
        exact: list[float] = []
        score_ratio: list[float] = []
        if exhaustive:  # compile the exhaustive path's shapes outside the timings
            library.search(motions[0], k=k, subsequence=True, method="band-dtw", body=body)
        for motion in progress_bar(motions, "queries", enabled=progress):
            t1 = time.perf_counter()
            found, timings = library.search(motion, k=k, subsequence=True, body=body)
            times["default"].append((time.perf_counter() - t1) * 1e3)
            times["encode"].append(timings["encode_ms"])
            times["first"].append(timings.get("stretch_select_ms", 0.0))
            times["dtw"].append(timings.get("stretch_dtw_ms", 0.0))
            times["stretches"].append(timings.get("stretches_compared", 0.0))
            if not exhaustive:
                continue
            t2 = time.perf_counter()
            reference, scan = library.search(
                motion, k=k, subsequence=True, method="band-dtw", body=body
            )
            times["exhaustive"].append((time.perf_counter() - t2) * 1e3)
            times["exhaustive_stretches"].append(scan.get("stretches_compared", 0.0))
            recall.append(hit_recall(found, reference))
            exact.append(
                len({(h.id, h.start_s) for h in found} & {(h.id, h.start_s) for h in reference})
                / max(len(reference), 1)
            )
            if reference and found:
                score_ratio.append(found[-1].score / max(reference[-1].score, 1e-12))
        rss["after_queries"] = _rss_mb()
        disk = _dir_bytes(work / "lib")
        sidecar = sum(
            (work / "lib" / n).stat().st_size for n in ("subsequence.json", "subsequence.npz")
        )
        library.close()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    used = params or SubsequenceParams()
    result: dict[str, Any] = {
        "hours": round(frames / fps / 3600.0, 3),
        "clips": n_clips,
        "source_takes": len(records),
        "source_hours": round(source_h, 3),
        "sequence_frames": frames,
        "fps": fps,
        "windows": windows["windows"],
        "queries": len(motions),
        "query_s": round(float(np.median([(m.n_frames - 1) / m.fps for m in motions])), 2),
        "k": k,
        "body": body or "whole",
        "parameters": {**dataclasses.asdict(used), "scales": list(used.scales)},
        "default": {
            **_stats(times["default"]),
            "encode_p50_ms": round(float(np.median(times["encode"])), 2),
            "select_p50_ms": round(float(np.median(times["first"])), 2),
            "dtw_p50_ms": round(float(np.median(times["dtw"])), 2),
            "stretches_compared_p50": int(np.median(times["stretches"])),
        },
        "exhaustive_stretches_p50": (
            int(np.median(times["exhaustive_stretches"])) if exhaustive else None
        ),
        "first_query_s": round(first_query_s, 2),
        "build_s": {"grow": round(grow_s, 1), "windows": round(windows_s, 1)},
        "memory": {
            "rss_open_mb": round(rss["open"] - rss["start"], 1),
            "rss_first_query_mb": round(rss["after_first_query"] - rss["open"], 1),
            "rss_after_queries_mb": round(rss["after_queries"], 1),
            "peak_rss_mb": round(_peak_rss_mb(), 1),
            "disk_bundle_bytes": disk,
            "disk_sidecar_bytes": sidecar,
        },
        "cores": os.cpu_count(),
        "load_avg_1min": round(os.getloadavg()[0], 2),
        "timing": "default: LibraryIndex.search(subsequence=True) of a query already read "
        "(encode, facing turns, first stage, DTW of the stretches, merging); exhaustive: the "
        "same with method band-dtw (every stretch of every clip)",
    }
    if exhaustive:
        result["exhaustive"] = {
            **_stats(times["exhaustive"]),
            "ratio_p50_exhaustive_over_default": round(
                float(np.median(times["exhaustive"]) / np.median(times["default"])), 1
            ),
        }
        result[f"recall_at_{k}"] = round(float(np.mean(recall)), 4)
        result[f"recall_at_{k}_min"] = round(float(np.min(recall)), 4)
        result[f"same_start_at_{k}"] = round(float(np.mean(exact)), 4)
        result["kth_score_ratio_median"] = round(float(np.median(score_ratio)), 4)
        result["recall_definition"] = (
            f"share of the exhaustive top-{k} hits matched by a default top-{k} hit of the "
            "same clip with IoU >= 0.5"
        )
    return result
