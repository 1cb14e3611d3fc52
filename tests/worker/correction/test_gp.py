"""The sparse GP prior: estimator conventions, accuracy on a known function, persistence."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from sklearn.base import clone

from worker.correction.frames import N_FEATURES
from worker.correction.gp import SparseGPPrior


def _data(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = np.zeros((n, 20, N_FEATURES))
    X[:, :, :3] = rng.uniform(-20, 20, (n, 20, 3))
    Y = np.stack([np.sin(X[..., 0] / 8), np.cos(X[..., 1] / 8), X[..., 2] / 20], axis=-1) * 5
    return X, Y + rng.normal(0, 0.1, Y.shape)


def test_constructor_only_stores_parameters_and_fit_returns_self() -> None:
    prior = SparseGPPrior(n_inducing=16, n_hyper=30, random_state=1)
    assert prior.get_params() == {
        "n_inducing": 16,
        "n_hyper": 30,
        "random_state": 1,
        "ard": True,
    }
    assert not hasattr(prior, "alpha_")
    X, Y = _data(100, 0)
    assert prior.fit(X, Y) is prior
    assert prior.alpha_.shape == (20, 16, 3) and prior.inducing_.shape == (20, 16, N_FEATURES)
    assert prior.length_scale_.shape == (20, N_FEATURES)


def test_clone_keeps_the_parameters() -> None:
    prior = SparseGPPrior(n_inducing=16, n_hyper=30, random_state=1, progress=True, ard=False)
    twin = clone(prior)
    assert twin.get_params() == prior.get_params()
    assert twin.progress  # a run option: not in get_params, still cloned


def test_predicts_a_smooth_function_and_is_unsure_far_from_the_data() -> None:
    X, Y = _data(400, 0)
    prior = SparseGPPrior(n_inducing=32, n_hyper=60).fit(X, Y)
    Xt, Yt = _data(200, 1)
    mean, var = prior.predict(Xt)
    rmse = np.sqrt(np.mean((mean - Yt) ** 2))
    assert rmse < 0.3 * np.std(Yt)
    far = Xt.copy()
    far[:, :, :3] += 500.0
    _, var_far = prior.predict(far)
    assert np.all(var_far > var)


def test_save_and_load_give_identical_predictions(tmp_path: Path) -> None:
    X, Y = _data(60, 2)
    prior = SparseGPPrior(n_inducing=12, n_hyper=24).fit(X, Y)
    path = prior.save(tmp_path / "gp.npz")
    again = SparseGPPrior.load(path)
    a, b = prior.predict(X[:5]), again.predict(X[:5])
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    (tmp_path / "other.npz").write_bytes(b"not a bundle")
    with pytest.raises(ValueError):
        SparseGPPrior.load(tmp_path / "other.npz")


def test_too_few_pairs_is_an_error() -> None:
    X, Y = _data(10, 3)
    with pytest.raises(ValueError, match="training pairs"):
        SparseGPPrior(n_inducing=16).fit(X, Y)


def test_ard_finds_the_relevant_inputs() -> None:
    X, Y = _data(400, 4)
    X[:, :, 3] = np.random.default_rng(5).uniform(-20, 20, X.shape[:2])  # varies, irrelevant
    prior = SparseGPPrior(n_inducing=32, n_hyper=120).fit(X, Y)
    ell = prior.length_scale_
    # The irrelevant input gets a longer length scale than the two periodic inputs.
    assert np.all(ell[:, 3] > ell[:, :2].max(axis=1))
    iso = SparseGPPrior(n_inducing=32, n_hyper=120, ard=False).fit(X, Y)
    assert np.allclose(iso.length_scale_, iso.length_scale_[:, :1])
