"""Every real clip reads, maps 20/20 joints and normalises to canonical bones facing +Z."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motion import skeleton
from motion.errors import NormalisationError
from motion.normalise import facing_yaw, normalise
from motion.pipeline import read_common

pytestmark = pytest.mark.data

CANONICAL = skeleton.BONE_LENGTHS_CM[[c for _, c in skeleton.BONES]]


def _check(path: Path, expected_table: set[str]) -> None:
    common = read_common(path)
    assert common.report.complete and common.report.table in expected_table, path
    for mode in ("frame", "clip"):
        norm = normalise(common, mode=mode)  # type: ignore[arg-type]
        assert np.all(np.isfinite(norm.positions)), path
        lengths = skeleton.bone_lengths(norm.positions)
        np.testing.assert_allclose(
            lengths, np.broadcast_to(CANONICAL, lengths.shape), atol=1e-6, err_msg=str(path)
        )
        np.testing.assert_allclose(norm.positions[:, skeleton.ROOT], 0.0, atol=1e-9)
        facing = facing_yaw(norm.positions)
        if mode == "frame":
            np.testing.assert_allclose(facing, 0.0, atol=1e-6, err_msg=str(path))
        else:
            assert abs(facing[0]) < 1e-6, path
        # Upright: the head is above the root in most frames (bending and Kinect noise aside).
        head_up = norm.positions[norm.valid, skeleton.INDEX["Head"], 1] > 0
        assert head_up.mean() > 0.5, path


def test_every_bandai_namco_clip_maps_and_normalises(shared_data: Path) -> None:
    files = sorted((shared_data / "bandai-namco").rglob("*.bvh"))
    assert len(files) == 398
    for path in files:
        _check(path, {"bandai_namco"})


def test_every_cmu_clip_maps_and_normalises_in_cmu_units(shared_data: Path) -> None:
    files = sorted((shared_data / "cmu-sample").rglob("*.bvh"))
    assert len(files) == 2
    for path in files:
        _check(path, {"cmu"})
        assert normalise(read_common(path)).transform.units == "cmu"


def test_every_msr_action3d_recording_maps_and_normalises(shared_data: Path) -> None:
    files = sorted((shared_data / "msr-action3d" / "skeleton_real3d").glob("*.txt"))
    assert len(files) == 567
    # One recording lost tracking in all of its 38 frames: nothing to normalise, a clear error.
    empty = [p for p in files if p.name == "a13_s09_e02_skeleton3D.txt"]
    assert len(empty) == 1
    with pytest.raises(NormalisationError, match="tracking lost throughout"):
        normalise(read_common(empty[0]))
    for path in files:
        if path in empty:
            continue
        _check(path, {"kinect_v1", "msr_action3d"})
        assert normalise(read_common(path)).transform.units == "m"
