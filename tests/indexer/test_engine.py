"""Every ranking method on a generated library; the default agrees with its exact reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from indexer.encoder import PyramidEncoder
from indexer.engine import Ranker, RankingParams, RetrievalModel
from indexer.methods import METHODS
from motion.pipeline import read_normalised
from motion.sample_data import generate_library


@pytest.fixture(scope="module")
def library(tmp_path_factory: pytest.TempPathFactory) -> tuple[list, list[str], RetrievalModel]:
    out = Path(tmp_path_factory.mktemp("lib"))
    clips = generate_library(out, clips_per_class=4, seed=2)
    motions = [read_normalised(c.path, mode="clip") for c in clips]
    model = RetrievalModel.fit(
        motions, pyramid=PyramidEncoder(n_atoms=16, n_nonzero=5, n_iter=3, max_frames=3000)
    )
    return [model.encode(m) for m in motions], [c.label for c in clips], model


def _top1_accuracy(ranker: Ranker, codes: list, labels: list[str], method: str) -> float:
    hits = 0
    for i, code in enumerate(codes):
        d = ranker.distances(code, method)  # type: ignore[arg-type]
        d[i] = np.inf
        hits += labels[int(np.argmin(d))] == labels[i]
    return hits / len(codes)


def test_every_method_ranks_and_the_default_finds_the_class(library: tuple) -> None:
    codes, labels, model = library
    ranker = Ranker(codes, target_fps=15.0, n_columns=model.pyramid.n_columns)
    for method in METHODS:
        d = ranker.distances(codes[0], method)
        assert d.shape == (len(codes),) and np.all(np.isfinite(d))
    assert _top1_accuracy(ranker, codes, labels, "embed+band-dtw") >= 0.9


def test_with_enough_candidates_the_default_equals_exact_banded_dtw(library: tuple) -> None:
    codes, _, _ = library
    ranker = Ranker(codes, target_fps=15.0, params=RankingParams(candidates=10_000))
    for code in codes[:5]:
        np.testing.assert_allclose(ranker.distances(code), ranker.distances(code, "band-dtw"))


def test_candidates_come_first_in_dtw_order_then_the_rest(library: tuple) -> None:
    codes, _, _ = library
    ranker = Ranker(codes, target_fps=15.0, params=RankingParams(candidates=5))
    d = ranker.distances(codes[3])
    order = np.argsort(d)
    exact = ranker.distances(codes[3], "band-dtw")
    top = order[:5]
    assert np.all(np.diff(exact[top]) >= 0)
    assert d[order[5]] > d[top].max()


def test_the_duration_gate_sends_very_different_lengths_last(library: tuple) -> None:
    codes, _, _ = library
    lengths = np.array([c.sequence.shape[0] for c in codes])
    whole = RankingParams(max_duration_ratio=1.2, subsequence_ratio=None)
    ranker = Ranker(codes, target_fps=15.0, params=whole)
    q = int(np.argmin(lengths))
    d = ranker.distances(codes[q], "band-dtw")
    far = np.maximum(lengths, lengths[q]) / np.minimum(lengths, lengths[q]) > 1.2
    assert far.any() and (~far).any()
    assert d[far].min() > d[~far].max()


def test_with_stretch_matching_only_shorter_clips_are_gated(library: tuple) -> None:
    codes, _, _ = library
    lengths = np.array([c.sequence.shape[0] for c in codes])
    params = RankingParams(max_duration_ratio=1.2, subsequence_ratio=1.2)
    ranker = Ranker(codes, target_fps=15.0, params=params)
    q = int(np.argmax(lengths))
    d = ranker.distances(codes[q], "band-dtw")
    shorter = lengths * 1.2 < lengths[q]
    assert shorter.any() and (~shorter).any()
    assert d[shorter].min() > d[~shorter].max()
    q = int(np.argmin(lengths))
    assert ranker.distances(codes[q], "band-dtw").max() < 1e5  # nobody gated: all longer


def test_unknown_method_and_missing_stpm_are_errors(library: tuple) -> None:
    codes, _, _ = library
    plain = [type(c)(sequence=c.sequence, embedding=c.embedding) for c in codes]
    ranker = Ranker(plain, target_fps=15.0)
    with pytest.raises(ValueError, match="unknown method"):
        ranker.distances(plain[0], "nearest")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="no STPM"):
        ranker.distances(plain[0], "stpm")


def test_descriptors_without_bags_serve_stpm_and_refuse_bag_of_codes(library: tuple) -> None:
    codes, _, model = library
    no_bags = [
        type(c)(sequence=c.sequence, embedding=c.embedding, descriptor=c.descriptor) for c in codes
    ]
    ranker = Ranker(no_bags, target_fps=15.0, n_columns=model.pyramid.n_columns)
    assert np.all(np.isfinite(ranker.distances(no_bags[0], "stpm")))
    with pytest.raises(ValueError, match="no bag-of-codes"):
        ranker.distances(no_bags[0], "bag-of-codes")


def test_the_candidate_fraction_is_capped_and_the_floor_honoured() -> None:
    params = RankingParams()  # 200 at least, 1 % of the library, at most 1,000 from the 1 %
    assert params.candidate_count(500) == 500  # re-ranked in full
    assert params.candidate_count(50_000) == 500
    assert params.candidate_count(100_000) == 1000
    assert params.candidate_count(1_000_000) == 1000
    assert RankingParams(candidate_cap=None).candidate_count(1_000_000) == 10_000
    assert RankingParams(candidates=3000).candidate_count(1_000_000) == 3000
