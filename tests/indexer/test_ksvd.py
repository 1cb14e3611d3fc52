"""K-SVD: the error falls, atoms stay unit-norm, a planted dictionary is found, bundles load."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from sklearn.base import clone

from indexer.ksvd import KSVD


def _planted(n_signals: int = 1500, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    atoms = rng.normal(size=(12, 20))
    atoms /= np.linalg.norm(atoms, axis=1, keepdims=True)
    codes = np.zeros((n_signals, 12))
    for row in codes:
        support = rng.choice(12, size=2, replace=False)
        row[support] = rng.uniform(1, 3, size=2) * rng.choice([-1, 1], size=2)
    return codes @ atoms, atoms


def test_reconstruction_error_falls_and_atoms_stay_unit_norm() -> None:
    X, _ = _planted()
    model = KSVD(n_atoms=12, n_nonzero=2, n_iter=8, random_state=1).fit(X)
    assert model.components_.shape == (12, 20)
    np.testing.assert_allclose(np.linalg.norm(model.components_, axis=1), 1.0, atol=1e-9)
    errors = np.array(model.errors_)
    assert errors[-1] < errors[0] * 0.7
    assert np.all(np.diff(errors) <= 1e-9 * errors[0] + 1e-12)


def test_a_planted_dictionary_is_recovered() -> None:
    X, atoms = _planted()
    model = KSVD(n_atoms=12, n_nonzero=2, n_iter=25, random_state=0).fit(X)
    similarity = np.abs(atoms @ model.components_.T).max(axis=1)
    assert (similarity > 0.99).mean() >= 0.9


def test_max_frames_subsamples_and_transform_codes_new_frames() -> None:
    X, _ = _planted(3000)
    model = KSVD(n_atoms=12, n_nonzero=2, n_iter=3, max_frames=500).fit(X)
    assert model.n_frames_fit_ == 500
    idx, coef = model.transform(X[:10])
    assert idx.shape == coef.shape == (10, 2)


def test_save_and_load_round_trip_and_refuse_other_files(tmp_path: Path) -> None:
    X, _ = _planted(300)
    model = KSVD(n_atoms=12, n_nonzero=2, n_iter=2).fit(X)
    path = model.save(tmp_path / "dict.npz")
    back = KSVD.load(path)
    np.testing.assert_array_equal(back.components_, model.components_)
    assert back.get_params() == model.get_params() and back.errors_ == model.errors_
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a bundle")
    with pytest.raises(ValueError, match="not a ksvd bundle"):
        KSVD.load(bad)


def test_empty_input_is_refused() -> None:
    with pytest.raises(ValueError, match="non-empty"):
        KSVD().fit(np.zeros((0, 5)))


def test_clone_keeps_the_parameters_and_forgets_the_fit() -> None:
    model = KSVD(n_atoms=12, n_nonzero=2, n_iter=2, max_frames=100, random_state=3, progress=True)
    model.fit(_planted(200)[0])
    twin = clone(model)
    assert twin.get_params() == model.get_params()
    assert "progress" not in twin.get_params() and twin.progress  # a run option, not a parameter
    assert not hasattr(twin, "components_")
