"""The Kinect capture simulator."""

from __future__ import annotations

import numpy as np

from motion import skeleton
from tests.support.correction import clean_sample
from worker.correction.frames import to_body
from worker.correction.simulator import (
    Camera,
    SimulatorConfig,
    definition_offsets,
    occlusion,
    place,
    simulate,
)


def test_simulation_is_reproducible_and_has_kinect_shapes() -> None:
    clean, fps = clean_sample("wave", 0)
    a = simulate(clean, fps=fps, camera=Camera(), seed=3)
    b = simulate(clean, fps=fps, camera=Camera(), seed=3)
    c = simulate(clean, fps=fps, camera=Camera(), seed=4)
    np.testing.assert_array_equal(a.kinect, b.kinect)
    assert not np.array_equal(a.kinect, c.kinect)
    assert a.kinect.shape == a.truth.shape == (clean.shape[0], 20, 3)
    assert set(np.unique(a.tracking)) <= {0, 1, 2}
    np.testing.assert_array_equal(a.kinect[a.tracking == 0], 0.0)


def test_placement_faces_the_sensor_at_the_given_distance() -> None:
    clean, fps = clean_sample("squat", 1)
    placed = place(clean, Camera(distance_m=3.0, height_m=1.0, azimuth_deg=0.0), fps)
    root = placed[0, skeleton.ROOT]
    assert abs(root[2] - 3.0) < 1e-6 and abs(root[0]) < 1e-6
    i = skeleton.INDEX
    # Facing the sensor, the performer's left is the sensor's right (-x).
    assert placed[0, i["ShoulderLeft"], 0] < placed[0, i["ShoulderRight"], 0]


def test_a_hand_behind_the_back_is_occluded_and_one_in_front_is_not() -> None:
    pose = skeleton.rest_pose() / 100.0
    pose = pose * [-1, 1, -1] + [0, 0, 2.5]  # facing the sensor, 2.5 m away
    behind = pose.copy()
    behind[skeleton.INDEX["HandRight"]] = pose[skeleton.INDEX["Spine"]] + [0, 0, 0.25]
    front = pose.copy()
    front[skeleton.INDEX["HandRight"]] = pose[skeleton.INDEX["Spine"]] - [0, 0, 0.3]
    hidden, surface = occlusion(np.stack([behind, front]))
    hand = skeleton.INDEX["HandRight"]
    assert hidden[0, hand] and not hidden[1, hand]
    assert surface[0, hand, 2] < behind[hand, 2]  # pulled onto the torso's front surface
    assert not hidden[1, skeleton.INDEX["Head"]]


def test_occluded_joints_are_inferred_and_drift_and_dropouts_happen() -> None:
    clean, fps = clean_sample("clap", 2)
    cfg = SimulatorConfig(zero_frame_rate=0.1, dropout_rate=0.02)
    sim = simulate(clean, fps=fps, camera=Camera(2.5, 0.8, 60.0), config=cfg, seed=0)
    assert sim.occluded.any()
    assert np.all(sim.tracking[sim.occluded] <= 1)
    lost = np.all(sim.tracking == 0, axis=1)
    assert lost.any()
    err = np.linalg.norm(sim.kinect - sim.truth, axis=-1)
    visible = (sim.tracking == 2) & ~sim.occluded
    assert np.median(err[visible]) < 0.03
    drifted = sim.occluded & (sim.tracking > 0)
    assert np.mean(err[drifted]) > 2 * np.mean(err[visible])


def test_kinect_joint_definitions_are_offset_in_the_body_frame() -> None:
    clean, fps = clean_sample("wave", 0)
    camera = Camera(2.5, 0.8, 0.0)
    quiet = {"jitter_common_cm": 0.0, "jitter_joint_cm": 0.0, "spurious_inferred": (0.0,) * 20}
    quiet |= {"dropout_rate": 0.0, "zero_frame_rate": 0.0, "bone_fluctuation": 0.0}
    runs = [
        simulate(
            clean,
            fps=fps,
            camera=camera,
            seed=3,
            config=SimulatorConfig(**quiet, definition_offsets=k),
        )
        for k in (0.0, 1.0)
    ]
    assert np.array_equal(runs[0].truth, runs[1].truth)
    hip_joints = [skeleton.INDEX[n] for n in ("HipCenter", "HipLeft", "HipRight")]
    seen = ~runs[0].occluded[:, hip_joints].any(axis=1)
    assert seen.mean() > 0.5
    plain, _, _ = to_body(runs[0].kinect[seen] * 100)
    offset, _, _ = to_body(runs[1].kinect[seen] * 100)
    i = skeleton.INDEX
    hips = lambda b: 0.5 * (b[:, i["HipLeft"]] + b[:, i["HipRight"]])  # noqa: E731
    behind = (offset[:, i["HipCenter"]] - hips(offset))[:, 2] - (
        plain[:, i["HipCenter"]] - hips(plain)
    )[:, 2]
    np.testing.assert_allclose(np.median(behind), definition_offsets()[i["HipCenter"], 2], atol=0.5)
    width = lambda b: np.linalg.norm(b[:, i["HipLeft"]] - b[:, i["HipRight"]], axis=-1)  # noqa: E731
    np.testing.assert_allclose(np.median(width(offset) - width(plain)), 15.6, atol=0.5)
