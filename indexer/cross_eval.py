"""``mocap eval cross``: labelled queries from one set against an index built from another.

The cross-sensor protocol of SPEC §4: every query (for instance a real Kinect recording) is
searched in an index bundle (for instance of mocap BVH clips) exactly as ``mocap search`` would,
and scored against the library's labels through a mapping of query classes to library classes
(UTKinect ``walk`` → Bandai-Namco ``walk``, ``waveHands`` → ``wave-both-hands``). Query classes
without a mapping are skipped. Per mapped class and over all queries: top-1 (the first result
has the mapped class), top-5 (one of the first five has it) and mAP (the expected average
precision of the full ranking, ties handled as in :mod:`indexer.evaluation`); optionally the
share of top-1 results inside a group of library classes ("top-1 is a locomotion class").

The baseline runs on the same pairs in the same process: unconstrained, length-normalised DTW on
the fixed frame vectors of the baseline (:data:`indexer.features.BASELINE_FEATURES`, resampled
to the index's rate), the
library clips re-read from their source files, as in ``mocap eval retrieval``.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from indexer.dtw import dtw_distances
from indexer.errors import LibraryError, QueryTooShortError
from indexer.evaluation import rank_query
from indexer.features import BASELINE_FEATURES
from indexer.library import LabelledLibrary
from indexer.library_index import LibraryIndex, load_clip
from indexer.methods import DEFAULT_METHOD, Method
from indexer.sequences import resample
from mocap_common.progress import progress_bar
from motion.clip import FloatArray
from motion.errors import MotionError

TOP_K = 5
CROSS_JSON = "cross.json"
CROSS_PNG = "cross.png"


def read_label_map(path: Path) -> dict[str, str]:
    """``query_label → library_label`` from a two-column CSV (a header row is optional).

    A first row ``query_label,library_label`` is taken as the header; blank lines are ignored.

    Raises
    ------
    LibraryError
        A row without two non-empty cells, or a query label mapped twice.
    """
    mapping: dict[str, str] = {}
    with Path(path).open(newline="", encoding="utf-8-sig") as fh:
        for line, row in enumerate(csv.reader(fh), start=1):
            cells = [c.strip() for c in row]
            if not any(cells):
                continue
            if line == 1 and cells[:2] == ["query_label", "library_label"]:
                continue
            if len(cells) != 2 or not all(cells):
                raise LibraryError("a row is query_label,library_label", file=path, line=line)
            if cells[0] in mapping:
                raise LibraryError(f"{cells[0]!r} is mapped twice", file=path, line=line)
            mapping[cells[0]] = cells[1]
    if not mapping:
        raise LibraryError("the label map has no row", file=path)
    return mapping


def parse_groups(items: Sequence[str]) -> dict[str, frozenset[str]]:
    """``["locomotion=walk,run"]`` → ``{"locomotion": {"walk", "run"}}``.

    Raises
    ------
    ValueError
        An item that is not ``NAME=label[,label…]``.
    """
    groups: dict[str, frozenset[str]] = {}
    for item in items:
        name, sep, labels = item.partition("=")
        members = frozenset(x.strip() for x in labels.split(",") if x.strip())
        if not sep or not name.strip() or not members:
            raise ValueError(f"a group is NAME=label[,label...], got {item!r}")
        groups[name.strip()] = members
    return groups


@dataclass(frozen=True)
class QueryScore:
    """How one query fared: its mapped class, the first labels returned and its AP."""

    file: str
    label: str
    target: str
    top_labels: tuple[str, ...]
    ap: float

    @property
    def top1(self) -> bool:
        return bool(self.top_labels) and self.top_labels[0] == self.target

    @property
    def top5(self) -> bool:
        return self.target in self.top_labels[:TOP_K]


def _score(
    file: str,
    label: str,
    target: str,
    distances: FloatArray,
    order: Sequence[int],
    library_labels: Sequence[str],
) -> QueryScore:
    """Metrics of one query from its distance to every library row and its ranked rows."""
    relevant = np.array([lab == target for lab in library_labels])
    finite = np.where(np.isfinite(distances), -distances, -np.inf)
    ap = rank_query(finite, relevant, np.arange(len(distances))).ap
    return QueryScore(
        file=file,
        label=label,
        target=target,
        top_labels=tuple(library_labels[i] for i in order[:TOP_K]),
        ap=ap,
    )


def _mean(values: Sequence[float]) -> float | None:
    finite = [v for v in values if math.isfinite(v)]
    return round(float(np.mean(finite)), 4) if finite else None


def summarise(scores: Sequence[QueryScore], groups: Mapping[str, frozenset[str]]) -> dict[str, Any]:
    """Overall and per-class top-1, top-5 and mAP (means over queries), and group top-1 shares.

    Parameters
    ----------
    scores : sequence of QueryScore
    groups : mapping of str to set of str
        Named sets of library labels; ``group_top1[name]`` is the share of queries whose first
        result is in the set.
    """

    def block(items: Sequence[QueryScore]) -> dict[str, Any]:
        out: dict[str, Any] = {
            "n_queries": len(items),
            "top1": _mean([float(s.top1) for s in items]),
            "top5": _mean([float(s.top5) for s in items]),
            "map": _mean([s.ap for s in items]),
        }
        if groups:
            out["group_top1"] = {
                name: _mean(
                    [float(bool(s.top_labels) and s.top_labels[0] in members) for s in items]
                )
                for name, members in groups.items()
            }
        return out

    per_class = {}
    for label in sorted({s.label for s in scores}):
        members = [s for s in scores if s.label == label]
        per_class[label] = {"library_label": members[0].target, **block(members)}
    return {**block(scores), "per_class": per_class}


def _dtw_sequences(motions: Sequence[Any], fps: float) -> list[FloatArray]:
    return [resample(BASELINE_FEATURES(m), m.fps, fps) for m in motions]


@dataclass(frozen=True)
class _Library:
    ids: list[int]
    labels: list[str]
    paths: list[str]


def _library(index: LibraryIndex) -> _Library:
    ids = [int(i) for i in index.bundle.ids]
    records = {r.id: r for r in index.bundle.records(ids)}
    return _Library(
        ids=ids,
        labels=[records[i].label or "" for i in ids],
        paths=[records[i].source_path for i in ids],
    )


def run_cross_eval(
    queries: LabelledLibrary,
    index_dir: Path,
    *,
    label_map: Mapping[str, str] | None = None,
    groups: Mapping[str, frozenset[str]] | None = None,
    method: Method = DEFAULT_METHOD,
    baselines: bool = True,
    out_dir: Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Search every mapped query in the index, score it, and run the DTW baseline.

    Parameters
    ----------
    queries : LabelledLibrary
        The labelled queries, normalised as the index's clips are (clip mode).
    index_dir : Path
        An index bundle whose clips carry labels (``mocap index build --labels``).
    label_map : mapping of str to str, optional
        Query label → library label; classes not in it are skipped. Default: the identity on
        the labels the library has.
    groups : mapping of str to set of str, optional
        Named sets of library labels for ``group_top1``.
    method : str
        The ranking method (``mocap search --method``).
    baselines : bool
        Also run DTW on the same pairs (re-reads the library's source files).
    out_dir : Path, optional
        Where ``cross.png`` (and, from the CLI, ``cross.json``) go.

    Returns
    -------
    dict
        JSON-able: ``n_queries``, ``top1``, ``top5``, ``map``, ``per_class``,
        ``baselines.dtw`` (same keys), ``per_query``, ``skipped``, timings.
    """
    groups = dict(groups or {})
    with LibraryIndex(index_dir) as index:
        library = _library(index)
        present = set(library.labels)
        mapping = dict(label_map) if label_map is not None else {c: c for c in present}
        unmapped = sorted({lab for lab in queries.labels if lab not in mapping})
        absent = sorted({t for q, t in mapping.items() if q in queries.labels and t not in present})
        chosen = [
            k for k, lab in enumerate(queries.labels) if lab in mapping and mapping[lab] in present
        ]
        if not chosen:
            raise LibraryError(
                "no query has a mapped class that the library has "
                f"(query classes {', '.join(queries.classes)}; library classes "
                f"{', '.join(sorted(present))})",
                file=index_dir,
            )
        row_of = {clip_id: row for row, clip_id in enumerate(library.ids)}
        scores: list[QueryScore] = []
        skipped: list[dict[str, str]] = []
        times: list[float] = []
        kept: list[int] = []
        for k in progress_bar(chosen, "queries", enabled=progress):
            label, path = queries.labels[k], str(queries.paths[k])
            start = time.perf_counter()
            try:
                hits, _ = index.search(queries.motions[k], k=len(library.ids), method=method)
            except QueryTooShortError as exc:
                skipped.append({"file": path, "reason": str(exc)})
                continue
            times.append((time.perf_counter() - start) * 1e3)
            distances = np.full(len(library.ids), np.inf)
            order = [row_of[h.id] for h in hits]
            distances[order] = [h.score for h in hits]
            scores.append(_score(path, label, mapping[label], distances, order, library.labels))
            kept.append(k)
        fps = index.model.sequences.target_fps
    result: dict[str, Any] = {
        "method": method,
        "n_library": len(library.ids),
        "label_map": {
            q: t for q, t in mapping.items() if label_map is not None or q in queries.labels
        },
        "groups": {name: sorted(members) for name, members in groups.items()},
        **summarise(scores, groups),
        "query_ms_p50": round(float(np.percentile(times, 50)), 2) if times else None,
        "skipped_classes": {"unmapped": unmapped, "not_in_library": absent},
        "skipped": skipped,
    }
    dtw_scores: list[QueryScore] = []
    if baselines and scores:
        dtw_scores = _dtw_baseline(queries, kept, library, mapping, fps, progress)
        result["baselines"] = {"dtw": summarise(dtw_scores, groups)}
    result["per_query"] = [
        {
            "file": s.file,
            "label": s.label,
            "top_labels": list(s.top_labels),
            "ap": _mean([s.ap]),
            **({"dtw_top_labels": list(d.top_labels), "dtw_ap": _mean([d.ap])} if d else {}),
        }
        for s, d in zip(
            scores, dtw_scores or list[QueryScore | None]([None] * len(scores)), strict=True
        )
    ]
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        write_cross_png(result, out_dir / CROSS_PNG)
        result["files"] = [str(out_dir / CROSS_JSON), str(out_dir / CROSS_PNG)]
    return result


def _dtw_baseline(
    queries: LabelledLibrary,
    kept: Sequence[int],
    library: _Library,
    mapping: Mapping[str, str],
    fps: float,
    progress: bool,
) -> list[QueryScore]:
    motions = []
    for path in progress_bar(library.paths, "DTW baseline: library", enabled=progress):
        try:
            motions.append(load_clip(Path(path)).motion)
        except (OSError, MotionError) as exc:
            raise LibraryError(
                f"the DTW baseline re-reads the library's clips: {exc} "
                "(use --no-baselines without them)",
                file=path,
            ) from exc
    library_seqs = _dtw_sequences(motions, fps)
    query_seqs = _dtw_sequences([queries.motions[k] for k in kept], fps)
    out = []
    for k, seq in zip(kept, query_seqs, strict=True):
        distances = dtw_distances(seq, library_seqs)
        order = [int(i) for i in np.argsort(distances, kind="stable")]
        label = queries.labels[k]
        out.append(
            _score(str(queries.paths[k]), label, mapping[label], distances, order, library.labels)
        )
    return out


def write_cross_png(result: Mapping[str, Any], path: Path) -> Path:
    """Bars of top-1, top-5 and mAP per mapped class and overall, the method beside DTW.

    Parameters
    ----------
    result : mapping
        What :func:`run_cross_eval` returns.
    path : Path
        PNG file to write.
    """
    classes = list(result["per_class"])
    names = [f"{c} → {result['per_class'][c]['library_label']}" for c in classes] + ["all"]
    ours = [result["per_class"][c] for c in classes] + [result]
    series: list[tuple[str, list[Mapping[str, Any]]]] = [(str(result["method"]), ours)]
    dtw = result.get("baselines", {}).get("dtw")
    if dtw is not None:
        series.append(("DTW", [dtw["per_class"].get(c, {}) for c in classes] + [dtw]))
    metrics = ("top1", "top5", "map")
    colours = {"top1": "tab:blue", "top5": "tab:orange", "map": "tab:green"}
    fig = Figure(figsize=(max(6.0, 2.4 * len(names) + 1.5), 4.4), dpi=100, layout="constrained")
    ax = fig.add_subplot()
    n_bars = len(metrics) * len(series)
    width = 0.8 / n_bars
    for m, metric in enumerate(metrics):
        for k, (label, blocks) in enumerate(series):
            values = [float(b.get(metric) or 0.0) for b in blocks]
            x = np.arange(len(names)) + (m * len(series) + k - (n_bars - 1) / 2) * width
            ax.bar(
                x,
                values,
                width,
                color=colours[metric],
                alpha=1.0 if k == 0 else 0.45,
                hatch="" if k == 0 else "//",
                edgecolor="black",
                linewidth=0.4,
                label=f"{metric} ({label})",
            )
    ax.set_xticks(np.arange(len(names)), names)
    ax.set_ylim(0.0, 1.32)
    ax.set_yticks(np.linspace(0.0, 1.0, 6))
    ax.set_ylabel("fraction of queries / mAP")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7, ncol=len(metrics), loc="upper center")
    ax.set_title(
        f"cross retrieval: {result['n_queries']} queries against {result['n_library']} clips"
    )
    FigureCanvasAgg(fig)
    fig.savefig(path, format="png")
    return path
