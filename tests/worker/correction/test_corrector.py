"""The per-frame energy, the stateful corrector and its robustness."""

from __future__ import annotations

import numpy as np

from motion import skeleton
from worker.correction.corrector import (
    CorrectedFrame,
    CorrectorSettings,
    EnergyWeights,
    PostureCorrector,
    fill_missing,
    reacquire_gain,
)
from worker.correction.frames import bone_lengths, missing_mask
from worker.correction.model import CorrectionModel
from worker.correction.simulator import SimulatedRecording


def _frames(corrector: PostureCorrector, pair: SimulatedRecording) -> list[CorrectedFrame]:
    return [
        corrector.correct_frame(pair.kinect[t], pair.tracking[t], pair.timestamps[t])
        for t in range(pair.n_frames)
    ]


def test_frame_at_a_time_and_whole_recording_agree_exactly(
    small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    pair = train_pairs[3]
    live = small_model.corrector()
    frames = _frames(live, pair)
    batch = small_model.corrector().correct_sequence(pair.kinect, pair.tracking, pair.timestamps)
    np.testing.assert_array_equal(np.stack([f.positions for f in frames]), batch.positions)
    np.testing.assert_array_equal(np.stack([f.reconstructed for f in frames]), batch.reconstructed)
    np.testing.assert_array_equal(np.stack([f.reliability for f in frames]), batch.reliability)
    # A corrector reused after another stream gives the same result once reset.
    live.reset()
    again = _frames(live, pair)
    np.testing.assert_array_equal(np.stack([f.positions for f in again]), batch.positions)
    # ... and state matters: without the reset the result differs.
    stale = _frames(live, pair)
    assert not np.array_equal(np.stack([f.positions for f in stale]), batch.positions)


def test_the_closed_form_minimises_the_per_frame_energy() -> None:
    rng = np.random.default_rng(0)
    w = EnergyWeights(temporal_unit_cm=3.0, reliability_unit_cm=1.5)
    mu, var = rng.normal(0, 5, (20, 3)), rng.uniform(0.5, 20, (20, 3))
    p, r = rng.normal(0, 5, (20, 3)), rng.uniform(0, 1, 20)
    a, b = w.spatial / (2 * var), w.temporal / w.temporal_unit_cm**2
    c = w.reliability / w.reliability_unit_cm**2 * r[:, None] ** 2

    def energy(y: np.ndarray) -> float:
        return float(np.sum(a * (y - mu) ** 2 + b * (y - p) ** 2 + c * y**2))

    y = (a * mu + b * p) / (a + b + c)
    for _ in range(50):
        assert energy(y) <= energy(y + rng.normal(0, 0.1, y.shape))


def test_each_term_alone_behaves_as_its_definition(
    small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    pair = train_pairs[0]
    no_lengths = CorrectorSettings(length_iterations=0)
    # E_R alone with every joint present: no residual, the input comes back unchanged.
    er = small_model.corrector(small_model.weights.only(("ER",)), no_lengths)
    for t in range(5):
        if missing_mask(pair.kinect[t : t + 1], pair.tracking[t : t + 1]).any():
            continue
        out = er.correct_frame(pair.kinect[t], pair.tracking[t], pair.timestamps[t])
        np.testing.assert_allclose(out.positions, pair.kinect[t], atol=1e-9)
    # E_S alone: the output is the input plus the GP's mean residual.
    es = small_model.corrector(small_model.weights.only(("ES",)), no_lengths)
    first = es.correct_frame(pair.kinect[0], pair.tracking[0], 0.0)
    assert not np.allclose(first.positions, pair.kinect[0])


def test_missing_nan_zero_frames_and_a_mid_motion_start_never_raise(
    small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    pair = train_pairs[4]
    pos, states = pair.kinect.copy(), pair.tracking.copy()
    mid = pair.n_frames // 2
    pos, states, stamps = pos[mid:], states[mid:], pair.timestamps[mid:]  # starts mid-motion
    pos[0, [5, 6, 7]] = np.nan  # the very first frame lacks an arm
    pos[3, 9] = 0.0
    states[4, 2] = 0
    pos[6:9] = 0.0  # three lost frames
    states[6:9] = 0
    pos[10, :15] = np.nan  # five joints left, fewer than min_present: held
    corrector = small_model.corrector()
    out = [corrector.correct_frame(pos[t], states[t], stamps[t]) for t in range(len(pos))]
    for f in out:
        assert np.all(np.isfinite(f.positions))
    assert out[0].status == "corrected" and out[0].reconstructed[[5, 6, 7]].all()
    assert out[3].reconstructed[9] and out[4].reconstructed[2]
    assert [out[t].status for t in (6, 7, 8, 10)] == ["held"] * 4
    np.testing.assert_array_equal(out[6].positions, out[5].positions)
    assert out[6].reconstructed.all() and not out[6].reliability.any()
    assert out[11].status == "corrected"


def test_a_stream_that_starts_lost_passes_frames_through_as_empty(
    small_model: CorrectionModel,
) -> None:
    corrector = small_model.corrector()
    out = corrector.correct_frame(np.zeros((20, 3)), np.zeros(20, dtype=np.int8), 0.0)
    assert out.status == "empty" and out.reconstructed.all()
    assert not out.tracking().any()
    out = corrector.correct_frame(np.full((20, 3), np.nan), None, 0.033)
    assert out.status == "empty" and np.all(out.positions == 0.0)


def test_fill_from_rest_pose_and_from_the_previous_pose() -> None:
    pose = skeleton.rest_pose() * [-1, 1, -1] + [0, 100, 250]
    missing = np.zeros(20, dtype=bool)
    missing[[skeleton.INDEX["WristLeft"], skeleton.INDEX["HandLeft"]]] = True
    filled = fill_missing(pose, missing, None)
    np.testing.assert_allclose(filled, pose, atol=1e-9)  # the rest pose, turned the same way
    moved = pose + np.array([5.0, 0.0, 0.0])
    carried = fill_missing(np.where(missing[:, None], 0.0, moved), missing, pose)
    np.testing.assert_allclose(carried, moved, atol=1e-9)


def test_corrected_bone_lengths_are_steadier_than_the_input(
    small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    pair = train_pairs[2]
    out = small_model.corrector().correct_sequence(pair.kinect, pair.tracking, pair.timestamps)
    ok = ~missing_mask(pair.kinect, pair.tracking).any(axis=1)
    before = bone_lengths(pair.kinect[ok]).std(axis=0).mean()
    after = bone_lengths(out.positions[ok]).std(axis=0).mean()
    assert after < 0.5 * before


def test_a_re_acquired_joint_drops_the_temporal_term_for_two_frames(
    small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    pair = train_pairs[0]
    zero = np.all(pair.kinect == 0.0, axis=-1).any(axis=1)
    t0 = next(t for t in range(pair.n_frames - 14) if not zero[t : t + 14].any())
    hand = skeleton.INDEX["HandRight"]
    states = np.full((14, 20), 2)
    states[:10, hand] = 1  # inferred, then seen again from frame 10
    et = small_model.corrector(
        small_model.weights.only(("ET",)),
        CorrectorSettings(length_iterations=0, reacquire_frames=2, reacquire_ramp=False),
    )
    out = [
        et.correct_frame(pair.kinect[t0 + k], states[k], pair.timestamps[t0 + k]) for k in range(14)
    ]
    for k in (10, 11):  # E_T alone and no history for the hand: its residual is 0
        np.testing.assert_allclose(out[k].positions[hand], pair.kinect[t0 + k, hand], atol=1e-9)
    assert not np.allclose(out[10].positions, pair.kinect[t0 + 10])  # the others extrapolate
    assert not np.allclose(out[12].positions[hand], pair.kinect[t0 + 12, hand])


def test_the_temporal_term_is_blended_back_in_after_re_acquisition() -> None:
    since = np.array([0, 1, 2, 3, 10])
    np.testing.assert_allclose(reacquire_gain(since, 3, True), [0.25, 0.5, 0.75, 1.0, 1.0])
    np.testing.assert_allclose(reacquire_gain(since, 2, False), [0.0, 0.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(reacquire_gain(since, 0, True), np.ones(5))


def test_bone_lengths_can_come_from_the_corrected_output(
    small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    pair = train_pairs[0]
    runs = [
        small_model.corrector(settings=CorrectorSettings(lengths_from_output=k)).correct_sequence(
            pair.kinect, pair.tracking, pair.timestamps
        )
        for k in (False, True)
    ]
    assert np.isfinite(runs[1].positions).all()
    assert not np.allclose(runs[0].positions, runs[1].positions)


def test_every_corrected_joint_has_a_confidence(
    small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    from worker.correction.corrector import joint_confidence

    pair = train_pairs[2]
    out = small_model.corrector().correct_sequence(pair.kinect, pair.tracking, pair.timestamps)
    assert out.confidence is not None and out.confidence.shape == pair.tracking.shape
    assert (out.confidence >= 0).all() and (out.confidence <= 1).all()
    live = np.array([s == "corrected" for s in out.status])
    missing = (pair.tracking == 0) & live[:, None]
    tracked = (pair.tracking == 2) & live[:, None] & (out.reliability > 0.9)
    assert out.confidence[tracked].min() >= 0.9
    if missing.any():
        assert out.confidence[missing].mean() < out.confidence[tracked].mean()
    assert (out.confidence[~live] == 0).all()
    np.testing.assert_allclose(joint_confidence(np.ones(20), np.full(20, 50.0)), 1.0)
    np.testing.assert_allclose(joint_confidence(np.zeros(20), np.full(20, 3.0)), 0.5)


def test_do_no_harm_cap_bounds_how_far_well_tracked_joints_move(
    small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    from worker.correction.corrector import CorrectorSettings

    pair = train_pairs[3]
    settings = CorrectorSettings(max_move_tracked_cm=1.0, well_tracked=0.5)
    out = small_model.corrector(settings=settings).correct_sequence(
        pair.kinect, pair.tracking, pair.timestamps
    )
    live = np.array([s == "corrected" for s in out.status])[:, None]
    well = live & (pair.tracking == 2) & (out.reliability >= 0.5)
    moved = np.linalg.norm(out.positions - pair.kinect, axis=-1) * 100.0
    assert well.any() and moved[well].max() <= 1.0 + 1e-6
    free = small_model.corrector().correct_sequence(pair.kinect, pair.tracking, pair.timestamps)
    assert (np.linalg.norm(free.positions - pair.kinect, axis=-1) * 100.0)[well].max() > 1.0


def test_inlier_probability_is_the_posterior_that_the_observation_is_good() -> None:
    from worker.correction.corrector import inlier_probability

    r = np.linspace(0.0, 1.0, 20)
    var = np.full((20, 3), 4.0)
    near = inlier_probability(r, np.zeros((20, 3)), var, 0.4, 15.0)
    far = inlier_probability(r, np.full((20, 3), 10.0), var, 0.4, 15.0)
    # Certain cues stay certain; otherwise the prior's agreement raises it, disagreement lowers.
    assert near[0] == 0.0 and far[0] == 0.0 and near[-1] == 1.0 and far[-1] == 1.0
    assert (near[1:-1] > r[1:-1]).all() and (far[1:-1] < r[1:-1]).all()
    # One joint by hand: Bayes with N(0; mu, var + s^2) under each hypothesis.
    mu = np.array([3.0, -1.0, 2.0])

    def density(s: float) -> float:
        v = 4.0 + s**2
        return float(np.prod(np.exp(-0.5 * mu**2 / v) / np.sqrt(2 * np.pi * v)))

    expected = 0.3 * density(0.4) / (0.3 * density(0.4) + 0.7 * density(15.0))
    got = inlier_probability(np.array([0.3]), mu[None], np.full((1, 3), 4.0), 0.4, 15.0)
    np.testing.assert_allclose(got, [expected], rtol=1e-9)


def test_the_mixture_data_term_keeps_well_tracked_joints_nearer_their_observation(
    small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    from dataclasses import replace

    from worker.correction.training import SENSOR_NOISE_CM

    assert small_model.weights.data_term == "mixture"
    assert small_model.weights.reliability_unit_cm == SENSOR_NOISE_CM
    # The thesis's quadratic E_R with a unit as the silhouette validation chose it (4 cm).
    quadratic = CorrectionModel(
        small_model.prior,
        replace(small_model.weights, data_term="quadratic", reliability_unit_cm=4.0),
        small_model.reliability,
    )
    pair = train_pairs[3]
    moved = []
    for model in (small_model, quadratic):
        out = model.corrector().correct_sequence(pair.kinect, pair.tracking, pair.timestamps)
        live = np.array([s == "corrected" for s in out.status])[:, None]
        well = live & (pair.tracking == 2) & (out.reliability >= 0.9)
        assert well.sum() > 500
        moved.append(np.median(np.linalg.norm(out.positions - pair.kinect, axis=-1)[well]) * 100)
    assert moved[0] < 0.8 * moved[1], moved
    assert moved[0] <= 2 * SENSOR_NOISE_CM, moved


def test_no_corrected_foot_ends_below_the_lowest_foot_the_sensor_saw(
    small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    from worker.correction.corrector import FEET

    def lowest_gap(settings: CorrectorSettings, pair: SimulatedRecording) -> float:
        out = small_model.corrector(settings=settings).correct_sequence(
            pair.kinect, pair.tracking, pair.timestamps
        )
        present = ~missing_mask(pair.kinect, pair.tracking)[:, FEET]
        live = np.array([s == "corrected" for s in out.status]) & present.any(axis=1)
        raw_y = np.where(present, pair.kinect[:, FEET, 1], np.inf).min(axis=1)
        return float((out.positions[:, FEET, 1].min(axis=1) - raw_y)[live].min())

    assert CorrectorSettings().floor_from_input
    gaps_on = [lowest_gap(CorrectorSettings(), p) for p in train_pairs]
    gaps_off = [lowest_gap(CorrectorSettings(floor_from_input=False), p) for p in train_pairs]
    assert min(gaps_on) >= -1e-9
    assert min(gaps_off) < -0.005  # without the rule some foot is put more than 5 mm lower


def test_a_tracked_prior_floor_keeps_vetoed_tracked_joints_in_the_mixture(
    small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    assert small_model.weights.data_term == "mixture"
    assert CorrectorSettings().tracked_prior_floor == 0.0
    pair = train_pairs[1]
    floor = small_model.corrector(settings=CorrectorSettings(tracked_prior_floor=1.0))
    plain = small_model.corrector()
    vetoed = 0
    for t in range(pair.n_frames):
        a = floor.correct_frame(pair.kinect[t], pair.tracking[t], pair.timestamps[t])
        plain.correct_frame(pair.kinect[t], pair.tracking[t], pair.timestamps[t])
        if a.status != "corrected" or floor._inlier is None or plain._inlier is None:
            continue
        tracked = (pair.tracking[t] == 2) & ~missing_mask(
            pair.kinect[t][None], pair.tracking[t][None]
        )[0]
        # Prior probability 1 of a good observation: every tracked joint is trusted fully.
        np.testing.assert_allclose(floor._inlier[tracked], 1.0)
        vetoed += int((a.reliability[tracked] < 0.5).sum())
        assert (plain._inlier[tracked & (a.reliability < 0.5)] < 1.0).all()
    assert vetoed > 0


def test_a_lower_mobility_floor_moves_a_trusted_joint_less_in_the_length_projection() -> None:
    from worker.correction.corrector import project_lengths

    pose = skeleton.rest_pose()[None].astype(np.float64)  # cm
    lengths = bone_lengths(pose)[0]
    stretched = pose.copy()
    elbow = skeleton.INDEX["ElbowLeft"]
    stretched[0, elbow] += np.array([0.0, -10.0, 0.0])  # the untrusted elbow pulled away
    mobility = np.zeros(skeleton.N_JOINTS)
    mobility[elbow] = 1.0
    shoulder = skeleton.INDEX["ShoulderLeft"]
    moved = []
    for floor in (0.05, 0.01):
        out = project_lengths(stretched, lengths, mobility, 10, floor)
        moved.append(float(np.linalg.norm(out[0, shoulder] - pose[0, shoulder])))
    assert moved[1] < 0.5 * moved[0] and moved[0] > 0.05
    default = project_lengths(stretched, lengths, mobility, 10)
    np.testing.assert_array_equal(default, project_lengths(stretched, lengths, mobility, 10, 0.05))
