"""Levelling a tilted camera (issue 13, step 2) on generated sample motions tilted on purpose."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from motion.levelling import MIN_FRAMES, estimate_levelling, rotation_to_y
from motion.mapping import CommonMotion, map_to_common
from motion.normalise import normalise
from motion.pipeline import to_points
from motion.sample_data import generate_clip


def _sample(label: str, seed: int) -> CommonMotion:
    return map_to_common(to_points(generate_clip(label, np.random.default_rng(seed))))


def _tilted(common: CommonMotion, degrees: float, axis: str) -> tuple[CommonMotion, np.ndarray]:
    rotation = Rotation.from_euler(axis, degrees, degrees=True).as_matrix()
    return replace(common, positions=common.positions @ rotation.T), rotation


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    cos = float(a @ b / np.linalg.norm(a) / np.linalg.norm(b))
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


@pytest.mark.parametrize("label", ["walk", "run", "jump"])
@pytest.mark.parametrize(("degrees", "axis"), [(5.0, "x"), (12.0, "z"), (20.0, "x"), (15.0, "z")])
def test_a_known_tilt_is_recovered_within_two_degrees(
    label: str, degrees: float, axis: str
) -> None:
    tilted, rotation = _tilted(_sample(label, 0), degrees, axis)
    found = normalise(tilted, level=True).transform.levelling
    assert found.applied and found.source in ("feet", "trunk")
    assert _angle_deg(found.up, rotation @ np.array([0.0, 1.0, 0.0])) < 2.0
    assert found.tilt_deg == pytest.approx(degrees, abs=2.0)


def test_a_walk_is_levelled_by_its_feet() -> None:
    tilted, _ = _tilted(_sample("walk", 1), 14.0, "x")
    found = normalise(tilted, level=True).transform.levelling
    assert found.source == "feet" and found.confidence > 0.7
    assert found.cues["feet"]["samples"] > MIN_FRAMES


@pytest.mark.parametrize("label", ["wave", "clap", "squat"])
def test_the_estimate_turns_with_the_camera(label: str) -> None:
    """Standing motions rest on the body axis; whatever its posture error, a tilt adds nothing."""
    common = _sample(label, 2)
    level = normalise(common, level=True).transform.levelling
    tilted, rotation = _tilted(common, 10.0, "x")
    found = normalise(tilted, level=True).transform.levelling
    assert _angle_deg(found.up, rotation @ level.up) < 0.5


@pytest.mark.parametrize("mode", ["frame", "clip"])
def test_to_source_inverts_a_levelled_normalisation_exactly(mode: str) -> None:
    tilted, _ = _tilted(_sample("walk", 0), 12.0, "z")
    source = replace(tilted, positions=tilted.positions / 100.0, units="m")
    norm = normalise(source, mode=mode, level=True)  # type: ignore[arg-type]
    assert norm.transform.levelling.applied
    back = norm.transform.to_source(norm.positions)
    root = norm.transform.to_source(np.zeros((norm.n_frames, 1, 3)))
    np.testing.assert_allclose(root[:, 0], source.positions[:, 0], atol=1e-9)
    # Retargeting changes bone lengths, not directions: every bone points as in the source.
    for joint, parent in ((3, 2), (15, 14), (7, 6)):
        a = back[:, joint] - back[:, parent]
        b = source.positions[:, joint] - source.positions[:, parent]
        cos = np.sum(a * b, axis=1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
        np.testing.assert_allclose(cos, 1.0, atol=1e-9)


def test_levelling_leaves_the_vertical_turn_alone() -> None:
    rotation = rotation_to_y(np.array([0.2, 0.95, -0.1]))
    np.testing.assert_allclose(rotation @ rotation.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(
        rotation @ (np.array([0.2, 0.95, -0.1]) / np.linalg.norm([0.2, 0.95, -0.1])),
        [0, 1, 0],
        atol=1e-12,
    )
    # The rotation axis is horizontal: a horizontal vector orthogonal to the tilt stays put.
    axis = np.cross([0.2, 0.95, -0.1], [0.0, 1.0, 0.0])
    np.testing.assert_allclose(rotation @ axis, axis, atol=1e-12)


def test_non_kinect_input_is_not_levelled_by_default() -> None:
    tilted, _ = _tilted(_sample("walk", 0), 12.0, "x")
    norm = normalise(tilted)
    assert not norm.transform.levelling.applied
    assert norm.transform.levelling.note == "not estimated: not Kinect input (kept level)"
    np.testing.assert_array_equal(norm.positions, normalise(tilted, level=False).positions)
    reported = normalise(tilted, report_tilt=True).transform.levelling  # what mocap info shows
    assert not reported.applied and reported.tilt_deg == pytest.approx(12.0, abs=2.0)
    assert "not Kinect input" in reported.note
    np.testing.assert_array_equal(norm.positions, normalise(tilted, report_tilt=True).positions)


def test_a_kinect_source_follows_the_switch() -> None:
    tilted, _ = _tilted(_sample("walk", 0), 12.0, "x")
    kinect = replace(tilted, report=replace(tilted.report, table="kinect_v1"))
    assert normalise(kinect, level=True).transform.levelling.applied
    assert not normalise(kinect, level=False).transform.levelling.applied
    assert "switched off" in normalise(kinect, level=False).transform.levelling.note


def test_a_seated_subject_falls_back_and_says_so() -> None:
    common = _sample("walk", 0)
    seated = common.positions.copy()
    # Thighs forward and shanks down: knees at hip height, no leg straight, feet together.
    for hip, knee, ankle, foot in ((12, 13, 14, 15), (16, 17, 18, 19)):
        seated[:, knee] = seated[:, hip] + np.array([0.0, 0.0, 45.0])
        seated[:, ankle] = seated[:, knee] + np.array([0.0, -45.0, 0.0])
        seated[:, foot] = seated[:, ankle] + np.array([0.0, -5.0, 10.0])
    seated[:, :, 0] -= seated[:, :1, 0]  # sitting still
    seated[:, :, 2] -= seated[:, :1, 2]
    found = normalise(replace(common, positions=seated), level=True)
    assert not found.transform.levelling.applied
    assert found.transform.levelling.note.startswith("no usable floor")
    plain = normalise(replace(common, positions=seated), level=False)
    np.testing.assert_array_equal(found.positions, plain.positions)


def test_too_few_frames_fall_back() -> None:
    common = _sample("walk", 0)
    short = replace(common, positions=common.positions[: MIN_FRAMES - 1])
    short = replace(short, tracking=common.tracking[: MIN_FRAMES - 1])
    found = normalise(short, level=True).transform.levelling
    assert not found.applied and found.source == "none"
    assert "fewer than" in found.note


def test_the_sensor_floor_plane_wins() -> None:
    tilted, rotation = _tilted(_sample("wave", 0), 9.0, "x")
    normal = rotation @ np.array([0.0, 1.0, 0.0])
    with_floor = replace(tilted, floor=np.array([*normal, 1.2]))
    found = normalise(with_floor).transform.levelling  # a floor plane marks a depth sensor
    assert found.applied and found.source == "floor-plane" and found.confidence == 1.0
    assert found.tilt_deg == pytest.approx(9.0, abs=1e-6)


def test_estimation_never_raises_on_degenerate_input() -> None:
    still = np.zeros((30, 20, 3))
    assert estimate_levelling(still).source == "none"
    assert estimate_levelling(np.full((30, 20, 3), np.nan)).source == "none"
    assert estimate_levelling(np.zeros((0, 20, 3))).source == "none"
