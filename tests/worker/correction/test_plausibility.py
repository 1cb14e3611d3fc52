"""Checks without ground truth, and the corrector undoing leg swaps."""

from __future__ import annotations

import numpy as np

from motion import skeleton
from tests.support.correction import clean_sample
from worker.correction.corrector import (
    LEG_PAIRS,
    CorrectorSettings,
    legs_jumped,
    legs_swapped,
)
from worker.correction.model import CorrectionModel
from worker.correction.noise.families import simulate_spec
from worker.correction.plausibility import (
    crossed_legs,
    floor_height,
    floor_penetration,
    joint_angle_violations,
)
from worker.correction.simulator import Camera, place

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


def test_the_corrector_undoes_simulated_leg_swaps(small_model: CorrectionModel) -> None:
    clean, fps = clean_sample("walk", 0)
    pair = simulate_spec(clean, fps=fps, camera=Camera(2.5, 0.8, 80.0),
                         spec={"legs": "leg-swap"}, seed=2)  # fmt: skip
    assert pair.swapped is not None and pair.swapped.sum() > 5
    corrector = small_model.corrector(settings=CorrectorSettings(unswap_legs=True))
    out = corrector.correct_sequence(pair.kinect, pair.tracking, pair.timestamps)
    assert out.legs_unswapped is not None
    found = out.legs_unswapped[pair.swapped].mean()
    false = out.legs_unswapped[~pair.swapped].mean()
    # Measured 0.71 found against 0.39 false at this side view: better than chance, not good
    # enough to be on by default (docs/correction.md).
    assert found > false + 0.2, (found, false)
    off = small_model.corrector().correct_sequence(pair.kinect, pair.tracking, pair.timestamps)
    assert off.legs_unswapped is not None and not off.legs_unswapped.any()
