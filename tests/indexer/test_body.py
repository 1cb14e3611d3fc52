"""Partial-body search (issue 19): body names and weights, and ranking on a part of the body."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from indexer.body import (
    ARM_SHOULDER_RELATIVE,
    BODY_NAMES,
    WHOLE,
    BodyMethodError,
    BodyWeightError,
    EmptyBodyError,
    UnknownBodyPartError,
    UnknownJointError,
    parse_body,
)
from indexer.engine import BodyQuery, Ranker, RankingParams, RetrievalModel
from indexer.features import FrameFeatures
from indexer.library_index import LibraryIndex, load_clip
from indexer.sequences import SequenceEncoder
from indexer.weighted_steps import body_embeddings
from motion import skeleton
from motion.normalise import NormalisedMotion
from motion.pipeline import read_normalised
from motion.sample_data import generate_library

ARMS = [skeleton.INDEX[f"{j}{s}"] for j in ("Elbow", "Wrist", "Hand") for s in ("Left", "Right")]


# --- parsing -------------------------------------------------------------------------------


def test_named_parts_hold_their_joints() -> None:
    assert BODY_NAMES == (
        "whole", "upper", "lower", "arms", "legs",
        "left-arm", "right-arm", "left-leg", "right-leg",
    )  # fmt: skip
    assert parse_body(None) is WHOLE and parse_body("whole").is_whole
    arm = parse_body("right-arm")
    counted = {skeleton.JOINTS[j] for j, w in enumerate(arm.joints) if w > 0}
    assert counted == {"ElbowRight", "WristRight", "HandRight"} and arm.root_velocity == 0
    assert parse_body("LEGS").root_velocity == 1.0 and parse_body("left-leg").root_velocity == 0
    assert parse_body("lower").joints == parse_body("legs").joints
    upper = {skeleton.JOINTS[j] for j, w in enumerate(parse_body("upper").joints) if w > 0}
    assert {"Head", "ShoulderLeft", "HandRight"} <= upper and "HipLeft" not in upper
    assert parse_body("arms").as_dict()["name"] == "arms"


def test_explicit_weights_as_text_or_mapping() -> None:
    body = parse_body("HandRight=1, ElbowRight=0.5")
    assert body.joints[skeleton.INDEX["ElbowRight"]] == 0.5
    assert body.name == "ElbowRight=0.5,HandRight=1"
    assert parse_body({"HandRight": 1, "ElbowRight": 0.5}) == body
    assert parse_body({"root_velocity": 1.0}).root_velocity == 1.0
    every = {name: 1 for name in skeleton.JOINTS} | {"root_velocity": 1}
    assert parse_body(every) is WHOLE  # all ones is the whole body, ranked as before


@pytest.mark.parametrize(
    ("spec", "error", "named"),
    [
        ("torso", UnknownBodyPartError, "torso"),
        ("HandRight", UnknownBodyPartError, "HandRight"),
        ("HandRight=1,=2", UnknownBodyPartError, "Joint=weight"),
        (42, UnknownBodyPartError, "42"),
        ("Tail=1", UnknownJointError, "Tail"),
        ({"HandRight": 1.5}, BodyWeightError, "HandRight"),
        ("HandRight=-0.1", BodyWeightError, "HandRight"),
        ("HandRight=nan", BodyWeightError, "HandRight"),
        ("HandRight=heavy", BodyWeightError, "heavy"),
        ({"HandRight": True}, BodyWeightError, "HandRight"),
        ("HandRight=0,ElbowRight=0", EmptyBodyError, "0"),
        ("HipCenter=1", EmptyBodyError, "nothing"),
        ({}, EmptyBodyError, "no joint"),
    ],
)
def test_bad_bodies_are_typed_errors_that_name_the_problem(
    spec: object, error: type[Exception], named: str
) -> None:
    with pytest.raises(error, match=named) as info:
        parse_body(spec)  # type: ignore[arg-type]
    assert info.value.kind == error.__name__.removesuffix("Error")  # type: ignore[attr-defined]


def test_feature_weights_follow_the_features() -> None:
    arms = parse_body("arms")
    w = arms.feature_weights(FrameFeatures())
    assert w.shape == (63,) and w[-3:].sum() == 0 and w.sum() == 18
    w = parse_body("legs").feature_weights(FrameFeatures(joint_velocity_s=0.1))
    assert w.shape == (123,) and w[60:63].tolist() == [1, 1, 1] and w[63:].sum() == 24


def test_arms_are_also_compared_about_their_shoulders() -> None:
    """The named arm parts add each arm joint relative to its shoulder (position, velocity)."""
    arms = parse_body("arms")
    assert arms.shoulder_relative == ARM_SHOULDER_RELATIVE and not arms.is_whole
    features = FrameFeatures(joint_velocity_s=0.3)
    rows = arms.relative_rows(features)
    assert rows is not None and rows.shape == (36, 123)  # 6 joints, 3 axes, positions + velocities
    hand, shoulder = skeleton.INDEX["HandRight"], skeleton.INDEX["ShoulderRight"]
    x = np.zeros(123)
    x[3 * hand], x[3 * shoulder] = 5.0, 2.0  # the hand 3 cm beyond its shoulder along x
    x[63 + 3 * hand] = 1.0
    gain = np.sqrt(ARM_SHOULDER_RELATIVE)
    # the hand 3 beyond its shoulder, the elbow and wrist (at 0) 2 before it, the hand's speed
    got = sorted(np.round(rows @ x / gain, 9)[np.abs(rows @ x) > 0])
    assert got == [-2.0, -2.0, 1.0, 3.0]
    # the whole torso moved: nothing changes about the shoulders
    torso = np.tile(np.array([1.0, -2.0, 0.5]), 41)[:123]
    assert np.allclose(rows @ torso, 0.0)
    right = parse_body("right-arm").relative_rows(FrameFeatures())
    assert right is not None and right.shape == (9, 63) and right[:, 3 * shoulder].sum() < 0
    for plain in ("whole", "upper", "legs", "HandRight=1"):
        assert parse_body(plain).relative_rows(features) is None
    with pytest.raises(BodyWeightError, match="shoulder_relative"):
        dataclasses.replace(arms, shoulder_relative=-1.0)


def test_the_first_stage_metric_counts_the_shoulder_terms(library: tuple) -> None:
    """‖(a − b) S‖² = Σ_d w_d ((Cᵀ(a − b))_d)² + Σ_r (r · Cᵀ(a − b))² for codes a, b."""
    _, _, _, model = library
    enc = model.sequences
    arms = parse_body("arms")
    w, rows = arms.feature_weights(enc.features), arms.relative_rows(enc.features)
    assert rows is not None
    a, b = np.random.default_rng(0).normal(size=(2, enc.n_components))
    x = (a - b) @ enc.components_
    expected = float(np.sum(w * x**2) + np.sum((rows @ x) ** 2))
    got = float(np.sum(((a - b) @ enc.body_root(arms)) ** 2))
    assert got == pytest.approx(expected, rel=1e-9)


# --- ranking -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def library(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[list, list, list[str], RetrievalModel]:
    out = Path(tmp_path_factory.mktemp("lib"))
    clips = generate_library(out, clips_per_class=4, seed=2)
    motions = [read_normalised(c.path, mode="clip") for c in clips]
    # This file's premise: a whole-body query with punch arms and kick legs ranks with the
    # kicks. The centred stance (issue 13) subtracts the legs' mean posture, and the generated
    # clips then rank by their arms, so the premise is tested without it.
    model = RetrievalModel.fit(motions, sequences=SequenceEncoder(stance_centring=0.0))
    return motions, [model.encode(m) for m in motions], [c.label for c in clips], model


def _swap_arms(arms: NormalisedMotion, rest: NormalisedMotion) -> NormalisedMotion:
    """``rest`` (its legs, torso and path) with the arms of ``arms``, over the shorter one."""
    n = min(arms.n_frames, rest.n_frames)
    fields = {}
    for f in dataclasses.fields(rest):
        value = getattr(rest, f.name)
        if isinstance(value, np.ndarray) and value.shape[:1] == (rest.n_frames,):
            fields[f.name] = value[:n].copy()
    out = dataclasses.replace(rest, **fields)
    out.positions[:, ARMS] = arms.positions[:n, ARMS]
    return out


def test_whole_body_ranks_bit_for_bit_as_before(library: tuple) -> None:
    """``body=whole`` gives the distances of the ranking before partial-body search existed:
    the FAISS first stage, banded DTW (reliability-weighted) on its top candidates, the rest
    after them in first-stage order — recomputed here from those parts."""
    _, codes, _, _ = library
    params = RankingParams(candidates=5, exact_up_to=0)
    ranker = Ranker(codes, target_fps=15.0, params=params)
    embeddings = np.stack([c.embedding for c in codes]).astype(np.float32)
    for code in codes[:6]:
        first = ((embeddings - code.embedding[None, :]) ** 2).sum(axis=1)
        top = np.argsort(first, kind="stable")[:5].astype(np.int64)
        dtw = params.rerank(ranker.store, code.sequence, top, 15.0, reliability=code.reliability)
        rest = np.setdiff1d(np.arange(len(codes)), top)
        expected = np.empty(len(codes))
        expected[top] = dtw
        expected[rest] = dtw.max() + 1.0 + np.argsort(np.argsort(first[rest], kind="stable"))
        got = ranker.distances(code)
        assert np.array_equal(got[top], expected[top])  # the DTW distances, bit for bit
        assert np.array_equal(np.argsort(got, kind="stable"), np.argsort(expected, kind="stable"))
        assert np.array_equal(ranker.distances(code, part=None), got)
    # all-ones explicit weights are the whole body, not a part that happens to be complete
    assert parse_body({n: 1 for n in skeleton.JOINTS} | {"root_velocity": 1}).is_whole


def test_an_all_features_part_equals_the_whole_body_dtw(library: tuple) -> None:
    """Weights 1 on every feature through the part's machinery give the plain DTW distances."""
    motions, codes, _, model = library
    ranker = Ranker(codes, target_fps=15.0)
    almost = dataclasses.replace(WHOLE, name="all")  # not ``is_whole`` by identity of the path
    part = BodyQuery(
        body=almost,
        steps=model.sequences.body_steps(motions[0], almost),
        root=model.sequences.body_root(almost),
    )
    np.testing.assert_allclose(
        ranker.distances(codes[0], "band-dtw", part=part),
        ranker.distances(codes[0], "band-dtw"),
        rtol=1e-6,
        atol=1e-9,
    )


def test_arms_find_the_clip_whose_arms_match_whatever_the_legs_do(library: tuple) -> None:
    motions, codes, labels, model = library
    ranker = Ranker(codes, target_fps=15.0)
    for legs in ("kick", "run"):
        punch = labels.index("punch")
        hybrid = _swap_arms(motions[punch], motions[labels.index(legs)])
        code = model.encode(hybrid)
        whole = ranker.distances(code)
        part = BodyQuery.of(model.sequences, hybrid, parse_body("arms"))
        arms = ranker.distances(code, part=part)
        assert labels[int(np.argmin(whole))] == legs  # the whole body follows the legs
        assert int(np.argmin(arms)) == punch  # the arms find the clip they came from


def test_the_part_first_stage_keeps_the_part_neighbours(library: tuple) -> None:
    """Above ``exact_up_to`` the candidates are the part-weighted embedding's nearest."""
    motions, codes, labels, model = library
    punch = labels.index("punch")
    hybrid = _swap_arms(motions[punch], motions[labels.index("kick")])
    part = BodyQuery.of(model.sequences, hybrid, parse_body("arms"))
    few = Ranker(codes, target_fps=15.0, params=RankingParams(candidates=4, exact_up_to=0))
    d = few.distances(model.encode(hybrid), part=part)
    top = np.argsort(d)[:4]
    assert int(top[0]) == punch and labels[int(top[1])] == "punch"
    # the transform keeps the duration and maps a part's codes linearly
    emb = codes[0].embedding
    assert body_embeddings(emb, np.eye(model.sequences.n_components))[-1] == emb[-1]


def test_stpm_and_bag_of_codes_refuse_a_part(library: tuple) -> None:
    motions, codes, _, model = library
    ranker = Ranker(codes, target_fps=15.0)
    part = BodyQuery.of(model.sequences, motions[0], parse_body("arms"))
    with pytest.raises(BodyMethodError, match="stpm"):
        ranker.distances(codes[0], "stpm", part=part)


def test_library_index_searches_a_part(built: tuple[Path, Path]) -> None:
    lib, index = built
    with LibraryIndex(index) as library:
        wave = load_clip(lib / "wave_01.bvh").motion
        clap = load_clip(lib / "clap_01.bvh").motion
        hybrid = _swap_arms(clap, load_clip(lib / "kick_01.bvh").motion)
        whole, _ = library.search(hybrid, k=3)
        arms, timings = library.search(hybrid, k=3, body="arms")
        same, _ = library.search(wave, k=5, body="whole")
        before, _ = library.search(wave, k=5)
        with pytest.raises(UnknownBodyPartError):
            library.search(wave, body="tail")
        with pytest.raises(BodyMethodError):
            library.search(wave, body="arms", method="bag-of-codes")
        library.params = dataclasses.replace(library.params, candidates=4, exact_up_to=0)
        few, _ = library.search(hybrid, k=3, body="arms")
    assert whole[0].label == "kick" and arms[0].label == "clap"
    assert arms[0].source_path.endswith("clap_01.bvh") and "rerank_ms" in timings
    assert [(h.id, h.score) for h in same] == [(h.id, h.score) for h in before]
    assert few[0].source_path.endswith("clap_01.bvh")
