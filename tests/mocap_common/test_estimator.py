"""The estimator base class: scikit-learn parameters, with run options kept apart."""

from __future__ import annotations

import pytest
from sklearn.base import clone

from mocap_common.estimator import Estimator


class _Model(Estimator):
    _run_options = ("progress",)

    def __init__(self, size: int = 3, *, seed: int = 0, progress: bool = False) -> None:
        self.size = size
        self.seed = seed
        self.progress = progress


def test_parameters_come_from_the_constructor_without_run_options() -> None:
    model = _Model(5, seed=2, progress=True)
    assert model.get_params() == {"size": 5, "seed": 2}
    assert repr(model) == "_Model(seed=2, size=5)"
    assert model.set_params(size=7) is model and model.size == 7
    with pytest.raises(ValueError, match="progress"):
        model.set_params(progress=False)


def test_clone_copies_parameters_and_run_options() -> None:
    model = _Model(5, seed=2, progress=True)
    model.fitted_ = 1
    twin = clone(model)
    assert twin is not model and twin.get_params() == model.get_params()
    assert twin.progress and not hasattr(twin, "fitted_")
