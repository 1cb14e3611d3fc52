"""Sequences at a common rate, PCA projection and the first-stage embedding."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from sklearn.base import clone

from indexer.sequences import SequenceEncoder, resample
from motion import skeleton
from motion.normalise import NormalisedMotion
from motion.pipeline import read_normalised
from motion.sample_data import generate_library


def test_resample_keeps_duration_and_end_points() -> None:
    x = np.arange(31, dtype=float)[:, None]  # 1 s at 30 fps
    y = resample(x, 30.0, 15.0)
    assert y.shape == (16, 1)
    assert y[0, 0] == 0.0 and y[-1, 0] == 30.0
    np.testing.assert_allclose(np.diff(y[:, 0]), 2.0)
    assert resample(x[:1], 30.0, 15.0).shape == (1, 1)


@pytest.fixture(scope="module")
def motions(tmp_path_factory: pytest.TempPathFactory) -> list[NormalisedMotion]:
    out = tmp_path_factory.mktemp("lib")
    clips = generate_library(Path(out), clips_per_class=2, seed=1)
    return [read_normalised(c.path, mode="clip") for c in clips]


def test_sequences_are_at_the_target_rate_and_embeddings_fixed_length(
    motions: list[NormalisedMotion],
) -> None:
    enc = SequenceEncoder(n_components=8, n_keyframes=16).fit(motions)
    assert enc.components_.shape == (8, 123)  # 60 coordinates, root and joint velocities
    assert 0.5 < enc.explained_variance_ratio_.sum() <= 1.0
    for m in motions:
        seq = enc.sequence(m)
        duration = (m.n_frames - 1) / m.fps
        assert seq.shape[0] == round(duration * 15.0) + 1
        assert enc.embed(seq).shape == (enc.embedding_dim,)


def test_the_embedding_encodes_duration(motions: list[NormalisedMotion]) -> None:
    enc = SequenceEncoder(duration_weight=10.0).fit(motions)
    seq = enc.sequence(motions[0])
    twice = resample(seq.astype(np.float64), 15.0, 7.5)  # same poses, twice as fast
    assert enc.embed(seq)[-1] - enc.embed(twice.astype(np.float32))[-1] == pytest.approx(
        10.0 * np.log(2), abs=0.2
    )


def test_save_load_round_trip(motions: list[NormalisedMotion], tmp_path: Path) -> None:
    enc = SequenceEncoder().fit(motions)
    back = SequenceEncoder.load(enc.save(tmp_path / "seq.npz"))
    np.testing.assert_array_equal(back.sequence(motions[0]), enc.sequence(motions[0]))
    with pytest.raises(ValueError):
        SequenceEncoder.load(tmp_path / "missing.npz")


def test_clone_keeps_the_parameters() -> None:
    enc = SequenceEncoder(n_components=8, target_fps=10.0, n_keyframes=8, root_velocity=False)
    assert clone(enc).get_params() == enc.get_params()


def _with_inferred(motion: NormalisedMotion, joints: list[int]) -> NormalisedMotion:
    tracking = motion.tracking.copy()
    tracking[:, joints] = 1
    return dataclasses.replace(motion, tracking=tracking)


def test_a_fully_measured_motion_is_projected_as_before(motions: list[NormalisedMotion]) -> None:
    enc = SequenceEncoder().fit(motions)
    plain = clone(enc).set_params(weigh_reliability=False)
    plain.mean_, plain.components_ = enc.mean_, enc.components_
    np.testing.assert_array_equal(enc.sequence(motions[0]), plain.sequence(motions[0]))
    assert enc.reliability(motions[0]) is None


def test_inferred_joints_pull_the_codes_less(motions: list[NormalisedMotion]) -> None:
    """Weighted projection: the codes lean towards the measured joints (the step cost does the
    rest: tests/indexer/test_weighted_steps.py)."""
    enc = SequenceEncoder().fit(motions)
    legs = [skeleton.INDEX[n] for n in ("KneeLeft", "AnkleLeft", "FootLeft")]
    clean = motions[0]
    broken = dataclasses.replace(clean, positions=clean.positions.copy())
    broken.positions[:, legs] = 0.0  # the sensor snapped the leg to the pelvis
    truth = enc.sequence(clean)
    plain = clone(enc).set_params(weigh_reliability=False)
    plain.mean_, plain.components_ = enc.mean_, enc.components_
    weighted_error = np.linalg.norm(enc.sequence(_with_inferred(broken, legs)) - truth)
    plain_error = np.linalg.norm(plain.sequence(broken) - truth)
    assert weighted_error < plain_error
    reliability = enc.reliability(_with_inferred(broken, legs))
    assert reliability is not None and reliability.basis.shape == (24, 18)  # and velocities


def test_an_index_built_before_reliability_weighting_keeps_its_ranking(
    motions: list[NormalisedMotion], tmp_path: Path
) -> None:
    path = SequenceEncoder().fit(motions).save(tmp_path / "seq.npz")
    with np.load(path) as data:
        arrays = dict(data)
    meta = json.loads(str(arrays.pop("meta")))
    del meta["params"]["weigh_reliability"]
    meta["version"] = 1  # what the index builds of 2026-12-17 wrote
    np.savez(path, meta=json.dumps(meta), **arrays)
    assert SequenceEncoder.load(path).weigh_reliability is False
    meta["version"] = 5
    np.savez(path, meta=json.dumps(meta), **arrays)
    with pytest.raises(ValueError, match="version 5"):
        SequenceEncoder.load(path)


@pytest.mark.parametrize("version", [1, 2])
def test_an_index_built_before_the_velocity_parameters_keeps_its_features(
    motions: list[NormalisedMotion], tmp_path: Path, version: int
) -> None:
    legacy = SequenceEncoder(
        velocity_frame="clip",
        velocity_smooth_s=0.0,
        velocity_cap_cm=None,
        joint_velocity_s=0.0,
        stance_centring=0.0,
    )
    path = legacy.fit(motions).save(tmp_path / "seq.npz")
    with np.load(path) as data:
        arrays = dict(data)
    meta = json.loads(str(arrays.pop("meta")))
    for name in ("velocity_frame", "velocity_smooth_s", "velocity_cap_cm"):
        del meta["params"][name]
    del meta["params"]["velocity_saturation_cm_s"], meta["params"]["joint_velocity_s"]
    del meta["params"]["joint_velocity_cap_cm"], meta["params"]["stance_centring"]
    meta["version"] = version
    np.savez(path, meta=json.dumps(meta), **arrays)
    back = SequenceEncoder.load(path)
    assert back.velocity_frame == "clip" and back.velocity_cap_cm is None
    assert back.joint_velocity_s == 0.0 and back.stance_centring == 0.0
    np.testing.assert_array_equal(back.sequence(motions[1]), legacy.sequence(motions[1]))


def test_an_index_built_before_joint_velocities_and_the_centred_stance_keeps_its_features(
    motions: list[NormalisedMotion], tmp_path: Path
) -> None:
    """Version 3 (2026-12-22) stored ``joint_velocity_s`` (0) but not the stance centring."""
    legacy = SequenceEncoder(joint_velocity_s=0.0, stance_centring=0.0)
    path = legacy.fit(motions).save(tmp_path / "seq.npz")
    with np.load(path) as data:
        arrays = dict(data)
    meta = json.loads(str(arrays.pop("meta")))
    del meta["params"]["joint_velocity_cap_cm"], meta["params"]["stance_centring"]
    meta["version"] = 3
    np.savez(path, meta=json.dumps(meta), **arrays)
    back = SequenceEncoder.load(path)
    assert back.joint_velocity_s == 0.0 and back.stance_centring == 0.0
    assert back.joint_velocity_cap_cm is None
    assert back.components_.shape[1] == back.features.n_features == 63
    np.testing.assert_array_equal(back.sequence(motions[1]), legacy.sequence(motions[1]))
    now = SequenceEncoder.load(SequenceEncoder().fit(motions).save(tmp_path / "now.npz"))
    assert now.get_params() == SequenceEncoder().get_params()
