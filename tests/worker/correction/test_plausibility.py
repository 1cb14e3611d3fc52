"""Checks without ground truth, and the corrector undoing leg swaps."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from motion import skeleton
from tests.support.correction import clean_sample
from worker.correction.corrector import (
    LEG_JOINTS,
    LEG_PAIRS,
    SWAP_ORDER,
    CorrectorSettings,
    LegSwapFilter,
    leg_prior_loglik,
    leg_step_loglik,
    legs_jumped,
    legs_swapped,
)
from worker.correction.model import CorrectionModel
from worker.correction.plausibility import (
    crossed_legs,
    floor_height,
    floor_penetration,
    joint_angle_violations,
)
from worker.correction.simulator import Camera, SimulatedRecording, place, simulate

_I = skeleton.INDEX


def _standing() -> tuple[np.ndarray, np.ndarray]:
    clean, fps = clean_sample("wave", 0)
    cm = place(clean, Camera(2.5, 0.8, 0.0), fps) * 100.0
    return cm, np.ones(cm.shape[:2], dtype=bool)


def test_a_clean_motion_breaks_no_limit_and_a_broken_knee_does() -> None:
    cm, present = _standing()
    assert not joint_angle_violations(cm, present).any()
    broken = cm.copy()
    knee, hip, ankle = _I["KneeLeft"], _I["HipLeft"], _I["AnkleLeft"]
    # Fold the shank back onto the thigh: the interior angle goes to ~0.
    broken[:, ankle] = broken[:, hip] + 0.1 * (broken[:, knee] - broken[:, hip])
    bad = joint_angle_violations(broken, present)
    assert bad[:, 1].all() and not bad[:, [0, 2, 3]].any()  # HINGES: left elbow, left knee
    assert not joint_angle_violations(broken, present & (np.arange(20) != ankle)).any()


def test_floor_penetration_against_the_raw_floor() -> None:
    cm, present = _standing()
    floor = floor_height(cm, present)
    assert floor is not None
    assert floor_penetration(cm, present, floor).mean() < 0.06
    sunk = cm.copy()
    sunk[:, _I["FootRight"], 1] -= 10.0
    assert floor_penetration(sunk, present, floor).mean() > 0.9


def test_crossed_legs_and_the_jump_cue() -> None:
    cm, present = _standing()
    assert not crossed_legs(cm, present).any()
    swapped = cm.copy()
    swapped[:, LEG_PAIRS[:, [0, 1]]] = cm[:, LEG_PAIRS[:, [1, 0]]]
    assert crossed_legs(swapped, present).all()
    # From one frame to the next, the legs jumping to each other's places is found too.
    assert legs_jumped(swapped[5], present[5], cm[4], 4.0)
    assert not legs_jumped(cm[5], present[5], cm[4], 4.0)
    hidden = present[5].copy()
    hidden[_I["FootLeft"]] = False
    assert not legs_jumped(swapped[5], hidden, cm[4], 4.0)
    assert not legs_swapped(cm[5], present[5])


def _side_views_with_swaps() -> list[tuple[SimulatedRecording, np.ndarray, np.ndarray]]:
    """Generated motions seen from 70° through the current simulator, with the lower legs
    swapped (as the ``leg-swap`` family does) in two episodes where all are present."""
    out = []
    for label in ("walk", "kick", "squat"):
        clean, fps = clean_sample(label, 0)
        for seed in (2, 3):
            pair = simulate(clean, fps=fps, camera=Camera(2.5, 0.8, 70.0), seed=seed)
            swapped = np.zeros(pair.n_frames, dtype=bool)
            swapped[30:45] = swapped[70:90] = True
            swapped &= (pair.tracking[:, LEG_JOINTS] > 0).all(axis=1)
            kinect = pair.kinect.copy()
            kinect[swapped] = pair.kinect[swapped][:, SWAP_ORDER]
            out.append((pair, kinect, swapped))
    return out


def test_the_corrector_undoes_simulated_leg_swaps(small_model: CorrectionModel) -> None:
    def shares(settings: CorrectorSettings) -> tuple[float, float]:
        found, false = [], []
        for pair, kinect, swapped in _side_views_with_swaps():
            corrector = small_model.corrector(settings=settings)
            out = corrector.correct_sequence(kinect, pair.tracking, pair.timestamps)
            assert out.legs_unswapped is not None
            found.append(out.legs_unswapped[swapped].mean())
            false.append(out.legs_unswapped[~swapped].mean())
        return float(np.mean(found)), float(np.mean(false))

    # The evidence filter, even with this small prior that never saw a swap: measured 0.81
    # found against 0.07 false (the data tier's 20-clip model on Bandai-Namco: ≥ 0.94 and no
    # false frame, docs/correction.md); the first, heuristic tracker: 0.57 against 0.56.
    found, false = shares(CorrectorSettings(unswap_legs=True))
    assert found > 0.7 and false < 0.15, (found, false)
    old_found, old_false = shares(CorrectorSettings(unswap_legs=True, leg_swap_method="heuristic"))
    assert old_false > false + 0.3, (old_found, old_false)
    # This model was trained on the current simulator alone: by default it does not unswap.
    assert not small_model.knows_leg_swaps()
    pair, kinect, _ = _side_views_with_swaps()[0]
    off = small_model.corrector().correct_sequence(kinect, pair.tracking, pair.timestamps)
    assert off.legs_unswapped is not None and not off.legs_unswapped.any()


def test_unswapping_is_on_for_a_prior_trained_with_leg_swaps(small_model: CorrectionModel) -> None:
    trained = replace(small_model, training={"trained_families": ["capsules", "leg-swap"]})
    assert trained.knows_leg_swaps() and trained.corrector().settings.unswap_legs
    assert not trained.corrector(settings=CorrectorSettings(unswap_legs=False)).settings.unswap_legs
    kept = replace(small_model, training={"trained_families": ["capsules", "legs-kept"]})
    assert not kept.corrector().settings.unswap_legs


def test_the_evidence_filter_changes_nothing_where_it_finds_no_swap(
    small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    # The filter reuses the chosen hypothesis's prior prediction: where it keeps the legs as
    # observed the output must be the plain corrector's, bit for bit.
    for pair in train_pairs[:3]:
        on = small_model.corrector(settings=CorrectorSettings(unswap_legs=True))
        a = on.correct_sequence(pair.kinect, pair.tracking, pair.timestamps)
        b = small_model.corrector().correct_sequence(pair.kinect, pair.tracking, pair.timestamps)
        assert a.legs_unswapped is not None and not a.legs_unswapped.any()
        np.testing.assert_array_equal(a.positions, b.positions)


def test_leg_step_and_prior_likelihoods() -> None:
    cm, _ = _standing()
    swapped = cm[5][SWAP_ORDER]
    kept, flipped = leg_step_loglik(cm[5], cm[4][LEG_JOINTS], 6.0)
    assert kept > flipped + 10
    kept, flipped = leg_step_loglik(swapped, cm[4][LEG_JOINTS], 6.0)
    assert flipped > kept + 10
    assert (SWAP_ORDER[SWAP_ORDER] == np.arange(20)).all()
    states = np.full(20, 2)
    var = np.full((20, 3), 1.0)
    near = leg_prior_loglik(np.zeros((20, 3)), var, states, 2.0, 15.0)
    far = leg_prior_loglik(np.full((20, 3), 18.0), var, states, 2.0, 15.0)
    assert near > far + 10
    # An inferred leg is less sure to be good: a wrong prediction costs it less.
    inferred = np.where(np.isin(np.arange(20), LEG_JOINTS), 1, 2)
    assert leg_prior_loglik(np.full((20, 3), 18.0), var, inferred, 2.0, 15.0) > far


def test_the_leg_swap_filter_follows_flips_and_needs_evidence() -> None:
    f = LegSwapFilter()
    none = np.zeros(2)
    kept_step = np.array([-10.0, -40.0])
    flip_step = np.array([-40.0, -10.0])
    probs = [f.step(none, kept_step, 0.05) for _ in range(5)]
    assert max(probs) < 0.1
    assert f.step(none, flip_step, 0.05) > 0.9  # the raw legs jumped: swapped
    assert all(f.step(none, kept_step, 0.05) > 0.9 for _ in range(5))
    assert f.step(none, flip_step, 0.05) < 0.1  # and back
    # Without any step evidence, a prior preference must be kept up to move the state.
    f.reset()
    assert f.step(np.array([0.0, 1.0]), None, 0.05) < 0.5
    assert f.step(np.array([0.0, -8.0]), None, 0.05) < 1e-3


def test_the_swapped_hypothesis_is_predicted_exactly_from_its_affected_joints(
    small_model: CorrectionModel,
) -> None:
    from worker.correction.corrector import SWAP_AFFECTED
    from worker.correction.frames import features, retarget, sensor_direction, to_body

    cm, _ = _standing()
    both = np.stack([cm[5], cm[5][SWAP_ORDER]])
    body, yaw, root = to_body(both)
    x = features(retarget(body), np.full((2, 20), 2), sensor_direction(yaw, root))
    mu, var = small_model.prior.predict(x)
    # Only the legs and the hips see the swap in their features ...
    others = np.setdiff1d(np.arange(20), SWAP_AFFECTED)
    np.testing.assert_array_equal(x[0, others], x[1, others])
    assert not np.allclose(mu[0, SWAP_AFFECTED], mu[1, SWAP_AFFECTED])
    # ... and predicting those alone gives the full prediction's numbers.
    key = tuple(int(j) for j in SWAP_AFFECTED)
    part_mu, part_var = small_model.prior.predict_joints(x[1:, SWAP_AFFECTED], key)
    np.testing.assert_allclose(part_mu[0], mu[1, SWAP_AFFECTED], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(part_var[0], var[1, SWAP_AFFECTED], rtol=1e-12, atol=1e-12)


def test_the_legs_sides_along_the_hip_line() -> None:
    from worker.correction.corrector import legs_sides_cm

    cm, present = _standing()
    own = legs_sides_cm(cm[5], present[5])
    assert own is not None and own > 4.0
    swapped = legs_sides_cm(cm[5][SWAP_ORDER], present[5])
    assert swapped is not None and abs(swapped + own) < 1e-9
    hidden = present[5].copy()
    hidden[_I["HipRight"]] = False
    assert legs_sides_cm(cm[5], hidden) is None
