"""The noise families: the current simulator kept, each family doing what its name says."""

from __future__ import annotations

import numpy as np
import pytest

from motion import skeleton
from tests.support.correction import clean_sample
from worker.correction.errors import NoiseFamilyError
from worker.correction.noise.families import (
    AXES,
    CURRENT,
    FAMILIES,
    SWAP_PAIRS,
    leave_out,
    parse_weights,
    sample_spec,
    simulate_spec,
)
from worker.correction.noise.jitter import MSR_JITTER, measure_jitter, spectral_jitter
from worker.correction.noise.silhouette import silhouette_occlusion
from worker.correction.simulator import Camera, occlusion, place, simulate

CAMERA = Camera(2.4, 0.8, -55.0)


@pytest.fixture(scope="module")
def walk() -> tuple[np.ndarray, float]:
    return clean_sample("walk", 0)


def test_every_family_is_documented_and_on_one_axis() -> None:
    assert set(CURRENT) == set(AXES) and len(AXES) == 8
    for family in FAMILIES.values():
        assert family.description and family.motivated_by
        assert family.name in AXES[family.axis]
    assert all(len(names) >= 2 for names in AXES.values())


def test_the_current_family_is_the_base_simulator_bit_for_bit(
    walk: tuple[np.ndarray, float],
) -> None:
    clean, fps = walk
    base = simulate(clean, fps=fps, camera=CAMERA, seed=3)
    same = simulate_spec(clean, fps=fps, camera=CAMERA, spec=CURRENT, seed=3)
    np.testing.assert_array_equal(base.kinect, same.kinect)
    np.testing.assert_array_equal(base.tracking, same.tracking)
    assert same.noise == CURRENT and same.swapped is not None and not same.swapped.any()


def test_weights_presets_names_and_leave_out() -> None:
    current = parse_weights([])
    assert {n for n, w in current.items() if w > 0} == set(CURRENT.values())
    weights = parse_weights(["all", "silhouette=0", "freeze=2.5"])
    assert weights["silhouette"] == 0.0 and weights["freeze"] == 2.5 and weights["snap"] == 1.0
    assert leave_out("silhouette")["silhouette"] == 0.0
    rng = np.random.default_rng(0)
    specs = [sample_spec(rng, weights) for _ in range(200)]
    assert all(s["occlusion"] == "capsules" for s in specs)
    assert {s["inferred"] for s in specs} == {"drift", "freeze", "snap"}
    assert sample_spec(rng, weights, force="silhouette")["occlusion"] == "silhouette"
    for bad in (["nope=1"], ["freeze=-1"], ["freeze=x"], ["capsules=0"]):
        with pytest.raises(NoiseFamilyError):
            parse_weights(bad)


def test_silhouette_hides_joints_behind_the_body_but_differs_from_capsules(
    walk: tuple[np.ndarray, float],
) -> None:
    clean, fps = walk
    points = place(clean, Camera(2.5, 0.8, 90.0), fps)  # side view: the far side is hidden
    hidden, surface = silhouette_occlusion(points)
    rays, _ = occlusion(points)
    assert 0.05 < hidden.mean() < 0.6
    assert (hidden != rays).any()
    # The occluding surface is nearer to the sensor than the hidden joint.
    near = np.linalg.norm(surface, axis=-1) < np.linalg.norm(points, axis=-1) - 1e-6
    assert near[hidden].all()
    front, _ = silhouette_occlusion(place(clean, Camera(2.5, 0.8, 0.0), fps))
    assert front.mean() < hidden.mean()


def test_inferred_modes_freeze_snap_and_drift(walk: tuple[np.ndarray, float]) -> None:
    clean, fps = walk
    runs = {
        mode: simulate_spec(clean, fps=fps, camera=CAMERA, spec={"inferred": mode}, seed=3)
        for mode in AXES["inferred"]
    }
    hidden = runs["drift"].occluded & (runs["drift"].tracking == 1)
    assert hidden.sum() > 20
    snap = runs["snap"]
    parent = np.array([max(p, 0) for p in skeleton.PARENTS])
    to_parent = np.linalg.norm(snap.kinect - snap.truth[:, parent], axis=-1)
    # A snapped joint sits on its parent's place (within the 25 % random offset, a few cm).
    assert np.median(to_parent[hidden]) < 0.05 < np.median(to_parent[~hidden & (parent > 0)])
    freeze = runs["freeze"]
    root = freeze.kinect[:, skeleton.ROOT]
    rel = freeze.kinect - root[:, None]
    both = hidden[1:] & hidden[:-1]
    # A frozen joint keeps its place relative to the body while hidden (jitter of the root only).
    assert np.median(np.linalg.norm(rel[1:] - rel[:-1], axis=-1)[both]) < 0.01


def test_dropout_families(walk: tuple[np.ndarray, float]) -> None:
    clean, fps = walk
    long = np.concatenate([clean, clean[::-1]] * 4)
    limb = simulate_spec(long, fps=fps, camera=CAMERA, spec={"dropout": "limb-dropout"}, seed=1)
    lost = limb.tracking == 0
    frame_lost = lost.all(axis=1)
    elbow, hand = skeleton.INDEX["ElbowLeft"], skeleton.INDEX["HandLeft"]
    partial = lost[:, elbow] & ~frame_lost
    assert partial.any() and lost[partial, hand].all()
    bursty = simulate_spec(long, fps=fps, camera=CAMERA, spec={"dropout": "bursty-dropout"}, seed=5)
    single = simulate_spec(long, fps=fps, camera=CAMERA, spec={}, seed=5)
    joint_lost = (bursty.tracking == 0) & ~(bursty.tracking == 0).all(axis=1)[:, None]
    single_lost = (single.tracking == 0) & ~(single.tracking == 0).all(axis=1)[:, None]
    assert joint_lost.mean() > 2 * single_lost.mean()


def test_leg_swaps_happen_on_turned_bodies_only(walk: tuple[np.ndarray, float]) -> None:
    clean, fps = walk
    side = simulate_spec(clean, fps=fps, camera=Camera(2.5, 0.8, 80.0),
                         spec={"legs": "leg-swap"}, seed=2)  # fmt: skip
    assert side.swapped is not None and side.swapped.mean() > 0.1
    left, right = SWAP_PAIRS[0]
    t = np.flatnonzero(side.swapped)
    ok = (side.tracking[t, left] > 0) & (side.tracking[t, right] > 0)
    raw_left = side.kinect[t[ok], left]
    assert (
        np.linalg.norm(raw_left - side.truth[t[ok], right], axis=-1).mean()
        < np.linalg.norm(raw_left - side.truth[t[ok], left], axis=-1).mean()
    )
    front = simulate_spec(clean, fps=fps, camera=Camera(2.5, 0.8, 0.0),
                          spec={"legs": "leg-swap"}, seed=2)  # fmt: skip
    assert front.swapped is not None and front.swapped.mean() < side.swapped.mean()


def test_timing_and_camera_families(walk: tuple[np.ndarray, float]) -> None:
    clean, fps = walk
    slow = simulate_spec(clean, fps=fps, camera=CAMERA, spec={"timing": "15fps"}, seed=0)
    assert slow.fps == pytest.approx(fps / 2) and slow.n_frames == (clean.shape[0] + 1) // 2
    rows = simulate_spec(clean, fps=fps, camera=CAMERA, spec={"timing": "irregular-rows"}, seed=0)
    steps = np.round(np.diff(rows.timestamps) * fps).astype(int)
    assert set(steps) <= {1, 2, 3, 4} and len(set(steps)) > 1
    assert rows.kinect.shape == rows.truth.shape == (rows.n_frames, 20, 3)
    tilted = simulate_spec(clean, fps=fps, camera=CAMERA, spec={"camera": "tilted-camera"}, seed=0)
    level = simulate_spec(clean, fps=fps, camera=CAMERA, spec={}, seed=0)
    # A tilted camera makes the upright body lean in camera space.
    up = tilted.truth[:, skeleton.INDEX["Head"]] - tilted.truth[:, skeleton.ROOT]
    up0 = level.truth[:, skeleton.INDEX["Head"]] - level.truth[:, skeleton.ROOT]
    lean = np.abs(np.arctan2(up[:, 2], up[:, 1])).mean()
    lean0 = np.abs(np.arctan2(up0[:, 2], up0[:, 1])).mean()
    assert lean != pytest.approx(lean0, abs=1e-3)
    missing = tilted.tracking == 0
    np.testing.assert_array_equal(tilted.kinect[missing], 0.0)


def test_measured_jitter_spectrum_is_reproduced() -> None:
    noise = spectral_jitter(np.random.default_rng(0), 2000, 20, MSR_JITTER)
    measured = measure_jitter([noise[i : i + 200] for i in range(0, 2000, 200)])
    np.testing.assert_allclose(measured.std_cm, MSR_JITTER.std_cm, rtol=0.1)
    # Most power is in the upper half of the band, as measured on MSR.
    assert sum(measured.bands[4:]) > 0.6 and sum(MSR_JITTER.bands[4:]) > 0.6
