"""Leave-one-out retrieval metrics over a labelled library (SPEC §4), and their plots.

Each clip queries the others (or, with groups, only the clips of other groups: the cross-group
protocol, for instance queries from one performer against the others). A candidate is relevant
when it has the query's label.

Ties
    The ranking of a query is a stable sort of its scores, so tied candidates come in index order:
    that ordering decides the top-1 result of the confusion matrix. The rank metrics (AP, P@k,
    the top-20 ratio) are instead the **expected** values over all orders of the tied candidates
    (McSherry & Najork, ECIR 2008), so that a library sorted by class gains nothing from ties.
    The precision-recall curve is read only at the end of each block of tied scores (a
    threshold on the score cannot split a tie).

Queries that have no relevant candidate (a class of one clip, or a class found in one group
only under the cross-group protocol) have no AP; they are left out of every mean and counted in
``n_queries_without_relevant``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from motion.clip import FloatArray

IntArray = NDArray[np.int64]

RECALL_LEVELS: FloatArray = np.linspace(0.0, 1.0, 101)
"""The recall levels of the interpolated precision-recall curves."""
TOP_K = 10
TOP_TP = 20
_RECALL_TOLERANCE = 1e-9


@dataclass(frozen=True)
class QueryResult:
    """Rank metrics of one query (expected values over the orders of tied candidates).

    Attributes
    ----------
    n_candidates, n_relevant : int
    ap : float
        Average precision over the full ranking; NaN when nothing is relevant.
    precision_at_10, precision_at_class, tp_top20 : float
    top1 : int
        Index (into the library) of the first result of the stable ranking; -1 if none.
    pr_precision : ndarray of shape (101,)
        Interpolated precision at :data:`RECALL_LEVELS`.
    """

    n_candidates: int
    n_relevant: int
    ap: float
    precision_at_10: float
    precision_at_class: float
    tp_top20: float
    top1: int
    pr_precision: FloatArray


@dataclass(frozen=True)
class RetrievalReport:
    """What :func:`evaluate` measures; every mean is over the queries that have a relevant item.

    Attributes
    ----------
    n_clips : int
    n_classes : int
    n_queries : int
        Queries with at least one relevant candidate.
    n_queries_without_relevant : int
    protocol : {"leave-one-out", "cross-group"}
    classes : list of str
        Sorted class names: the order of ``confusion`` and of the per-class entries.
    map : float
        Mean average precision.
    precision_at_10 : float
        Fraction of the first 10 results that are relevant (of all candidates if fewer).
    precision_at_class : float
        P@k with k the query's number of relevant candidates (R-precision).
    tp_top20 : float
        The thesis's "true-positive ratio in the top 20", read as the fraction of the first 20
        results that have the query's class (P@20), averaged over the queries.
    chance_map : float
        Expected mAP of a random ranking on the same labels and protocol.
    per_class_ap : dict of str to float
        Mean AP of the queries of each class (NaN if none has a relevant candidate).
    per_query_ap : ndarray of shape (n_clips,)
        NaN for the queries without a relevant candidate.
    confusion : ndarray of shape (n_classes, n_classes) of int
        ``confusion[a, b]``: queries of class a whose top-1 result has class b (every query
        with at least one candidate, relevant or not).
    pr_recall : ndarray of shape (101,)
        :data:`RECALL_LEVELS`.
    pr_precision : ndarray of shape (101,)
        Interpolated precision, averaged over the queries.
    pr_per_class : dict of str to ndarray of shape (101,)
    query_ms_p50, query_ms_p99 : float or None
        Percentiles of the query times, when they were given.
    """

    n_clips: int
    n_classes: int
    n_queries: int
    n_queries_without_relevant: int
    protocol: str
    classes: list[str]
    map: float
    precision_at_10: float
    precision_at_class: float
    tp_top20: float
    chance_map: float
    per_class_ap: dict[str, float]
    per_query_ap: FloatArray
    confusion: IntArray
    pr_recall: FloatArray
    pr_precision: FloatArray
    pr_per_class: dict[str, FloatArray]
    query_ms_p50: float | None = None
    query_ms_p99: float | None = None

    def as_dict(self) -> dict[str, object]:
        """Plain JSON-able values (arrays as lists, NaN as ``None``)."""
        return {
            "n_clips": self.n_clips,
            "n_classes": self.n_classes,
            "n_queries": self.n_queries,
            "n_queries_without_relevant": self.n_queries_without_relevant,
            "protocol": self.protocol,
            "classes": list(self.classes),
            "map": _number(self.map),
            "precision_at_10": _number(self.precision_at_10),
            "precision_at_class": _number(self.precision_at_class),
            "tp_top20": _number(self.tp_top20),
            "chance_map": _number(self.chance_map),
            "per_class_ap": {k: _number(v) for k, v in self.per_class_ap.items()},
            "per_query_ap": [_number(v) for v in self.per_query_ap],
            "confusion": confusion_dict(self),
            "pr_curve": {
                "recall": _numbers(self.pr_recall),
                "precision": _numbers(self.pr_precision),
                "per_class": {k: _numbers(v) for k, v in self.pr_per_class.items()},
            },
            "query_ms_p50": _number(self.query_ms_p50),
            "query_ms_p99": _number(self.query_ms_p99),
        }


def _number(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _numbers(values: FloatArray) -> list[float | None]:
    return [_number(float(v)) for v in values]


def confusion_dict(report: RetrievalReport) -> dict[str, object]:
    """The confusion matrix as JSON-able data (rows: query class; columns: top-1 class)."""
    return {
        "rows": "class of the query",
        "columns": "class of the top-1 result",
        "classes": list(report.classes),
        "counts": report.confusion.tolist(),
    }


# --- one query ----------------------------------------------------------------------------------


def _tie_blocks(
    ranked_scores: FloatArray, ranked_relevant: NDArray[np.bool_]
) -> tuple[IntArray, IntArray, IntArray]:
    """The runs of equal scores of a ranking: start index, size and relevant count of each."""
    change = np.ones(len(ranked_scores), dtype=bool)
    change[1:] = ranked_scores[1:] != ranked_scores[:-1]
    starts = np.asarray(np.flatnonzero(change), dtype=np.int64)
    sizes = np.diff(np.append(starts, len(ranked_scores)))
    hits = np.add.reduceat(ranked_relevant.astype(np.int64), starts)
    return starts, sizes, hits


def _expected_ap(blocks: IntArray, sizes: IntArray, hits: IntArray, n_relevant: int) -> float:
    """Expected AP over the orders within tie blocks (McSherry & Najork 2008).

    Within a block of b candidates of which r are relevant, preceded by N candidates of which R
    are relevant, the candidate at the block's i-th position (1-based) is relevant with
    probability r / b, and then the other relevant ones before it number (i − 1)(r − 1)/(b − 1)
    on average: its precision is (R + 1 + that) / (N + i). AP is linear in those terms.
    """
    before = np.concatenate([[0], np.cumsum(hits)[:-1]])
    block_of = np.repeat(np.arange(len(blocks)), sizes)
    position = np.arange(int(sizes.sum())) - blocks[block_of]  # i - 1
    b, r = sizes[block_of].astype(np.float64), hits[block_of].astype(np.float64)
    others = np.divide(position * (r - 1.0), b - 1.0, out=np.zeros_like(b), where=b > 1)
    precision = (before[block_of] + 1.0 + others) / (np.arange(len(block_of)) + 1.0)
    return float(np.sum(r / b * precision)) / n_relevant


def _interpolated_pr(
    blocks: IntArray, sizes: IntArray, hits: IntArray, n_relevant: int
) -> FloatArray:
    """Interpolated precision at :data:`RECALL_LEVELS`, read at the end of each tie block."""
    seen = np.cumsum(sizes).astype(np.float64)
    found = np.cumsum(hits).astype(np.float64)
    recall, precision = found / n_relevant, found / seen
    best_after = np.maximum.accumulate(precision[::-1])[::-1]
    first = np.searchsorted(recall, RECALL_LEVELS - _RECALL_TOLERANCE, side="left")
    return np.asarray(best_after[np.minimum(first, len(recall) - 1)], dtype=np.float64)


def _expected_precision(expected_hits: FloatArray, k: int) -> float:
    depth = min(k, len(expected_hits))
    return float(np.sum(expected_hits[:depth])) / depth if depth else math.nan


def rank_query(scores: ArrayLike, relevant: ArrayLike, candidates: ArrayLike) -> QueryResult:
    """Rank metrics of one query.

    Parameters
    ----------
    scores : array_like of shape (k,)
        Higher is better, one per candidate (NaN not allowed; ±inf allowed).
    relevant : array_like of shape (k,) of bool
    candidates : array_like of shape (k,) of int
        Library index of each candidate, ascending: the tie order of the stable ranking.

    Returns
    -------
    QueryResult
    """
    s = np.asarray(scores, dtype=np.float64)
    rel = np.asarray(relevant, dtype=bool)
    cand = np.asarray(candidates, dtype=np.int64)
    if np.isnan(s).any():
        raise ValueError("scores must not be NaN")
    n_rel = int(rel.sum())
    if len(s) == 0:
        nan_curve = np.full(len(RECALL_LEVELS), math.nan)
        return QueryResult(0, 0, math.nan, math.nan, math.nan, math.nan, -1, nan_curve)
    order = np.argsort(-s, kind="stable")  # ties stay in candidate (index) order
    blocks, sizes, hits = _tie_blocks(s[order], rel[order])
    expected_hits = np.repeat(hits / sizes, sizes)
    if n_rel == 0:
        ap, pk, pc, tp = math.nan, math.nan, math.nan, math.nan
        curve = np.full(len(RECALL_LEVELS), math.nan)
    else:
        ap = _expected_ap(blocks, sizes, hits, n_rel)
        pk = _expected_precision(expected_hits, TOP_K)
        pc = _expected_precision(expected_hits, n_rel)
        tp = _expected_precision(expected_hits, TOP_TP)
        curve = _interpolated_pr(blocks, sizes, hits, n_rel)
    return QueryResult(len(s), n_rel, ap, pk, pc, tp, int(cand[order[0]]), curve)


# --- the library --------------------------------------------------------------------------------


def _check_inputs(scores: FloatArray, labels: Sequence[str], groups: Sequence[str] | None) -> None:
    n = len(labels)
    if n < 2:
        raise ValueError(f"need at least 2 clips, got {n}")
    if scores.shape != (n, n):
        raise ValueError(f"scores must have shape ({n}, {n}) for {n} labels, got {scores.shape}")
    if groups is not None and len(groups) != n:
        raise ValueError(f"got {len(groups)} groups for {n} labels")


def _candidates(i: int, n: int, groups: NDArray[np.str_] | None) -> IntArray:
    """Library indices a query may retrieve: all others, or those of other groups."""
    mask = np.ones(n, dtype=bool)
    mask[i] = False
    if groups is not None:
        mask &= groups != groups[i]
    return np.asarray(np.flatnonzero(mask), dtype=np.int64)


def _mean(values: list[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def _percentile(values: Sequence[float] | None, q: float) -> float | None:
    if not values:
        return None
    return float(np.percentile(np.asarray(values, dtype=np.float64), q))


def evaluate(
    scores: ArrayLike,
    labels: Sequence[str],
    *,
    higher_is_better: bool,
    groups: Sequence[str] | None = None,
    query_ms: Sequence[float] | None = None,
) -> RetrievalReport:
    """Leave-one-out (or cross-group) retrieval metrics of a score matrix.

    Parameters
    ----------
    scores : array_like of shape (n, n)
        ``scores[i, j]``: how well clip j answers query i (the diagonal is ignored). Need not be
        symmetric.
    labels : sequence of str, length n
    higher_is_better : bool
        True for similarities (kernels), False for distances (DTW).
    groups : sequence of str, length n, optional
        When given, query i ranks only the clips of other groups than its own.
    query_ms : sequence of float, optional
        Measured query times in milliseconds, for the p50/p99 entries.

    Returns
    -------
    RetrievalReport
    """
    matrix = np.asarray(scores, dtype=np.float64)
    _check_inputs(matrix, labels, groups)
    oriented = matrix if higher_is_better else -matrix
    label_arr = np.asarray(list(labels), dtype=np.str_)
    group_arr = None if groups is None else np.asarray(list(groups), dtype=np.str_)
    n = len(label_arr)
    results, chance = [], []
    for i in range(n):
        cand = _candidates(i, n, group_arr)
        relevant = label_arr[cand] == label_arr[i]
        results.append(rank_query(oriented[i, cand], relevant, cand))
        chance.append(rank_query(np.zeros(len(cand)), relevant, cand).ap)
    return _report(results, chance, label_arr, groups is not None, query_ms)


def _report(
    results: list[QueryResult],
    chance: list[float],
    labels: NDArray[np.str_],
    cross_group: bool,
    query_ms: Sequence[float] | None,
) -> RetrievalReport:
    classes = sorted(set(labels.tolist()))
    index = {c: k for k, c in enumerate(classes)}
    confusion = np.zeros((len(classes), len(classes)), dtype=np.int64)
    for i, res in enumerate(results):
        if res.top1 >= 0:
            confusion[index[labels[i]], index[labels[res.top1]]] += 1
    scored = [k for k, r in enumerate(results) if r.n_relevant > 0]
    curves = np.array([results[k].pr_precision for k in scored]).reshape(-1, len(RECALL_LEVELS))
    per_class_ap, per_class_pr = {}, {}
    for c in classes:
        members = [k for k in scored if labels[k] == c]
        per_class_ap[c] = _mean([results[k].ap for k in members])
        per_class_pr[c] = _mean_curve(np.array([results[k].pr_precision for k in members]))
    return RetrievalReport(
        n_clips=len(results),
        n_classes=len(classes),
        n_queries=len(scored),
        n_queries_without_relevant=len(results) - len(scored),
        protocol="cross-group" if cross_group else "leave-one-out",
        classes=classes,
        map=_mean([r.ap for r in results]),
        precision_at_10=_mean([results[k].precision_at_10 for k in scored]),
        precision_at_class=_mean([results[k].precision_at_class for k in scored]),
        tp_top20=_mean([results[k].tp_top20 for k in scored]),
        chance_map=_mean(chance),
        per_class_ap=per_class_ap,
        per_query_ap=np.array([r.ap for r in results], dtype=np.float64),
        confusion=confusion,
        pr_recall=RECALL_LEVELS.copy(),
        pr_precision=_mean_curve(curves),
        pr_per_class=per_class_pr,
        query_ms_p50=_percentile(query_ms, 50.0),
        query_ms_p99=_percentile(query_ms, 99.0),
    )


def _mean_curve(curves: FloatArray) -> FloatArray:
    if curves.size == 0:
        return np.full(len(RECALL_LEVELS), math.nan)
    return np.asarray(curves.reshape(-1, len(RECALL_LEVELS)).mean(axis=0), dtype=np.float64)


def collect_scores(query: Callable[[int], ArrayLike], n: int) -> tuple[FloatArray, list[float]]:
    """Run a per-query scoring function over a library of n clips, timing each call.

    Parameters
    ----------
    query : callable
        ``query(i)`` returns the scores of shape (n,) of every clip for query i (its own entry
        is ignored later).
    n : int

    Returns
    -------
    scores : ndarray of shape (n, n)
    query_ms : list of float
        Wall-clock milliseconds of each call.
    """
    scores = np.empty((n, n))
    times: list[float] = []
    for i in range(n):
        start = time.perf_counter()
        row = np.asarray(query(i), dtype=np.float64)
        times.append((time.perf_counter() - start) * 1e3)
        if row.shape != (n,):
            raise ValueError(f"query({i}) returned shape {row.shape}, expected ({n},)")
        scores[i] = row
    return scores, times


def evaluate_queries(
    query: Callable[[int], ArrayLike],
    labels: Sequence[str],
    *,
    higher_is_better: bool,
    groups: Sequence[str] | None = None,
) -> RetrievalReport:
    """:func:`evaluate` on the scores of a per-query function, with its timings.

    Parameters
    ----------
    query : callable
        ``query(i)`` returns the scores of shape (n,) of every clip for query i.
    labels, higher_is_better, groups
        As in :func:`evaluate`.
    """
    scores, times = collect_scores(query, len(labels))
    return evaluate(
        scores, labels, higher_is_better=higher_is_better, groups=groups, query_ms=times
    )


# --- output files -------------------------------------------------------------------------------


def write_confusion_json(report: RetrievalReport, path: Path) -> Path:
    """Write :func:`confusion_dict` as JSON; returns the path."""
    path = Path(path)
    path.write_text(json.dumps(confusion_dict(report), indent=2) + "\n", encoding="utf-8")
    return path


def _save(fig: Figure, path: Path) -> Path:
    path = Path(path)
    FigureCanvasAgg(fig)
    fig.savefig(path, format="png")
    return path


def write_confusion_png(report: RetrievalReport, path: Path, *, title: str | None = None) -> Path:
    """A confusion-matrix image: colour = fraction of the row, text = count.

    Parameters
    ----------
    report : RetrievalReport
    path : Path
        PNG file to write.
    title : str, optional
    """
    counts = report.confusion
    k = len(report.classes)
    totals = counts.sum(axis=1, keepdims=True)
    share = np.divide(counts, totals, out=np.zeros(counts.shape), where=totals > 0)
    side = max(4.0, 0.55 * k + 2.5)
    fig = Figure(figsize=(side + 1.0, side), dpi=100, layout="constrained")
    ax = fig.add_subplot()
    image = ax.imshow(share, cmap="Blues", vmin=0.0, vmax=1.0)
    fig.colorbar(image, ax=ax, label="fraction of the queries of the row")
    ax.set_xticks(range(k), report.classes, rotation=60, ha="right")
    ax.set_yticks(range(k), report.classes)
    ax.set_xlabel("class of the top-1 result")
    ax.set_ylabel("class of the query")
    for a in range(k):
        for b in range(k):
            if counts[a, b]:
                colour = "white" if share[a, b] > 0.5 else "black"
                ax.text(b, a, str(counts[a, b]), ha="center", va="center", color=colour, fontsize=8)
    ax.set_title(title or f"top-1 confusion (mAP {report.map:.3f}, {report.protocol})")
    return _save(fig, path)


def write_pr_png(
    reports: Mapping[str, RetrievalReport], path: Path, *, title: str | None = None
) -> Path:
    """Interpolated precision-recall curves, one per method.

    Parameters
    ----------
    reports : mapping of str to RetrievalReport
        Method name (for instance ``"stpm"``, ``"dtw"``, ``"bag_of_codes"``) to its report.
    path : Path
        PNG file to write.
    title : str, optional
    """
    if not reports:
        raise ValueError("no report to plot")
    fig = Figure(figsize=(6.0, 4.8), dpi=100, layout="constrained")
    ax = fig.add_subplot()
    for name, report in reports.items():
        ax.plot(report.pr_recall, report.pr_precision, label=f"{name} (mAP {report.map:.3f})")
    chance = next(iter(reports.values())).chance_map
    ax.axhline(chance, color="grey", linestyle=":", label=f"chance mAP {chance:.3f}")
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(0.0, 1.02)
    ax.set_xlabel("recall")
    ax.set_ylabel("interpolated precision")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or "precision-recall, averaged over the queries")
    return _save(fig, path)
