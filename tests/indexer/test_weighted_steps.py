"""Step costs that count a query's unreliable features less (indexer/weighted_steps.py)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from indexer.band_dtw import SequenceStore, band_dtw
from indexer.library_build import build_index
from indexer.library_index import LibraryIndex, read_labels
from indexer.sequences import SequenceEncoder
from indexer.weighted_steps import QueryReliability
from motion import skeleton
from motion.formats.bvh import read_bvh
from motion.kinematics import forward_kinematics
from motion.mapping import map_to_common
from motion.normalise import normalise
from motion.pipeline import read_common
from tests.support.rigs import Rig


@pytest.mark.parametrize("squared", [True, False])
@pytest.mark.parametrize("seed", range(5))
def test_the_extension_equals_weighted_dtw_in_feature_space(seed: int, squared: bool) -> None:
    rng = np.random.default_rng(seed)
    k, dims = 5, 12
    components = np.linalg.qr(rng.normal(size=(dims, k)))[0].T  # orthonormal rows
    query = rng.normal(size=(7, k))
    library = [rng.normal(size=(int(m), k)) for m in rng.integers(3, 15, size=4)]
    weights = np.ones((7, dims))
    weights[:, rng.choice(dims, size=4, replace=False)] = rng.uniform(0.05, 1.0, size=(7, 4))
    reliability = QueryReliability.of(weights, components)
    assert reliability is not None
    got = reliability.distances(SequenceStore(library), query, None, window=2, squared=squared)
    expected = [
        band_dtw(query @ components, b @ components, 2, squared=squared, weights=weights)
        for b in library
    ]
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)


def test_a_fully_measured_query_needs_no_weights() -> None:
    assert QueryReliability.of(np.ones((4, 6)), np.eye(6)[:3]) is None


LEGS = [
    skeleton.INDEX[n]
    for n in ("KneeLeft", "AnkleLeft", "FootLeft", "KneeRight", "AnkleRight", "FootRight")
]


def _top1_with_lost_legs(lib: Path, index: Path, *, weigh: bool) -> float:
    """Top-1 accuracy of every clip as a query whose legs the sensor lost (snapped to the
    pelvis, as Kinect v1 does when they leave the view, and marked inferred)."""
    right = 0
    files = sorted(lib.glob("*.bvh"))
    with LibraryIndex(index) as library:
        library.model.sequences.weigh_reliability = weigh
        labels = {
            Path(h.source_path).name: h.label
            for h in library.search(normalise(read_common(files[0])), k=len(files))[0]
        }
        for path in files:
            common = read_common(path)
            positions, tracking = common.positions.copy(), common.tracking.copy()
            positions[:, LEGS] = positions[:, [skeleton.ROOT]]
            tracking[:, LEGS] = 1
            query = normalise(dataclasses.replace(common, positions=positions, tracking=tracking))
            hits, _ = library.search(query, k=2)
            top = next(h for h in hits if Path(h.source_path).name != path.name)
            right += top.label == labels[path.name]
    return right / len(files)


def test_legs_the_sensor_lost_do_not_decide_the_class(
    built: tuple[Path, Path], tmp_path: Path
) -> None:
    lib, index = built
    assert _top1_with_lost_legs(lib, index, weigh=True) >= 0.9  # the default
    # The default's centred stance alone discounts legs snapped to the pelvis in part (unweighted
    # 0.83); without it, only the weights keep the lost legs from deciding the class.
    before = tmp_path / "index"
    features_before = SequenceEncoder(joint_velocity_s=0.0, stance_centring=0.0)
    labels = read_labels(lib / "labels.csv", "label")
    build_index([lib], before, labels=labels, sequences=features_before, progress=False)
    assert _top1_with_lost_legs(lib, before, weigh=True) >= 0.9  # measured 0.96
    assert _top1_with_lost_legs(lib, before, weigh=False) <= 0.5  # measured 0.33


def test_derived_joints_of_a_cut_skeleton_count_less_and_it_finds_its_clip(
    built: tuple[Path, Path],
) -> None:
    """Issue 12: a rig whose hands end at the wrist and whose names say nothing."""
    lib, index = built
    rig = Rig(forward_kinematics(read_bvh(lib / "wave_02.bvh")))
    for name in ("hand_l/End", "hand_r/End"):
        rig.remove(rig.index(name))
    rig.names = [f"j{i}" for i in range(len(rig.names))]
    common = map_to_common(rig.points(read_bvh(lib / "wave_02.bvh").fps))
    assert common.report.as_dict()["derived"] == ["HandLeft", "HandRight"]
    query = normalise(common)
    with LibraryIndex(index) as library:
        reliability = library.model.sequences.reliability(query)
        hits, _ = library.search(query, k=3)
    assert reliability is not None
    hands = [skeleton.INDEX["HandLeft"], skeleton.INDEX["HandRight"]]
    # their coordinates and velocities, nothing else
    assert reliability.basis.shape[1] == 2 * 3 * len(hands)
    assert hits[0].source_path.endswith("wave_02.bvh")
