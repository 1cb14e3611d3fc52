"""SLFM: likelihood against an independent oracle, analytic gradients against finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy import optimize
from scipy.stats import multivariate_normal

from worker.synthesis.slfm import (
    JITTER,
    SLFM,
    Params,
    exact_objective,
    sq_dist,
    vfe_objective,
)


def _problem(
    seed: int = 0, n: int = 20, n_in: int = 4, d: int = 3, p: int = 3
) -> tuple[NDArray[np.float64], NDArray[np.float64], Params]:
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, n_in))
    Y = rng.normal(size=(n, d))
    params = Params(
        theta=np.exp(rng.normal(size=(p, 3)) * 0.3),
        phi=rng.normal(size=(d, p)),
        noise=np.exp(rng.normal(size=d) * 0.3),
    )
    return X, Y, params


def _flat(params: Params) -> np.ndarray:
    return np.concatenate([params.theta.ravel(), params.phi.ravel(), params.noise])


def _unflat(w: np.ndarray, d: int, p: int) -> Params:
    return Params(
        theta=w[: 3 * p].reshape(p, 3),
        phi=w[3 * p : 3 * p + d * p].reshape(d, p),
        noise=w[3 * p + d * p :],
    )


def test_exact_likelihood_matches_dense_gaussian() -> None:
    X, Y, params = _problem()
    n, d = Y.shape
    cov = np.kron(np.diag(params.noise), np.eye(n))
    for p in range(params.phi.shape[1]):
        k = params.theta[p, 0] * np.exp(-0.5 * params.theta[p, 1] * sq_dist(X, X))
        k += params.theta[p, 2] + JITTER * np.eye(n)
        cov += np.kron(np.outer(params.phi[:, p], params.phi[:, p]), k)
    oracle = multivariate_normal(np.zeros(d * n), cov).logpdf(Y.T.ravel())
    assert exact_objective(params, X, Y)[0] == pytest.approx(oracle, rel=1e-10)


def test_vfe_with_all_inputs_inducing_equals_exact() -> None:
    X, Y, params = _problem(1)
    assert vfe_objective(params, X, Y, X)[0] == pytest.approx(
        exact_objective(params, X, Y)[0], abs=1e-3
    )


def test_vfe_is_a_lower_bound() -> None:
    X, Y, params = _problem(2, n=30)
    assert vfe_objective(params, X, Y, X[:8])[0] < exact_objective(params, X, Y)[0]


@pytest.mark.parametrize("kind", ["exact", "vfe"])
def test_gradients_match_finite_differences(kind: str) -> None:
    X, Y, params = _problem(3)
    d, p = params.phi.shape
    Z = X[:7]

    def value(w: np.ndarray) -> float:
        q = _unflat(w, d, p)
        return (exact_objective(q, X, Y) if kind == "exact" else vfe_objective(q, X, Y, Z))[0]

    def grad(w: np.ndarray) -> np.ndarray:
        q = _unflat(w, d, p)
        g = (exact_objective(q, X, Y) if kind == "exact" else vfe_objective(q, X, Y, Z))[1]
        return _flat(g)

    w = _flat(params)
    err = optimize.check_grad(value, grad, w, epsilon=1e-6)
    assert err < 1e-4 * max(1.0, float(np.linalg.norm(grad(w))))


def test_fit_learns_correlated_outputs_and_predicts() -> None:
    rng = np.random.default_rng(4)
    X = rng.uniform(-2, 2, size=(80, 2))
    f = np.sin(X[:, 0]) + 0.5 * X[:, 1]
    Y = np.stack([f, 2 * f, -f], axis=1) + 0.05 * rng.normal(size=(80, 3))
    model = SLFM(max_iter=100).fit(X, Y)
    assert model.exact_
    Xt = rng.uniform(-2, 2, size=(50, 2))
    ft = np.sin(Xt[:, 0]) + 0.5 * Xt[:, 1]
    mean, cov = model.predict(Xt, return_cov=True)
    assert np.sqrt(np.mean((mean[:, 1] - 2 * ft) ** 2)) < 0.2
    # the outputs are one latent function mixed: strongly correlated predictive errors
    corr = cov[:, 0, 1] / np.sqrt(cov[:, 0, 0] * cov[:, 1, 1])
    assert np.all(cov[:, np.arange(3), np.arange(3)] > 0)
    assert np.median(corr) > 0.0


def test_sparse_fit_close_to_exact() -> None:
    rng = np.random.default_rng(5)
    X = rng.uniform(-2, 2, size=(300, 2))
    Y = np.stack([np.sin(X[:, 0]), np.cos(X[:, 1]), np.sin(X[:, 0]) * 0.5], 1)
    Y += 0.05 * rng.normal(size=Y.shape)
    sparse = SLFM(exact_max=100, n_inducing=40, max_opt_rows=None).fit(X, Y)
    assert not sparse.exact_
    Xt = rng.uniform(-2, 2, size=(100, 2))
    truth = np.stack([np.sin(Xt[:, 0]), np.cos(Xt[:, 1]), np.sin(Xt[:, 0]) * 0.5], 1)
    mean = sparse.predict(Xt)
    assert isinstance(mean, np.ndarray)
    assert np.sqrt(np.mean((mean - truth) ** 2)) < 0.1


def test_function_sample_mean_equals_predictive_mean() -> None:
    rng = np.random.default_rng(6)
    X = rng.normal(size=(40, 3))
    Y = np.stack([X[:, 0], X[:, 1] ** 2, X[:, 2]], 1)
    model = SLFM().fit(X, Y)
    beta = model.sample_function(None)
    Xs = (X - model.x_mean_) / model.x_scale_
    d2 = sq_dist(Xs, model.inducing_)
    theta = model.params_.theta
    lat = np.stack(
        [(theta[p, 0] * np.exp(-0.5 * theta[p, 1] * d2) + theta[p, 2]) @ beta[p] for p in range(3)],
        1,
    )
    via_beta = lat @ model.params_.phi.T * model.y_scale_ + model.y_mean_
    np.testing.assert_allclose(via_beta, model.predict(X), atol=1e-8)
    assert not np.allclose(model.sample_function(np.random.default_rng(0)), beta)


def test_round_trip_arrays() -> None:
    rng = np.random.default_rng(7)
    X = rng.normal(size=(30, 2))
    Y = rng.normal(size=(30, 3))
    model = SLFM().fit(X, Y)
    again = SLFM.from_arrays(model.to_arrays("a:"), "a:")
    np.testing.assert_allclose(again.predict(X), model.predict(X))


def test_restarts_keep_the_best_bound() -> None:
    rng = np.random.default_rng(7)
    X = rng.uniform(-2, 2, size=(240, 2))
    Y = np.stack([np.sin(X[:, 0]), np.cos(X[:, 1]), X[:, 0] * X[:, 1]], 1)
    Y += 0.05 * rng.normal(size=Y.shape)
    kw = {"exact_max": 100, "n_inducing": 12, "max_opt_rows": 80, "max_iter": 20}
    single = SLFM(**kw, random_state=3).fit(X, Y)
    several = SLFM(**kw, n_restarts=3, random_state=3).fit(X, Y)
    # restart 0 is the single fit, so the best of three is at least as good on all rows
    assert several.log_marginal_likelihood_ >= single.log_marginal_likelihood_ - 1e-9
    # and the posterior kept is that of the kept hyper-parameters
    again = SLFM(**kw, random_state=3)
    again.params_, again.inducing_, again.exact_ = several.params_, several.inducing_, False
    again.x_mean_, again.x_scale_ = several.x_mean_, several.x_scale_
    again.y_mean_, again.y_scale_ = several.y_mean_, several.y_scale_
    Xs = (X - several.x_mean_) / several.x_scale_
    again._posterior(Xs, (Y - several.y_mean_) / several.y_scale_)
    assert again.log_marginal_likelihood_ == pytest.approx(several.log_marginal_likelihood_)
