"""Generated Kinect/mocap pairs for the posture-correction tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from motion import skeleton
from motion.clip import PointMotion
from motion.formats.kinect_jsonl import write_kinect_jsonl
from motion.mapping import map_to_common
from motion.normalise import normalise
from motion.pipeline import to_points
from motion.sample_data import generate_clip
from worker.correction.simulator import Camera, SimulatedRecording, simulate


def clean_sample(label: str, seed: int) -> tuple[np.ndarray, float]:
    """A generated clip's common-skeleton positions (Y-up cm, floor at 0) and its fps."""
    clip = generate_clip(label, np.random.default_rng(seed))
    norm = normalise(map_to_common(to_points(clip)), mode="clip")
    world = norm.world_positions.copy()
    world[..., 1] += norm.transform.origin[0, 1]
    world[..., 1] -= world[..., 1].min()
    return world, float(clip.fps)


def sample_pairs(
    labels: tuple[str, ...], cameras: tuple[Camera, ...], seed: int
) -> list[SimulatedRecording]:
    out = []
    for i, label in enumerate(labels):
        clean, fps = clean_sample(label, seed + i)
        for k, camera in enumerate(cameras):
            out.append(simulate(clean, fps=fps, camera=camera, seed=seed + 10 * i + k, name=label))
    return out


TRAIN_LABELS = ("wave", "punch", "clap", "squat", "walk", "kick")


TRAIN_CAMERAS = (Camera(2.5, 0.8, 0.0), Camera(2.5, 0.8, 40.0))


def write_recording(path: Path, positions: np.ndarray, tracking: np.ndarray | None = None) -> None:
    write_kinect_jsonl(
        PointMotion(
            names=list(skeleton.JOINTS),
            positions=positions,
            fps=30.0,
            tracking=tracking,
            skeleton="kinect_v1",
            units="m",
        ),
        path,
    )


def write_pairs(folder: Path, pairs: list[SimulatedRecording]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for i, pair in enumerate(pairs):
        write_recording(folder / f"p{i}.kinect.jsonl", pair.kinect, pair.tracking)
        write_recording(folder / f"p{i}.truth.jsonl", pair.truth)
    return folder
