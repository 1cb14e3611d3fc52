"""Retrieval metrics: hand-computed values, perfect and random rankings, groups, ties, plots."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from indexer.evaluation import (
    RECALL_LEVELS,
    RetrievalReport,
    collect_scores,
    evaluate,
    evaluate_queries,
    rank_query,
    write_confusion_json,
    write_confusion_png,
    write_pr_png,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _ranked(relevance: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scores, relevance and candidate ids for a ranking given best first (distinct scores)."""
    k = len(relevance)
    return np.arange(k, 0, -1, dtype=np.float64), np.array(relevance, dtype=bool), np.arange(k)


def _similarity_from_rankings(rankings: dict[int, list[int]], n: int) -> np.ndarray:
    """A score matrix whose row i ranks the clips in ``rankings[i]`` order (best first)."""
    scores = np.zeros((n, n))
    for i, order in rankings.items():
        for rank, j in enumerate(order):
            scores[i, j] = n - rank
    return scores


# --- one query, by hand --------------------------------------------------------------------------


def test_ap_and_precisions_of_a_hand_ranked_query() -> None:
    # Relevant at ranks 1, 3 and 6 of 8 candidates: AP = (1/1 + 2/3 + 3/6) / 3.
    result = rank_query(*_ranked([1, 0, 1, 0, 0, 1, 0, 0]))
    assert result.n_relevant == 3 and result.n_candidates == 8
    assert result.ap == pytest.approx((1 + 2 / 3 + 3 / 6) / 3)
    assert result.precision_at_10 == pytest.approx(3 / 8)  # fewer than 10 candidates
    assert result.precision_at_class == pytest.approx(2 / 3)  # 2 relevant in the top 3
    assert result.tp_top20 == pytest.approx(3 / 8)
    assert result.top1 == 0


def test_precision_at_10_and_top20_on_a_long_ranking() -> None:
    relevance = [1, 1, 0, 1, 0, 0, 0, 0, 0, 1] + [0, 1, 0, 0, 0, 0, 0, 0, 1, 0] + [1] * 5
    result = rank_query(*_ranked(relevance))
    assert result.precision_at_10 == pytest.approx(4 / 10)
    assert result.tp_top20 == pytest.approx(6 / 20)
    assert result.precision_at_class == pytest.approx(4 / 11)  # R = 11: 4 in the top 11


def test_interpolated_precision_recall_curve() -> None:
    # R N R N: (recall, precision) = (.5, 1), (.5, .5), (1, 2/3), (1, .5).
    curve = rank_query(*_ranked([1, 0, 1, 0])).pr_precision
    assert curve.shape == (101,)
    np.testing.assert_allclose(curve[RECALL_LEVELS <= 0.5], 1.0)
    np.testing.assert_allclose(curve[RECALL_LEVELS > 0.5], 2 / 3)


def test_query_without_relevant_candidates_has_no_ap() -> None:
    result = rank_query(*_ranked([0, 0, 0]))
    assert math.isnan(result.ap) and math.isnan(result.precision_at_10)


def test_nan_scores_are_refused() -> None:
    with pytest.raises(ValueError, match="NaN"):
        rank_query(np.array([1.0, math.nan]), np.array([True, False]), np.array([0, 1]))


# --- ties ----------------------------------------------------------------------------------------


def _mean_over_tie_orders(scores: np.ndarray, relevant: np.ndarray) -> tuple[float, float]:
    """Mean AP and P@2 over every order of the candidates that respects the scores."""
    aps, p2s = [], []
    for perm in itertools.permutations(range(len(scores))):
        ordered = np.array(perm)
        if np.any(np.diff(scores[ordered]) > 0):  # not a ranking by score
            continue
        rel = relevant[ordered]
        hits = np.cumsum(rel)
        aps.append(float(np.sum(hits[rel] / (np.flatnonzero(rel) + 1)) / rel.sum()))
        p2s.append(float(rel[:2].mean()))
    return float(np.mean(aps)), float(np.mean(p2s))


@pytest.mark.parametrize(
    ("scores", "relevant"),
    [
        ([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [1, 1, 0, 0, 0, 0]),
        ([3.0, 2.0, 2.0, 2.0, 1.0, 1.0], [0, 1, 0, 1, 1, 0]),
        ([5.0, 5.0, 4.0, 4.0, 4.0, 0.0], [1, 0, 0, 1, 1, 1]),
        ([1.0, 1.0, 1.0, 0.0, 0.0, 0.0], [1, 1, 1, 0, 0, 0]),
    ],
)
def test_ties_score_their_expected_value_over_orders(
    scores: list[float], relevant: list[int]
) -> None:
    s, rel = np.array(scores), np.array(relevant, dtype=bool)
    expected_ap, expected_p2 = _mean_over_tie_orders(s, rel)
    result = rank_query(s, rel, np.arange(len(s)))
    assert result.ap == pytest.approx(expected_ap)
    # P@2 is the query's P@class when it has 2 relevant candidates.
    if rel.sum() == 2:
        assert result.precision_at_class == pytest.approx(expected_p2)


def test_ties_do_not_inflate_ap_of_a_library_sorted_by_class() -> None:
    labels = ["a"] * 4 + ["b"] * 4
    report = evaluate(np.zeros((8, 8)), labels, higher_is_better=True)
    assert report.map == pytest.approx(report.chance_map)
    # Ranked in index order, class a's queries would find their class first (AP 1).
    index_order = np.broadcast_to(-np.arange(8.0), (8, 8))
    assert report.map < evaluate(index_order, labels, higher_is_better=True).map - 0.05
    # The top-1 result of a tie is the lowest index: query 0 gets clip 1, query 4 gets clip 0.
    assert report.confusion.tolist() == [[4, 0], [4, 0]]


def test_chance_map_is_the_expected_ap_of_random_rankings() -> None:
    rng = np.random.default_rng(0)
    labels = [c for c, size in zip("abc", (3, 4, 5), strict=True) for _ in range(size)]
    n = len(labels)
    maps = [evaluate(rng.random((n, n)), labels, higher_is_better=True).map for _ in range(600)]
    chance = evaluate(np.zeros((n, n)), labels, higher_is_better=True).chance_map
    assert np.mean(maps) == pytest.approx(chance, abs=0.01)
    assert 0.2 < chance < 0.6


# --- the library ---------------------------------------------------------------------------------


def test_perfect_ranking_scores_one() -> None:
    labels = ["walk"] * 3 + ["run"] * 2 + ["jump"] * 4
    same = np.equal.outer(labels, labels).astype(float)
    report = evaluate(1.0 - same, labels, higher_is_better=False)
    assert report.map == 1.0 and report.precision_at_class == 1.0
    assert report.per_class_ap == {"jump": 1.0, "run": 1.0, "walk": 1.0}
    assert report.classes == ["jump", "run", "walk"]
    np.testing.assert_array_equal(report.confusion, np.diag([4, 2, 3]))
    np.testing.assert_allclose(report.pr_precision, 1.0)
    # P@10 is bounded by the class size: (3 * 2/8 + 2 * 1/8 + 4 * 3/8) / 9 with 8 candidates.
    assert report.precision_at_10 == pytest.approx((3 * 2 + 2 * 1 + 4 * 3) / 8 / 9)
    assert report.n_clips == 9 and report.n_classes == 3 and report.n_queries == 9


def test_hand_computed_library() -> None:
    labels = ["a", "a", "a", "b", "b"]
    rankings = {
        0: [1, 3, 2, 4],  # R N R N: AP (1 + 2/3)/2
        1: [0, 2, 3, 4],  # R R N N: AP 1
        2: [3, 4, 0, 1],  # N N R R: AP (1/3 + 2/4)/2
        3: [4, 0, 1, 2],  # R N N N: AP 1
        4: [0, 1, 2, 3],  # N N N R: AP 1/4
    }
    report = evaluate(_similarity_from_rankings(rankings, 5), labels, higher_is_better=True)
    aps = [(1 + 2 / 3) / 2, 1.0, (1 / 3 + 2 / 4) / 2, 1.0, 1 / 4]
    np.testing.assert_allclose(report.per_query_ap, aps)
    assert report.map == pytest.approx(np.mean(aps))
    assert report.per_class_ap["a"] == pytest.approx(np.mean(aps[:3]))
    assert report.per_class_ap["b"] == pytest.approx(np.mean(aps[3:]))
    # P@class: k = 2 for class a, 1 for class b.
    assert report.precision_at_class == pytest.approx(np.mean([0.5, 1.0, 0.0, 1.0, 0.0]))
    # Top-1 classes: a→a, a→a, a→b, b→b, b→a (rows a, b; columns a, b).
    assert report.confusion.tolist() == [[2, 1], [1, 1]]
    assert report.protocol == "leave-one-out"


def test_distances_and_similarities_agree() -> None:
    rng = np.random.default_rng(3)
    labels = list("aabbbcc")
    distances = rng.random((7, 7))
    a = evaluate(distances, labels, higher_is_better=False)
    b = evaluate(-distances, labels, higher_is_better=True)
    assert a.as_dict() == b.as_dict()
    c = evaluate(distances, labels, higher_is_better=True)
    assert c.map != a.map


def test_the_diagonal_is_ignored() -> None:
    rng = np.random.default_rng(4)
    labels = list("aabbcc")
    scores = rng.random((6, 6))
    other = scores.copy()
    np.fill_diagonal(other, 100.0)
    assert evaluate(scores, labels, higher_is_better=True).as_dict() == (
        evaluate(other, labels, higher_is_better=True).as_dict()
    )


def test_cross_group_masks_the_query_group() -> None:
    labels = ["a", "a", "b", "b", "a", "b"]
    groups = ["g1", "g1", "g1", "g1", "g2", "g2"]
    rng = np.random.default_rng(5)
    scores = rng.random((6, 6))
    report = evaluate(scores, labels, higher_is_better=True, groups=groups)
    changed = scores.copy()
    same_group = np.equal.outer(groups, groups)
    changed[same_group] = rng.random(int(same_group.sum())) * 100.0
    assert report.as_dict() == (
        evaluate(changed, labels, higher_is_better=True, groups=groups).as_dict()
    )
    assert report.protocol == "cross-group"
    # Query 0 (a, g1) sees only 4 (a) and 5 (b).
    scores[0, 4], scores[0, 5] = 0.0, 1.0
    assert evaluate(scores, labels, higher_is_better=True, groups=groups).per_query_ap[
        0
    ] == pytest.approx(0.5)


def test_cross_group_counts_queries_without_relevant_candidates() -> None:
    labels = ["a", "a", "b", "c", "c"]
    groups = ["g1", "g2", "g1", "g1", "g2"]
    same = np.equal.outer(labels, labels).astype(float)
    report = evaluate(same, labels, higher_is_better=True, groups=groups)
    assert report.n_queries == 4 and report.n_queries_without_relevant == 1
    assert math.isnan(report.per_query_ap[2])
    assert math.isnan(report.per_class_ap["b"])
    assert report.as_dict()["per_class_ap"] == {"a": 1.0, "b": None, "c": 1.0}


def test_timings_give_percentiles() -> None:
    labels = list("aabb")
    report = evaluate(
        np.zeros((4, 4)), labels, higher_is_better=True, query_ms=[1.0, 2.0, 3.0, 100.0]
    )
    assert report.query_ms_p50 == pytest.approx(2.5)
    assert report.query_ms_p99 == pytest.approx(np.percentile([1, 2, 3, 100], 99))
    assert evaluate(np.zeros((4, 4)), labels, higher_is_better=True).query_ms_p50 is None


def test_per_query_function_is_timed_and_checked() -> None:
    labels = list("aabb")
    same = np.equal.outer(labels, labels).astype(float)
    report = evaluate_queries(lambda i: same[i], labels, higher_is_better=True)
    assert report.map == 1.0
    assert report.query_ms_p50 is not None and report.query_ms_p50 >= 0.0
    scores, times = collect_scores(lambda i: same[i], 4)
    np.testing.assert_array_equal(scores, same)
    assert len(times) == 4
    with pytest.raises(ValueError, match="shape"):
        collect_scores(lambda i: np.zeros(3), 4)


@pytest.mark.parametrize(
    ("scores", "labels", "groups", "message"),
    [
        (np.zeros((3, 3)), ["a", "b"], None, "shape"),
        (np.zeros((1, 1)), ["a"], None, "at least 2"),
        (np.zeros((2, 2)), ["a", "b"], ["g"], "groups"),
    ],
)
def test_bad_inputs(
    scores: np.ndarray, labels: list[str], groups: list[str] | None, message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        evaluate(scores, labels, higher_is_better=True, groups=groups)


# --- output --------------------------------------------------------------------------------------


@pytest.fixture()
def report() -> RetrievalReport:
    rng = np.random.default_rng(6)
    labels = ["walk"] * 4 + ["run"] * 3 + ["wave-both-hands"] * 3
    return evaluate(rng.random((10, 10)), labels, higher_is_better=False, query_ms=[3.0] * 10)


def test_as_dict_is_strict_json(report: RetrievalReport) -> None:
    data = json.loads(json.dumps(report.as_dict(), allow_nan=False))
    assert data["map"] == pytest.approx(report.map)
    assert data["confusion"]["classes"] == report.classes
    assert len(data["pr_curve"]["precision"]) == 101
    assert set(data["pr_curve"]["per_class"]) == set(report.classes)


def test_confusion_json_round_trips(report: RetrievalReport, tmp_path: Path) -> None:
    path = write_confusion_json(report, tmp_path / "confusion.json")
    data = json.loads(path.read_text(encoding="utf-8"))
    assert data["classes"] == report.classes
    assert data["counts"] == report.confusion.tolist()
    assert sum(map(sum, data["counts"])) == report.n_clips


def test_pngs_are_written(report: RetrievalReport, tmp_path: Path) -> None:
    confusion = write_confusion_png(report, tmp_path / "confusion.png")
    perfect_labels = ["a", "a", "b", "b"]
    perfect = evaluate(
        1.0 - np.equal.outer(perfect_labels, perfect_labels), perfect_labels, higher_is_better=False
    )
    pr = write_pr_png({"dtw": report, "perfect": perfect}, tmp_path / "pr.png")
    for path in (confusion, pr):
        data = path.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 5_000
    with pytest.raises(ValueError, match="no report"):
        write_pr_png({}, tmp_path / "empty.png")
