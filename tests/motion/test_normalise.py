"""Normalisation: units, up axis, retargeting, facing and translation, both modes, mapping back."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from motion import skeleton
from motion.errors import NormalisationError
from motion.mapping import CommonMotion, MappingReport
from motion.normalise import facing_yaw, normalise, retarget
from motion.units import CM_PER_UNIT, UpAxis, detect_units, detect_up_axis

CANONICAL = skeleton.BONE_LENGTHS_CM[[c for _, c in skeleton.BONES]]


def _body(frames: int, *, bone_scale: float = 1.1, seed: int = 0) -> np.ndarray:
    """A person-like pose sequence in Y-up cm: rest pose with wobbling limbs, own bone lengths."""
    rng = np.random.default_rng(seed)
    factors = bone_scale * rng.uniform(0.9, 1.1, size=skeleton.N_JOINTS)
    out = np.zeros((frames, skeleton.N_JOINTS, 3))
    t = np.arange(frames) / 30.0
    for j in skeleton.hierarchy_order():
        p = skeleton.PARENTS[j]
        if p < 0:
            continue
        wobble = Rotation.from_rotvec(
            np.stack([0.3 * np.sin(2 * t + j), 0 * t, 0.2 * np.cos(3 * t + j)], axis=1)
        )
        direction = wobble.apply(skeleton.REST_DIRECTIONS[j])
        out[:, j] = out[:, p] + direction * skeleton.BONE_LENGTHS_CM[j] * factors[j]
    return out


def _place(body: np.ndarray, yaw: np.ndarray, shift: np.ndarray) -> np.ndarray:
    rot = Rotation.from_euler("Y", yaw[:, None])
    placed = np.stack([rot[f].apply(body[f]) for f in range(body.shape[0])])
    return placed + shift[:, None, :]


def _common(positions: np.ndarray, units: str | None = None) -> CommonMotion:
    tracking = np.full(positions.shape[:2], 2, dtype=np.int8)
    return CommonMotion(
        positions=positions,
        fps=30.0,
        tracking=tracking,
        units=units,
        report=MappingReport(table="test"),
    )


def test_retarget_gives_canonical_lengths_and_keeps_directions() -> None:
    body = _body(20)
    out = retarget(body)
    np.testing.assert_allclose(skeleton.bone_lengths(out), np.broadcast_to(CANONICAL, (20, 19)))
    for p, c in skeleton.BONES:
        a = body[:, c] - body[:, p]
        b = out[:, c] - out[:, p]
        cos = np.sum(a * b, axis=1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
        np.testing.assert_allclose(cos, 1.0, atol=1e-12)


def test_a_zero_length_bone_continues_its_parent_bone() -> None:
    body = _body(5)
    hand, wrist, elbow = (skeleton.INDEX[n] for n in ("HandLeft", "WristLeft", "ElbowLeft"))
    body[:, hand] = body[:, wrist]
    out = retarget(body)
    forearm = out[:, wrist] - out[:, elbow]
    hand_bone = out[:, hand] - out[:, wrist]
    np.testing.assert_allclose(np.cross(forearm, hand_bone), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(hand_bone, axis=1), skeleton.BONE_LENGTHS_CM[hand])


@pytest.mark.parametrize("mode", ["frame", "clip"])
def test_facing_and_translation_are_removed(mode: str) -> None:
    frames = 40
    yaw = np.linspace(0.3, 2.5, frames)
    shift = np.stack(
        [np.linspace(0, 200, frames), np.full(frames, 95.0), np.linspace(50, -80, frames)], axis=1
    )
    norm = normalise(_common(_place(_body(frames), yaw, shift)), mode=mode)  # type: ignore[arg-type]
    np.testing.assert_allclose(norm.positions[:, skeleton.ROOT], 0.0, atol=1e-9)
    np.testing.assert_allclose(
        skeleton.bone_lengths(norm.positions), np.broadcast_to(CANONICAL, (frames, 19)), atol=1e-9
    )
    facing = facing_yaw(norm.positions)
    if mode == "frame":
        np.testing.assert_allclose(facing, 0.0, atol=1e-9)
        np.testing.assert_allclose(norm.root_trajectory, 0.0)
    else:
        assert abs(facing[0]) < 1e-9
        # The turn survives: the last frame faces as far round as the source turned.
        body_turn = facing_yaw(retarget(_place(_body(frames), yaw, shift)))
        np.testing.assert_allclose(facing[-1], body_turn[-1] - body_turn[0], atol=1e-9)
        np.testing.assert_allclose(norm.root_trajectory[0], 0.0, atol=1e-9)
        travelled = np.linalg.norm(norm.root_trajectory[-1] - norm.root_trajectory[0])
        assert travelled == pytest.approx(np.linalg.norm(shift[-1] - shift[0]), rel=0.02)
        assert norm.frame_vectors().shape == (frames, 63)


@pytest.mark.parametrize("mode", ["frame", "clip"])
def test_the_transform_maps_a_result_back_to_the_source(mode: str) -> None:
    frames = 12
    source = _place(_body(frames), np.linspace(0, 1, frames), np.full((frames, 3), 30.0))
    source_m = source / 100.0
    z_up = source_m @ UpAxis(axis=2, sign=1.0).rotation  # rows: y-up → z-up
    norm = normalise(_common(z_up, units="m"), mode=mode)  # type: ignore[arg-type]
    assert norm.transform.up.label == "+Z"
    back = norm.transform.to_source(norm.positions)
    # Retargeting changed bone lengths but the root lands exactly where it was.
    np.testing.assert_allclose(back[:, skeleton.ROOT], z_up[:, skeleton.ROOT], atol=1e-9)
    expected = normalise(_common(z_up, units="m"), mode=mode)  # type: ignore[arg-type]
    np.testing.assert_allclose(back, expected.transform.to_source(expected.positions))


@pytest.mark.parametrize("unit", sorted(CM_PER_UNIT))
def test_units_are_detected_from_body_size(unit: str) -> None:
    body = _body(10, bone_scale=1.05) / CM_PER_UNIT[unit]
    assert detect_units(body) == unit
    assert normalise(_common(body)).transform.units == unit


def test_declared_units_win_over_detection() -> None:
    body = _body(5) / 100.0
    assert normalise(_common(body, units="m")).transform.units == "m"
    assert normalise(_common(body), units="m").transform.units == "m"
    with pytest.raises(NormalisationError, match="unknown unit"):
        normalise(_common(body), units="furlong")


@pytest.mark.parametrize(("axis", "sign"), [(0, 1.0), (0, -1.0), (1, -1.0), (2, 1.0), (2, -1.0)])
def test_up_axis_is_detected(axis: int, sign: float) -> None:
    up = UpAxis(axis=axis, sign=sign)
    assert np.linalg.det(up.rotation) == pytest.approx(1.0)
    rotated = _body(8) @ up.rotation  # inverse of taking the source axis to +Y
    found = detect_up_axis(rotated)
    assert (found.axis, found.sign) == (axis, sign)
    norm = normalise(_common(rotated))
    head = norm.positions[:, skeleton.INDEX["Head"], 1]
    assert np.all(head > 50)


def test_missing_joints_and_lost_frames_are_filled_and_flagged() -> None:
    body = _body(10)
    body[3, 5] = np.nan
    body[6] = 0.0  # Kinect tracking loss: every joint at the origin
    norm = normalise(_common(body), mode="frame")
    assert np.all(np.isfinite(norm.positions))
    assert norm.filled[3, 5] and norm.filled[6].all() and not norm.filled[0].any()
    assert list(np.flatnonzero(~norm.valid)) == [3, 6]


def test_unusable_motions_are_errors() -> None:
    body = _body(4)
    body[:, 7] = np.nan
    with pytest.raises(NormalisationError, match="HandLeft"):
        normalise(_common(body))
    with pytest.raises(NormalisationError, match="no frames"):
        normalise(_common(np.zeros((0, 20, 3))))
    with pytest.raises(NormalisationError, match="mode"):
        normalise(_common(_body(3)), mode="sideways")  # type: ignore[arg-type]


@pytest.mark.parametrize("fps", [5e-324, 0.5, 2001.0])
def test_frame_rates_outside_any_capture_are_refused(fps: float) -> None:
    motion = _common(_body(4))
    motion.fps = fps
    with pytest.raises(NormalisationError, match="frame rate"):
        normalise(motion)


@pytest.mark.parametrize("value", [1e300, np.inf])
def test_coordinates_beyond_any_capture_volume_are_refused(value: float) -> None:
    body = _body(4)
    body[2, 11, 1] = value
    refused = pytest.raises(NormalisationError, match="HandRight in frame 3 lies beyond")
    with np.errstate(all="raise"), refused:  # refused before any arithmetic overflows
        normalise(_common(body))


def test_width_weighted_facing_counts_the_wider_line_more() -> None:
    pose = np.zeros((1, skeleton.N_JOINTS, 3))
    i = skeleton.INDEX
    # Hips 10 cm wide along +X (facing +Z); shoulders 40 cm wide, turned 90° (facing -X).
    pose[0, i["HipLeft"]], pose[0, i["HipRight"]] = [5.0, 0.0, 0.0], [-5.0, 0.0, 0.0]
    pose[0, i["ShoulderLeft"]], pose[0, i["ShoulderRight"]] = [0.0, 0.0, 20.0], [0.0, 0.0, -20.0]
    assert facing_yaw(pose)[0] == pytest.approx(-np.pi / 4)
    assert facing_yaw(pose, width_weighted=True)[0] == pytest.approx(np.arctan2(-40.0, 10.0))
