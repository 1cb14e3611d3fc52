"""Reader and forward kinematics on the real clips in ../shared/data (the ``data`` tier).

The tier fails, never skips, when the data is missing.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pybvh
import pytest

from motion.formats.bvh import read_bvh
from motion.kinematics import END_SITE_SUFFIX, forward_kinematics
from tests.support.kinematics import reference_fk

pytestmark = pytest.mark.data

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
CMU = DATA / "cmu-sample" / "bvh"
BANDAI = DATA / "bandai-namco"
CMU_CLIPS = {"02_01.bvh": 343, "05_06.bvh": 885}  # frames, as pybvh reads them too
N_BANDAI = 398


def bandai_labels() -> dict[str, dict[str, str]]:
    with (BANDAI / "labels.csv").open(newline="", encoding="utf-8") as handle:
        return {row["file"]: row for row in csv.DictReader(handle)}


def test_the_data_folder_is_present() -> None:
    assert DATA.is_dir(), f"missing {DATA.resolve()}: the data tier needs ../shared/data"
    assert CMU.is_dir()
    assert (BANDAI / "labels.csv").is_file()


@pytest.mark.parametrize("name", sorted(CMU_CLIPS))
def test_fk_agrees_with_pybvh_on_cmu_clips(name: str) -> None:
    path = CMU / name
    assert path.is_file(), f"missing {path}"
    reference = pybvh.read_bvh_file(path, warn_on_world_up_disagreement=False)
    expected = pybvh.frames_to_node_positions(reference, centered="world")
    # pybvh names End Sites "EndSite<joint>"; ours are "<joint>/End".
    expected_names = [
        f"{n.name.removeprefix('EndSite')}{END_SITE_SUFFIX}" if n.name.startswith("EndSite")
        else n.name
        for n in reference.nodes
    ]  # fmt: skip
    motion = forward_kinematics(read_bvh(path))
    assert sorted(motion.names) == sorted(expected_names)
    assert motion.n_frames == CMU_CLIPS[name] == expected.shape[0]
    ours = motion.positions[:, [motion.names.index(n) for n in expected_names]]
    np.testing.assert_allclose(ours, expected, rtol=0, atol=1e-6)


def test_fk_agrees_with_the_reference_on_bandai_clips_with_six_channels_on_every_joint() -> None:
    # pybvh refuses position channels on non-root joints, so these clips are checked against the
    # frame-by-frame scipy reference of test_kinematics instead.
    paths = sorted((BANDAI / "dataset-2" / "data").glob("*_walk_normal_00[12].bvh"))
    assert len(paths) == 2
    for path in paths:
        clip = read_bvh(path)
        assert all(len(j.channels) == 6 for j in clip.joints)
        names, positions, _ = reference_fk(clip)
        motion = forward_kinematics(clip)
        assert motion.names == names
        np.testing.assert_allclose(motion.positions, positions, rtol=0, atol=1e-6)


def test_every_bvh_file_reads_with_the_right_frame_count() -> None:
    labels = bandai_labels()
    assert len(labels) == N_BANDAI
    paths = sorted(DATA.rglob("*.bvh"))
    assert len(paths) == N_BANDAI + len(CMU_CLIPS)
    expected: dict[Path, tuple[int, float]] = {
        BANDAI / file: (int(row["frames"]), float(row["fps"])) for file, row in labels.items()
    }
    expected.update({CMU / name: (frames, 120.0) for name, frames in CMU_CLIPS.items()})
    assert {p.resolve() for p in paths} == {p.resolve() for p in expected}
    problems: list[str] = []
    for path in paths:
        frames, fps = expected[path]
        clip = read_bvh(path)  # any MotionFormatError fails the test with file and line
        if clip.n_frames != frames:
            problems.append(f"{path}: {clip.n_frames} frames, expected {frames}")
        if abs(clip.fps - fps) > 0.01:
            problems.append(f"{path}: {clip.fps:.4f} fps, expected {fps}")
        if not np.isfinite(clip.values).all():
            problems.append(f"{path}: non-finite values")
    assert not problems, "\n".join(problems)


def test_the_fast_read_chain_equals_the_baseline_chain_on_real_clips() -> None:
    """``mocap bench read``'s two chains on every 10th take of Bandai-Namco dataset 2, every
    20th of dataset 1 and the CMU clips: the same values bit for bit, the same normalised
    frames to 1e-9 cm."""
    from motion.bench_read import _chain

    paths = sorted((BANDAI / "dataset-2" / "data").glob("*.bvh"))[::10]
    paths += sorted((BANDAI / "dataset-1" / "data").glob("*.bvh"))[::20]
    paths += [CMU / name for name in CMU_CLIPS]
    assert len(paths) >= 30
    for path in paths:
        data = path.read_bytes()
        fast, baseline = read_bvh(data), read_bvh(data, vectorised=False)
        assert fast.values.tobytes() == baseline.values.tobytes(), path.name
        assert [(j.name, j.parent, j.channels) for j in fast.joints] == [
            (j.name, j.parent, j.channels) for j in baseline.joints
        ]
        got, _ = _chain(data, vectorised=True, euler="numba")
        want, _ = _chain(data, vectorised=False, euler="scipy")
        assert np.abs(got.positions - want.positions).max() < 1e-9, path.name
        assert np.abs(got.root_trajectory - want.root_trajectory).max() < 1e-9, path.name
