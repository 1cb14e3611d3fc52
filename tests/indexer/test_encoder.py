"""The pyramid encoder's parameters: scikit-learn conventions and the bundle header."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from sklearn.base import clone

from indexer.encoder import PyramidEncoder
from motion.pipeline import read_normalised
from motion.sample_data import generate_library

PARAMS = {
    "n_atoms": 8,
    "n_nonzero": 3,
    "sigma": 5,
    "sigma_unit": "frames",
    "n_levels": 2,
    "normalisation": "cube",
    "root_velocity": False,
    "velocity_seconds": 0.2,
    "velocity_frame": "heading",
    "velocity_smooth_s": 0.1,
    "velocity_cap_cm": 20.0,
    "velocity_saturation_cm_s": 50.0,
    "n_iter": 2,
    "max_frames": 500,
    "random_state": 4,
}


def test_get_params_are_the_constructor_arguments_but_progress() -> None:
    encoder = PyramidEncoder(**PARAMS, progress=True)
    assert encoder.get_params() == PARAMS
    twin = clone(encoder)
    assert twin.get_params() == encoder.get_params()
    assert twin.progress  # a run option: not in get_params, still cloned


@pytest.fixture(scope="module")
def motions(tmp_path_factory: pytest.TempPathFactory) -> list:
    out = tmp_path_factory.mktemp("lib")
    clips = generate_library(Path(out), clips_per_class=1, seed=1)
    return [read_normalised(c.path, mode="clip") for c in clips]


def test_the_bundle_header_holds_the_parameters(motions: list, tmp_path: Path) -> None:
    encoder = PyramidEncoder(**PARAMS).fit(motions)
    path = encoder.save(tmp_path / "pyramid.npz")
    with np.load(path) as data:
        assert json.loads(str(data["meta"]))["params"] == PARAMS
    again = PyramidEncoder.load(path)
    assert again.get_params() == PARAMS
    np.testing.assert_array_equal(again.bag_of_codes(motions[0]), encoder.bag_of_codes(motions[0]))


def test_a_version_1_bundle_keeps_the_linear_velocity(motions: list, tmp_path: Path) -> None:
    legacy = {"velocity_frame": "clip", "velocity_smooth_s": 0.0, "velocity_cap_cm": None}
    encoder = PyramidEncoder(n_atoms=8, n_iter=2, **legacy).fit(motions)  # type: ignore[arg-type]
    path = encoder.save(tmp_path / "pyramid.npz")
    with np.load(path) as data:
        arrays = dict(data)
    meta = json.loads(str(arrays.pop("meta")))
    for name in (*legacy, "velocity_saturation_cm_s"):
        del meta["params"][name]
    meta["version"] = 1  # the bundles written before the velocity parameters
    np.savez(path, meta=json.dumps(meta), **arrays)
    again = PyramidEncoder.load(path)
    assert again.velocity_frame == "clip" and again.velocity_cap_cm is None
    np.testing.assert_array_equal(again.bag_of_codes(motions[0]), encoder.bag_of_codes(motions[0]))


def test_the_features_are_read_from_every_feature_parameter() -> None:
    import dataclasses

    from indexer.encoder import _FEATURE_PARAMS
    from indexer.features import FrameFeatures

    fields = {f.name for f in dataclasses.fields(FrameFeatures)}
    assert set(_FEATURE_PARAMS) == fields & set(PyramidEncoder().get_params())
    encoder = PyramidEncoder(velocity_cap_cm=12.0, root_velocity=False)
    assert encoder.features == FrameFeatures.from_params(encoder.get_params())
