"""The joint-limit do-no-harm rule (``CorrectorSettings.angles_from_input``, issue 14)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from motion import skeleton
from motion.clip import FloatArray
from worker.correction.corrector import (
    HINGE_CHAINS,
    HINGES,
    CorrectorSettings,
    limit_angles,
)
from worker.correction.frames import CM_PER_M, bone_lengths, missing_mask, to_body
from worker.correction.model import CorrectionModel
from worker.correction.plausibility import joint_angle_violations
from worker.correction.simulator import SimulatedRecording

_I = skeleton.INDEX
_ALL = np.ones(skeleton.N_JOINTS, dtype=bool)


def _bent_pose() -> FloatArray:
    """The rest pose (body frame, cm) with the knees and elbows bent by 60° (interior 120°)."""
    pose: FloatArray = to_body(skeleton.rest_pose().astype(np.float64)[None])[0][0]
    for _, b, c, d in HINGE_CHAINS:
        lower = pose[c] - pose[b]
        # Each hinge bent by 60°: the shins back (the way a knee flexes), the forearms forward.
        sign = -1.0 if skeleton.JOINTS[b].startswith("Knee") else 1.0
        n = np.linalg.norm(lower)
        direction = lower / n * np.cos(np.radians(60)) + sign * np.array([0, 0, 1.0]) * np.sin(
            np.radians(60)
        )
        new_c = pose[b] + direction / np.linalg.norm(direction) * n
        pose[d] += new_c - pose[c]
        pose[c] = new_c
    return pose


def _fold(pose: FloatArray, hinge: int, interior_deg: float) -> FloatArray:
    """``pose`` with the chain ``HINGE_CHAINS[hinge]`` folded to the given interior angle."""
    a, b, c, d = HINGE_CHAINS[hinge]
    out = pose.copy()
    up = (out[a] - out[b]) / np.linalg.norm(out[a] - out[b])
    lower = out[c] - out[b]
    side = lower - (lower @ up) * up
    side /= np.linalg.norm(side)
    angle = np.radians(interior_deg)
    new_c = out[b] + (np.cos(angle) * up + np.sin(angle) * side) * np.linalg.norm(lower)
    out[d] += new_c - out[c]
    out[c] = new_c
    return out


def _violations(pose: FloatArray) -> NDArray[np.bool_]:
    return np.asarray(joint_angle_violations(pose[None], _ALL[None])[0], dtype=bool)


def test_the_rule_restores_an_in_limit_angle_the_sensor_saw() -> None:
    observed = _bent_pose()
    assert not _violations(observed).any()
    knee = 1  # left knee
    corrected = _fold(observed, knee, 12.0)
    assert _violations(corrected)[knee]
    before = corrected.copy()
    moved = limit_angles(corrected, observed, _ALL)
    np.testing.assert_array_equal(moved, [False, True, False, False])
    assert not _violations(corrected).any()
    np.testing.assert_allclose(bone_lengths(corrected[None]), bone_lengths(before[None]))
    a, b, c, d = HINGE_CHAINS[knee]
    changed = np.flatnonzero(np.abs(corrected - before).sum(axis=1) > 1e-9)
    assert set(changed) <= {b, c, d} and c in changed  # the hip stays
    # Just enough: the knee ends at the limit (and the margin), not at the sensor's 120°.
    u, v = corrected[a] - corrected[b], corrected[c] - corrected[b]
    interior = np.degrees(np.arccos(u @ v / np.linalg.norm(u) / np.linalg.norm(v)))
    assert abs(interior - 25.5) < 1e-6


def test_the_rule_straightens_a_knee_bent_backwards() -> None:
    observed = to_body(skeleton.rest_pose().astype(np.float64)[None])[0][0]  # straight legs
    corrected = observed.copy()
    b = HINGE_CHAINS[3, 1]  # the right knee
    corrected[b, 2] -= 9.0  # the knee pushed 9 cm back of the hip–ankle line
    assert not _violations(observed).any()
    assert _violations(corrected)[3]
    before = corrected.copy()
    limit_angles(corrected, observed, _ALL)
    assert not _violations(corrected).any()
    # Only the knee moves, forward, to just inside the limit (9 cm back → 4.75 cm).
    changed = np.flatnonzero(np.abs(corrected - before).sum(axis=1) > 1e-9)
    np.testing.assert_array_equal(changed, [b])
    np.testing.assert_allclose(corrected[b] - before[b], [0.0, 0.0, 9.0 - 4.75], atol=1e-6)


def test_the_rule_does_nothing_where_the_sensor_was_no_better_or_nothing_is_broken() -> None:
    observed = _bent_pose()
    fine = observed.copy()
    fine[_I["WristLeft"]] += np.array([1.0, -1.0, 0.5])  # moved, still in its limits
    kept = fine.copy()
    assert not limit_angles(fine, observed, _ALL).any()
    np.testing.assert_array_equal(fine, kept)
    # The sensor's own elbow folded further than the correction's: nothing to undo.
    sensor = _fold(observed, 0, 8.0)
    corrected = _fold(observed, 0, 15.0)
    kept = corrected.copy()
    assert not limit_angles(corrected, sensor, _ALL).any()
    np.testing.assert_array_equal(corrected, kept)
    # A hinge with a joint the sensor did not report is left alone.
    corrected = _fold(observed, 0, 12.0)
    kept = corrected.copy()
    present = _ALL.copy()
    present[_I["WristLeft"]] = False
    assert not limit_angles(corrected, observed, present).any()
    np.testing.assert_array_equal(corrected, kept)


def test_the_check_and_the_rule_share_the_limits() -> None:
    from worker.correction import plausibility

    assert plausibility.HINGES == HINGES
    assert [h[:3] for h in HINGE_CHAINS.tolist()] == [list(h) for h in HINGES]


def test_the_corrector_adds_no_joint_limit_violation_the_sensor_did_not_have(
    small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    assert CorrectorSettings().angles_from_input  # on by default
    counts = {False: 0, True: 0}
    raw_count = 0
    for pair in train_pairs:
        present = ~missing_mask(pair.kinect, pair.tracking)
        raw = joint_angle_violations(np.nan_to_num(pair.kinect) * CM_PER_M, present).astype(bool)
        raw_count += int(raw.sum())
        for on in (False, True):
            corrector = small_model.corrector(settings=CorrectorSettings(angles_from_input=on))
            out = corrector.correct_sequence(pair.kinect, pair.tracking, pair.timestamps)
            live = np.array([s == "corrected" for s in out.status])
            bad = joint_angle_violations(out.positions * CM_PER_M, present & live[:, None])
            # With the rule no hinge breaks a limit the sensor kept (the output's own facing
            # may differ from the input's by a little: a margin of 0.5° / 0.25 cm covers it).
            if on:
                assert not (bad & ~raw & live[:, None]).any()
            counts[on] += int(bad.sum())
    assert counts[True] <= min(counts[False], raw_count)
