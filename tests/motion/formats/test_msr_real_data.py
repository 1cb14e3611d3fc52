"""The MSR Action3D reader on all 567 real files (data tier: fails when the data is missing)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from motion.clip import PointMotion
from motion.formats.msr_action3d import MSR_JOINTS, parse_msr_name, read_msr_action3d

INDEX = {name: row for row, name in enumerate(MSR_JOINTS)}

pytestmark = pytest.mark.data

DATA = Path(__file__).resolve().parents[3] / ".." / "shared" / "data"
MSR_DIR = DATA / "msr-action3d" / "skeleton_real3d"

# From the dataset README.
N_FILES = 567
N_FRAMES = 23_478
FILES_PER_ACTION = [27, 27, 27, 26, 26, 26, 28, 30, 30, 30, 30, 30, 30, 30, 20, 30, 30, 30, 30, 30]
FILES_WITH_ZERO_FRAMES = 20


@pytest.fixture(scope="module")
def motions() -> dict[str, PointMotion]:
    assert MSR_DIR.is_dir(), f"MSR Action3D data missing: {MSR_DIR}"
    files = sorted(MSR_DIR.glob("*_skeleton3D.txt"))
    return {f.name: read_msr_action3d(f) for f in files}


def test_all_files_read_with_20_joints(motions: dict[str, PointMotion]) -> None:
    assert len(motions) == N_FILES
    for name, motion in motions.items():
        assert motion.positions.shape[1:] == (20, 3), name
        assert motion.n_frames > 0, name
        assert motion.fps == 15.0
        assert np.isfinite(motion.positions).all(), name
    assert sum(m.n_frames for m in motions.values()) == N_FRAMES


def test_labels_match_the_readme(motions: dict[str, PointMotion]) -> None:
    labels = [parse_msr_name(name) for name in motions]
    assert all(label is not None for label in labels)
    actions = Counter(label["action"] for label in labels if label is not None)
    assert [actions[a] for a in range(1, 21)] == FILES_PER_ACTION
    for name, motion in motions.items():
        assert {k: motion.meta[k] for k in ("action", "subject", "repetition")} == parse_msr_name(
            name
        )


def test_tracking_loss_frames(motions: dict[str, PointMotion]) -> None:
    lost = {
        name
        for name, m in motions.items()
        if m.tracking is not None and (m.tracking == 0).all(axis=1).any()
    }
    assert len(lost) == FILES_WITH_ZERO_FRAMES
    assert "a07_s04_e01_skeleton3D.txt" in lost


def test_joint_order_is_anatomical(motions: dict[str, PointMotion]) -> None:
    """After reordering, head > shoulder centre > hip centre > feet in height (y is up)."""
    for name, motion in motions.items():
        assert motion.tracking is not None
        live = motion.positions[(motion.tracking > 0).all(axis=1)]
        if len(live) == 0:
            continue
        y = np.median(live[:, :, 1], axis=0)
        feet = max(y[INDEX["L-foot"]], y[INDEX["R-foot"]])
        assert y[INDEX["head"]] > y[INDEX["neck"]] > y[INDEX["hip centre"]] > feet, name
