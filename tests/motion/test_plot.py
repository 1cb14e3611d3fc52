"""Filmstrip PNGs of the 20-joint skeleton."""

from __future__ import annotations

from pathlib import Path

import matplotlib
import numpy as np
import pytest

from motion.clip import BvhClip
from motion.kinematics import forward_kinematics
from motion.plot import plot_filmstrip
from motion.sample_data import generate_clip
from motion.skeleton import JOINTS

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

# The generated hierarchy's joints that stand for the common skeleton's, in JOINTS order.
SOURCE_OF = {
    "HipCenter": "pelvis", "Spine": "spine_01", "ShoulderCenter": "neck_01", "Head": "head",
    "ShoulderLeft": "upperarm_l", "ElbowLeft": "lowerarm_l", "WristLeft": "hand_l",
    "HandLeft": "hand_l/End",
    "ShoulderRight": "upperarm_r", "ElbowRight": "lowerarm_r", "WristRight": "hand_r",
    "HandRight": "hand_r/End",
    "HipLeft": "thigh_l", "KneeLeft": "calf_l", "AnkleLeft": "foot_l", "FootLeft": "ball_l",
    "HipRight": "thigh_r", "KneeRight": "calf_r", "AnkleRight": "foot_r", "FootRight": "ball_r",
}  # fmt: skip


def common_positions(clip: BvhClip) -> np.ndarray:
    """The 20 common joints (F, 20, 3) picked from the clip's forward kinematics."""
    motion = forward_kinematics(clip)
    return motion.positions[:, [motion.names.index(SOURCE_OF[j]) for j in JOINTS]]


@pytest.fixture(scope="module")
def walk() -> tuple[np.ndarray, float]:
    clip = generate_clip("walk", np.random.default_rng(0))
    return common_positions(clip), clip.fps


def assert_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > 10_000


def test_writes_a_png(tmp_path: Path, walk: tuple[np.ndarray, float]) -> None:
    positions, fps = walk
    backend = matplotlib.get_backend()
    out = plot_filmstrip(positions, tmp_path / "walk.png", fps=fps, title="walk")
    assert out == tmp_path / "walk.png"
    assert_png(out)
    assert matplotlib.get_backend() == backend


def test_panel_count_and_single_frame(tmp_path: Path, walk: tuple[np.ndarray, float]) -> None:
    positions, fps = walk
    few = plot_filmstrip(positions, tmp_path / "few.png", fps=fps, n_panels=3)
    many = plot_filmstrip(positions, tmp_path / "many.png", fps=fps, n_panels=12)
    assert few.stat().st_size < many.stat().st_size
    assert_png(plot_filmstrip(positions[:1], tmp_path / "one.png", fps=fps, n_panels=8))


def test_skips_non_finite_frames(tmp_path: Path, walk: tuple[np.ndarray, float]) -> None:
    positions, fps = walk
    holes = positions.copy()
    holes[::3, 5] = np.nan
    holes[1::3, 0, 1] = np.inf
    assert_png(plot_filmstrip(holes, tmp_path / "holes.png", fps=fps))


def test_huge_inputs_are_bounded(tmp_path: Path, walk: tuple[np.ndarray, float]) -> None:
    positions, fps = walk
    long = np.tile(positions, (200, 1, 1))  # ~25k frames
    assert_png(plot_filmstrip(long, tmp_path / "long.png", fps=fps, n_panels=32))


@pytest.mark.parametrize(
    "shape", [(10, 19, 3), (10, 20, 2), (20, 3), (0, 20, 3), (10, 20, 3, 1), (60,)]
)
def test_wrong_shapes_raise(tmp_path: Path, shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match="shape"):
        plot_filmstrip(np.zeros(shape), tmp_path / "x.png", fps=30.0)
    assert not (tmp_path / "x.png").exists()


def test_no_finite_frame_raises(tmp_path: Path, walk: tuple[np.ndarray, float]) -> None:
    positions, fps = walk
    broken = positions.copy()
    broken[:, 3] = np.nan
    with pytest.raises(ValueError, match="finite"):
        plot_filmstrip(broken, tmp_path / "x.png", fps=fps)


@pytest.mark.parametrize(("fps", "n_panels"), [(0.0, 8), (float("nan"), 8), (30.0, 0), (30.0, 33)])
def test_bad_settings_raise(
    tmp_path: Path, walk: tuple[np.ndarray, float], fps: float, n_panels: int
) -> None:
    with pytest.raises(ValueError):
        plot_filmstrip(walk[0], tmp_path / "x.png", fps=fps, n_panels=n_panels)
