"""Semiparametric Latent Factor Model (Teh, Seeger & Jordan 2005), thesis §4.3.

D outputs are linear mixtures of P independent latent Gaussian processes plus noise per output::

    y_d(x) = Σ_p φ_{d,p} u_p(x) + ε_d,   u_p ~ GP(0, k_p),   ε_d ~ N(0, σ_d²)
    k_p(x, x') = θ0_p · exp(−θ1_p / 2 · ‖x − x'‖²) + θ2_p

Inputs are standardised per dimension and outputs per column before fitting, so one isotropic
length-scale per latent is meaningful. The hyper-parameters (θ0, θ1, θ2 per latent, σ² per output,
all on a log scale) and the mixing weights φ maximise

- the **exact** log marginal likelihood (a dense DN × DN Cholesky) when ``N ≤ exact_max``, or
- Titsias's collapsed variational bound (**VFE**, inducing inputs shared by the latents, chosen
  by k-means++ among the training inputs and held fixed) above it,

with analytic gradients and L-BFGS-B. Both cases share one posterior representation: whitened
inducing values ``v_p = L_p⁻¹ u_p(Z)`` with ``Z = X`` in the exact case, so prediction and the
drawing of whole functions (:meth:`SLFM.sample_function`) are the same code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import linalg, optimize

FloatArray = NDArray[np.float64]
_LOG_2PI = math.log(2.0 * math.pi)
JITTER = 1e-6
"""Added to the diagonal of every latent covariance (outputs are standardised: scale ~1)."""


def sq_dist(a: FloatArray, b: FloatArray) -> FloatArray:
    """Squared Euclidean distances between the rows of ``a`` (n, d) and ``b`` (m, d)."""
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    out: FloatArray = np.maximum(d2, 0.0)
    return out


@dataclass
class Params:
    """Unpacked parameters. Positive quantities are stored as logarithms in the flat vector.

    Attributes
    ----------
    theta : ndarray of shape (P, 3)
        θ0 (signal variance), θ1 (inverse squared length-scale), θ2 (bias) per latent.
    phi : ndarray of shape (D, P)
        Mixing weights.
    noise : ndarray of shape (D,)
        Noise variance σ² per output.
    """

    theta: FloatArray
    phi: FloatArray
    noise: FloatArray

    def flat(self) -> FloatArray:
        return np.concatenate([np.log(self.theta).ravel(), self.phi.ravel(), np.log(self.noise)])

    @classmethod
    def unflat(cls, w: FloatArray, n_outputs: int, n_latent: int) -> Params:
        p, d = n_latent, n_outputs
        theta = np.exp(w[: 3 * p]).reshape(p, 3)
        phi = w[3 * p : 3 * p + d * p].reshape(d, p)
        noise = np.exp(w[3 * p + d * p :])
        return cls(theta=theta, phi=phi, noise=noise)


def _kernel(theta: FloatArray, d2: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(k, e)``: the covariance θ0·e + θ2 and its exponential part e = exp(−θ1/2·d²)."""
    e = np.exp(-0.5 * theta[1] * d2)
    return theta[0] * e + theta[2], e


def _kernel_grads(theta: FloatArray, kbar: FloatArray, e: FloatArray, d2: FloatArray) -> FloatArray:
    """Gradient of a scalar w.r.t. (θ0, θ1, θ2) given its gradient ``kbar`` w.r.t. the matrix."""
    ke = kbar * e
    return np.array(
        [ke.sum(), -0.5 * theta[0] * float((ke * d2).sum()), kbar.sum()], dtype=np.float64
    )


def exact_objective(params: Params, X: FloatArray, Y: FloatArray) -> tuple[float, Params]:
    """Exact log marginal likelihood and its gradient.

    Parameters
    ----------
    params : Params
    X : ndarray of shape (N, n_in)
    Y : ndarray of shape (N, D)

    Returns
    -------
    value : float
        ``log N(vec(Y) | 0, Σ_p φ_p φ_pᵀ ⊗ K_p + diag(σ²) ⊗ I)`` (outputs stacked column by column).
    grad : Params
        Gradients w.r.t. ``theta``, ``phi`` and ``noise`` (not their logarithms).
    """
    n, d = Y.shape
    p_count = params.phi.shape[1]
    d2 = sq_dist(X, X)
    kernels = [_kernel(params.theta[p], d2) for p in range(p_count)]
    big = np.zeros((d * n, d * n))
    for p, (k, _) in enumerate(kernels):
        big += np.kron(np.outer(params.phi[:, p], params.phi[:, p]), k + JITTER * np.eye(n))
    big[np.diag_indices_from(big)] += np.repeat(params.noise, n)
    chol = linalg.cho_factor(big, lower=True, check_finite=False)
    y = Y.T.ravel()
    alpha = linalg.cho_solve(chol, y, check_finite=False)
    value = -0.5 * float(y @ alpha) - float(np.log(np.diag(chol[0])).sum()) - 0.5 * d * n * _LOG_2PI
    g = 0.5 * (np.outer(alpha, alpha) - linalg.cho_solve(chol, np.eye(d * n), check_finite=False))
    blocks = g.reshape(d, n, d, n).transpose(0, 2, 1, 3)  # blocks[d, e] is the (N, N) block
    g_noise = np.array([np.trace(blocks[i, i]) for i in range(d)])
    g_phi = np.zeros_like(params.phi)
    g_theta = np.zeros_like(params.theta)
    for p, (k, e) in enumerate(kernels):
        m = np.einsum("deij,ij->de", blocks, k + JITTER * np.eye(n))
        g_phi[:, p] = 2.0 * m @ params.phi[:, p]
        b = np.outer(params.phi[:, p], params.phi[:, p])
        kbar = np.einsum("de,deij->ij", b, blocks)
        g_theta[p] = _kernel_grads(params.theta[p], kbar, e, d2)
    return value, Params(theta=g_theta, phi=g_phi, noise=g_noise)


def _chol_inverse(chol: FloatArray) -> FloatArray:
    """``A⁻¹`` from the lower Cholesky factor of ``A`` (LAPACK potri, symmetrised)."""
    inv, info = linalg.lapack.dpotri(chol, lower=1)
    if info != 0:
        raise linalg.LinAlgError(f"potri failed ({info})")
    lower = np.tril(inv)
    out: FloatArray = lower + np.tril(inv, -1).T
    return out


@dataclass
class _Sparse:
    """What the VFE bound computes and its gradient reuses."""

    chol_mm: list[FloatArray]
    u: list[FloatArray]
    chol_c: FloatArray
    gamma: FloatArray


def _sparse_core(
    params: Params, X: FloatArray, Y: FloatArray, Z: FloatArray, *, trace_term: bool
) -> tuple[float, Params | None, _Sparse]:
    n, d = Y.shape
    m = Z.shape[0]
    p_count = params.phi.shape[1]
    phi, noise = params.phi, params.noise
    d2_nm, d2_mm = sq_dist(X, Z), sq_dist(Z, Z)
    k_nm, e_nm, k_mm, e_mm, l_mm, u = [], [], [], [], [], []
    for p in range(p_count):
        knm, enm = _kernel(params.theta[p], d2_nm)
        kmm, emm = _kernel(params.theta[p], d2_mm)
        kmm = kmm + JITTER * np.eye(m)
        lp = linalg.cholesky(kmm, lower=True, check_finite=False)
        k_nm.append(knm)
        e_nm.append(enm)
        k_mm.append(kmm)
        e_mm.append(emm)
        l_mm.append(lp)
        u.append(linalg.solve_triangular(lp, knm.T, lower=True, check_finite=False).T)
    u_all = np.concatenate(u, axis=1)  # (N, P·M)
    w = (phi / noise[:, None]).T @ phi  # w[p, q] = Σ_d φ_dp φ_dq / σ²_d
    h = u_all.T @ u_all  # blocks H_pq = U_pᵀ U_q
    c = np.kron(w, np.ones((m, m))) * h
    c[np.diag_indices_from(c)] += 1.0
    chol_c = linalg.cholesky(c, lower=True, check_finite=False)
    r = (Y / noise) @ phi  # r[:, p] = Σ_d Y_d φ_dp / σ²_d
    cvec = np.concatenate([u[p].T @ r[:, p] for p in range(p_count)])
    gamma = linalg.cho_solve((chol_c, True), cvec, check_finite=False)
    logdet = 2.0 * float(np.log(np.diag(chol_c)).sum()) + n * float(np.log(noise).sum())
    quad = float(((Y * Y).sum(0) / noise).sum()) - float(cvec @ gamma)
    kappa = params.theta[:, 0] + params.theta[:, 2]
    u_sq = np.array([float((up * up).sum()) for up in u])
    resid = n * kappa - u_sq  # tr(K_p − Q_p) per latent, ≥ 0
    trace = -0.5 * float(((phi * phi / noise[:, None]) @ resid).sum()) if trace_term else 0.0
    value = -0.5 * (d * n * _LOG_2PI + logdet + quad) + trace
    state = _Sparse(chol_mm=l_mm, u=u, chol_c=chol_c, gamma=gamma)

    # --- gradient --------------------------------------------------------------------------
    gam = gamma.reshape(p_count, m)
    fitted = np.stack([u[p] @ gam[p] for p in range(p_count)], axis=1) @ phi.T  # (N, D)
    alpha = (Y - fitted) / noise  # Σ⁻¹ y as an (N, D) matrix
    a = alpha @ phi  # a[:, p] = Σ_d φ_dp α_d
    s = np.stack([u[p].T @ a[:, p] for p in range(p_count)])  # (P, M)
    c_inv = _chol_inverse(chol_c)
    tau = (h * c_inv).reshape(p_count, m, p_count, m).sum(axis=(1, 3))  # τ_pq
    g_phi = (
        np.stack([np.einsum("nd,n->d", alpha, u[p] @ s[p]) for p in range(p_count)], axis=1)
        - (phi @ tau.T) / noise[:, None]
    )
    quad_noise = np.einsum("dp,dq,pq->d", phi, phi, tau)
    g_noise = 0.5 * (alpha * alpha).sum(0) - 0.5 * (n / noise - quad_noise / noise**2)
    ubar_all = np.concatenate([np.outer(a[:, p], s[p]) for p in range(p_count)], axis=1)
    ubar_all -= u_all @ (np.kron(w, np.ones((m, m))) * c_inv)
    g_theta = np.zeros_like(params.theta)
    if trace_term:
        coef = phi * phi / noise[:, None]  # (D, P)
        g_noise += 0.5 * (coef / noise[:, None]) @ resid
        g_phi -= 2.0 * 0.5 * (phi / noise[:, None]) * resid[None, :]
        ubar_all += u_all * np.repeat(np.diag(w), m)[None, :]
        g_kappa = -0.5 * n * np.diag(w)
        g_theta[:, 0] += g_kappa
        g_theta[:, 2] += g_kappa
    for p in range(p_count):
        ubar = ubar_all[:, p * m : (p + 1) * m]
        lp = l_mm[p]
        knm_bar = linalg.solve_triangular(lp, ubar.T, lower=True, trans="T", check_finite=False).T
        inner = u[p].T @ ubar
        inner = 0.5 * (inner + inner.T)
        tmp = linalg.solve_triangular(lp, inner, lower=True, trans="T", check_finite=False)
        kmm_bar = (
            -0.5 * linalg.solve_triangular(lp, tmp.T, lower=True, trans="T", check_finite=False).T
        )
        g_theta[p] += _kernel_grads(params.theta[p], knm_bar, e_nm[p], d2_nm)
        g_theta[p] += _kernel_grads(params.theta[p], kmm_bar, e_mm[p], d2_mm)
    return value, Params(theta=g_theta, phi=g_phi, noise=g_noise), state


def vfe_objective(
    params: Params, X: FloatArray, Y: FloatArray, Z: FloatArray
) -> tuple[float, Params]:
    """Titsias's collapsed variational lower bound on the log marginal likelihood, with gradient.

    Parameters
    ----------
    params : Params
    X : ndarray of shape (N, n_in)
    Y : ndarray of shape (N, D)
    Z : ndarray of shape (M, n_in)
        Inducing inputs, shared by the P latents.

    Returns
    -------
    value : float
        ``log N(vec(Y) | 0, Q + Λ) − ½ Σ_d σ_d⁻² Σ_p φ_dp² tr(K_p − Q_p)`` with
        ``Q = Σ_p φ_p φ_pᵀ ⊗ K_nm K_mm⁻¹ K_mn``.
    grad : Params
    """
    value, grad, _ = _sparse_core(params, X, Y, Z, trace_term=True)
    assert grad is not None
    return value, grad


def choose_inducing(X: FloatArray, m: int, method: str, random_state: int) -> FloatArray:
    """``m`` inducing inputs among the rows of ``X``: k-means++ seeds (``"kmeans++"``) or the
    centres of a k-means run started from them (``"kmeans"``)."""
    from sklearn.cluster import KMeans, kmeans_plusplus

    if method == "kmeans++":
        z, _ = kmeans_plusplus(X, m, random_state=random_state)
    elif method == "kmeans":
        km = KMeans(n_clusters=m, n_init=1, max_iter=100, random_state=random_state).fit(X)
        z = km.cluster_centers_
    else:
        raise ValueError(f"unknown inducing-point method {method!r}")
    return np.asarray(z, dtype=np.float64)


def _grad_in_log_space(params: Params, grad: Params) -> FloatArray:
    return np.concatenate(
        [(grad.theta * params.theta).ravel(), grad.phi.ravel(), grad.noise * params.noise]
    )


class SLFM:
    """Semiparametric Latent Factor Model regression, in scikit-learn style.

    Parameters
    ----------
    n_latent : int
        Number P of latent GPs (the thesis uses 3, one per DOF of a joint).
    exact_max : int
        Largest training set fitted with the exact marginal likelihood; above it, VFE.
    n_inducing : int
        Inducing inputs M of the sparse case.
    max_opt_rows : int or None
        In the sparse case, optimise the hyper-parameters on a random subset of this many rows
        (the posterior then uses every row); ``None``: all rows.
    max_iter : int
        L-BFGS-B iterations.
    min_inv_lengthscale : float
        Lower bound of θ1 · n_in (0: none); see ``MotionSynthesisModel``.
    n_restarts : int
        In the sparse case, fit this many times with different inducing inputs and optimisation
        subsets (restart r > 0 uses the seed ``[random_state, r]``) and keep the fit with the
        highest VFE bound on all rows; the model selection criterion is the likelihood.
    random_state : int
        Seed of the inducing-point choice and the optimisation subset.

    Attributes
    ----------
    params_ : Params
        Fitted hyper-parameters and mixing weights (standardised space).
    inducing_ : ndarray of shape (M, n_in)
        Inducing inputs, standardised (the training inputs themselves in the exact case).
    exact_ : bool
        Whether the exact likelihood was used.
    x_mean_, x_scale_ : ndarray of shape (n_in,)
    y_mean_, y_scale_ : ndarray of shape (D,)
    log_marginal_likelihood_ : float
        The maximised objective (exact, or the VFE bound) in standardised units.
    weights_mean_ : ndarray of shape (P, M)
        Posterior mean of the whitened inducing values.
    weights_chol_ : ndarray of shape (P·M, P·M)
        Lower Cholesky factor of the posterior covariance of the whitened inducing values.
    chol_mm_ : ndarray of shape (P, M, M)
        Cholesky factors of the latent covariances at the inducing inputs.
    """

    def __init__(
        self,
        n_latent: int = 3,
        *,
        exact_max: int = 100,
        n_inducing: int = 60,
        max_opt_rows: int | None = 600,
        max_iter: int = 60,
        min_inv_lengthscale: float = 0.0,
        inducing: str = "kmeans++",
        n_restarts: int = 1,
        random_state: int = 0,
    ) -> None:
        self.n_latent = n_latent
        self.n_restarts = n_restarts
        self.inducing = inducing
        self.min_inv_lengthscale = min_inv_lengthscale
        self.exact_max = exact_max
        self.n_inducing = n_inducing
        self.max_opt_rows = max_opt_rows
        self.max_iter = max_iter
        self.random_state = random_state

    # --- fitting ----------------------------------------------------------------------------
    def _initial(self, Xs: FloatArray, Ys: FloatArray) -> Params:
        d = Ys.shape[1]
        p = self.n_latent
        cov = np.atleast_2d(np.cov(Ys.T)) if Ys.shape[0] > 1 else np.eye(d)
        vals, vecs = np.linalg.eigh(cov + 1e-9 * np.eye(d))
        order = np.argsort(vals)[::-1]
        phi = np.zeros((d, p))
        for k in range(p):
            if k < d:
                phi[:, k] = vecs[:, order[k]] * math.sqrt(max(vals[order[k]], 0.05))
            else:
                phi[k % d, k] = 0.1
        sub = Xs[:: max(1, Xs.shape[0] // 200)]
        d2 = sq_dist(sub, sub)
        med = float(np.median(d2[d2 > 0])) if np.any(d2 > 0) else 1.0
        theta = np.tile([1.0, 1.0 / max(med, 1e-6), 0.1], (p, 1))
        return Params(theta=theta, phi=phi, noise=np.full(d, 0.1))

    def fit(self, X: FloatArray, Y: FloatArray) -> SLFM:
        """Fit hyper-parameters and the posterior.

        Parameters
        ----------
        X : ndarray of shape (N, n_in)
        Y : ndarray of shape (N, D)

        Returns
        -------
        self
        """
        X = np.asarray(X, dtype=np.float64)
        Y = np.asarray(Y, dtype=np.float64)
        if X.ndim != 2 or Y.ndim != 2 or X.shape[0] != Y.shape[0] or X.shape[0] < 2:
            raise ValueError(f"need X (N, n_in) and Y (N, D) with N ≥ 2, got {X.shape}, {Y.shape}")
        if not (np.isfinite(X).all() and np.isfinite(Y).all()):
            raise ValueError("X and Y must be finite")
        self.x_mean_ = X.mean(0)
        self.x_scale_ = np.where(X.std(0) > 1e-9, X.std(0), 1.0)
        self.y_mean_ = Y.mean(0)
        self.y_scale_ = np.where(Y.std(0) > 1e-9, Y.std(0), 1.0)
        Xs = (X - self.x_mean_) / self.x_scale_
        Ys = (Y - self.y_mean_) / self.y_scale_
        n = Ys.shape[0]
        self.exact_ = n <= self.exact_max
        restarts = 1 if self.exact_ else max(1, self.n_restarts)
        best: tuple[float, Params, int, FloatArray] | None = None
        for r in range(restarts):
            seed = (
                self.random_state
                if r == 0
                else int(np.random.SeedSequence([self.random_state, r]).generate_state(1)[0])
            )
            params, n_iter, inducing = self._fit_once(Xs, Ys, seed)
            self.params_, self.n_iter_, self.inducing_ = params, n_iter, inducing
            value = self._posterior(Xs, Ys)
            if best is None or value > best[0]:
                best = (value, params, n_iter, inducing)
        assert best is not None
        if restarts > 1:
            self.params_ = best[1]
            self.n_iter_ = best[2]
            self.inducing_ = best[3]
            self._posterior(Xs, Ys)
        return self

    def _fit_once(
        self, Xs: FloatArray, Ys: FloatArray, seed: int
    ) -> tuple[Params, int, FloatArray]:
        """Optimise the hyper-parameters once (inducing inputs and subset from ``seed``)."""
        n, d = Ys.shape
        rng = np.random.default_rng(seed)
        if self.exact_:
            Z = Xs
            Xo, Yo = Xs, Ys
        else:
            m = min(self.n_inducing, n)
            Z = choose_inducing(Xs, m, self.inducing, seed)
            rows = np.arange(n)
            if self.max_opt_rows is not None and n > self.max_opt_rows:
                rows = np.sort(rng.choice(n, self.max_opt_rows, replace=False))
            Xo, Yo = Xs[rows], Ys[rows]
        init = self._initial(Xs, Ys)
        if self.min_inv_lengthscale:
            floor = self.min_inv_lengthscale / Xs.shape[1]
            init.theta[:, 1] = np.maximum(init.theta[:, 1], floor * 1.01)
        p_count = self.n_latent

        def objective(w: FloatArray) -> tuple[float, FloatArray]:
            params = Params.unflat(w, d, p_count)
            try:
                if self.exact_:
                    value, grad = exact_objective(params, Xo, Yo)
                else:
                    value, grad = vfe_objective(params, Xo, Yo, Z)
            except (linalg.LinAlgError, FloatingPointError, ValueError):
                return 1e25, np.zeros_like(w)
            g = _grad_in_log_space(params, grad)
            if not (math.isfinite(value) and np.isfinite(g).all()):
                return 1e25, np.zeros_like(w)
            return -value, -g

        # θ1 ≥ min_inv_lengthscale / n_in keeps the kernel local enough that predictions far from
        # the data revert to the mean (an autoregressive sampler otherwise extrapolates away).
        low = (
            math.log(self.min_inv_lengthscale / Xs.shape[1]) if self.min_inv_lengthscale else -12.0
        )
        bounds = (
            [(-8.0, 6.0), (low, 6.0), (-10.0, 3.0)] * p_count
            + [(None, None)] * (d * p_count)
            + [(-12.0, 3.0)] * d
        )
        with np.errstate(over="ignore", under="ignore"):
            result = optimize.minimize(
                objective,
                init.flat(),
                jac=True,
                method="L-BFGS-B",
                bounds=bounds,
                options={"maxiter": self.max_iter},
            )
        return Params.unflat(np.asarray(result.x), d, p_count), int(result.nit), Z

    def _posterior(self, Xs: FloatArray, Ys: FloatArray) -> float:
        value, _, state = _sparse_core(
            self.params_, Xs, Ys, self.inducing_, trace_term=not self.exact_
        )
        if self.exact_:
            value, _ = exact_objective(self.params_, Xs, Ys)
        self.log_marginal_likelihood_ = float(value)
        m = self.inducing_.shape[0]
        self.weights_mean_ = state.gamma.reshape(self.n_latent, m)
        # Posterior covariance of the whitened values is C⁻¹; keep its Cholesky factor.
        inv_l = linalg.solve_triangular(state.chol_c, np.eye(state.chol_c.shape[0]), lower=True)
        self.weights_chol_ = np.ascontiguousarray(inv_l.T)  # (Lᶜ)⁻ᵀ: (Lᶜ)⁻ᵀ (Lᶜ)⁻¹ = C⁻¹
        self.chol_mm_ = np.stack(state.chol_mm)
        return float(value)

    # --- prediction -------------------------------------------------------------------------
    def _psi(self, Xs: FloatArray) -> tuple[list[FloatArray], FloatArray]:
        """Whitened cross-covariances ψ_p = L_p⁻¹ k_p(Z, x) (P × (M, n)) and k_p(x, x) (P,)."""
        d2 = sq_dist(self.inducing_, Xs)
        psi = []
        for p in range(self.n_latent):
            k, _ = _kernel(self.params_.theta[p], d2)
            psi.append(linalg.solve_triangular(self.chol_mm_[p], k, lower=True, check_finite=False))
        kappa = self.params_.theta[:, 0] + self.params_.theta[:, 2]
        return psi, kappa

    def predict(
        self, X: FloatArray, *, return_cov: bool = False, include_noise: bool = True
    ) -> FloatArray | tuple[FloatArray, FloatArray]:
        """Predictive mean (and covariance of the D outputs) at new inputs.

        Parameters
        ----------
        X : ndarray of shape (n, n_in)
        return_cov : bool
        include_noise : bool
            Add the output noise σ² to the covariance (the distribution of y, not of f).

        Returns
        -------
        mean : ndarray of shape (n, D)
        cov : ndarray of shape (n, D, D), when ``return_cov``
        """
        Xs = (np.asarray(X, dtype=np.float64) - self.x_mean_) / self.x_scale_
        psi, kappa = self._psi(Xs)
        phi = self.params_.phi
        latent = np.stack([psi[p].T @ self.weights_mean_[p] for p in range(self.n_latent)], 1)
        mean: FloatArray = (latent @ phi.T) * self.y_scale_ + self.y_mean_
        if not return_cov:
            return mean
        n = Xs.shape[0]
        m = self.inducing_.shape[0]
        prior_left = np.stack(
            [kappa[p] - (psi[p] * psi[p]).sum(0) for p in range(self.n_latent)], 1
        )  # (n, P)
        cov = np.einsum("np,dp,ep->nde", prior_left, phi, phi)
        # a_d = [φ_dp ψ_p]_p: (n, D, P·M); posterior part a_dᵀ C⁻¹ a_e = ‖Lᶜ⁻¹ a_d‖ products.
        psi_all = np.stack(psi, 0).transpose(2, 0, 1)  # (n, P, M)
        a = np.einsum("dp,npm->ndpm", phi, psi_all).reshape(n, phi.shape[0], self.n_latent * m)
        b = a @ self.weights_chol_  # (n, D, PM) = a (Lᶜ)⁻ᵀ
        cov += np.einsum("ndk,nek->nde", b, b)
        if include_noise:
            cov += np.diag(self.params_.noise)[None]
        scale = self.y_scale_
        return mean, cov * scale[None, :, None] * scale[None, None, :]

    def sample_y(
        self, X: FloatArray, rng: np.random.Generator, *, scale: float = 1.0
    ) -> FloatArray:
        """One draw of y per row from the predictive distribution (rows drawn independently).

        ``scale`` multiplies the deviation from the predictive mean (a sampling temperature).

        Returns
        -------
        ndarray of shape (n, D)
        """
        mean, cov = self.predict(X, return_cov=True)
        assert isinstance(cov, np.ndarray)
        out = np.empty_like(mean)
        for i in range(mean.shape[0]):
            chol = np.linalg.cholesky(cov[i] + 1e-12 * np.eye(cov.shape[1]))
            out[i] = mean[i] + scale * (chol @ rng.standard_normal(mean.shape[1]))
        return out

    def sample_function(self, rng: np.random.Generator | None, *, scale: float = 1.0) -> FloatArray:
        """Coefficients β (P, M) of one function drawn from the posterior (the mean if no rng).

        ``scale`` multiplies the draw's deviation from the posterior mean (0: the mean function).

        The drawn function is ``f_d(x) = y_mean_d + y_scale_d · Σ_p φ_dp Σ_m β_pm k_p(z_m, x_s)``
        with ``x_s`` the standardised input: the whitened inducing values are drawn from their
        posterior N(γ, C⁻¹) and mapped through ``L_p⁻ᵀ``.
        """
        v = self.weights_mean_.ravel()
        if rng is not None:
            v = v + scale * (self.weights_chol_ @ rng.standard_normal(v.size))
        vm = v.reshape(self.n_latent, -1)
        beta = np.stack(
            [
                linalg.solve_triangular(self.chol_mm_[p], vm[p], lower=True, trans="T")
                for p in range(self.n_latent)
            ]
        )
        return np.ascontiguousarray(beta)

    # --- persistence ------------------------------------------------------------------------
    def to_arrays(self, prefix: str) -> dict[str, NDArray[Any]]:
        """The fitted state as named arrays (for a model bundle)."""
        return {
            f"{prefix}theta": self.params_.theta,
            f"{prefix}phi": self.params_.phi,
            f"{prefix}noise": self.params_.noise,
            f"{prefix}inducing": self.inducing_,
            f"{prefix}x_mean": self.x_mean_,
            f"{prefix}x_scale": self.x_scale_,
            f"{prefix}y_mean": self.y_mean_,
            f"{prefix}y_scale": self.y_scale_,
            f"{prefix}weights_mean": self.weights_mean_,
            f"{prefix}weights_chol": self.weights_chol_,
            f"{prefix}chol_mm": self.chol_mm_,
            f"{prefix}scalars": np.array(
                [float(self.exact_), self.log_marginal_likelihood_, float(self.n_latent)]
            ),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, NDArray[Any]], prefix: str) -> SLFM:
        """Rebuild a fitted model from :meth:`to_arrays` output (raises KeyError if incomplete)."""
        scalars = np.asarray(arrays[f"{prefix}scalars"], dtype=np.float64)
        model = cls(n_latent=int(scalars[2]))
        model.params_ = Params(
            theta=np.asarray(arrays[f"{prefix}theta"], dtype=np.float64),
            phi=np.asarray(arrays[f"{prefix}phi"], dtype=np.float64),
            noise=np.asarray(arrays[f"{prefix}noise"], dtype=np.float64),
        )
        for name in (
            "inducing",
            "x_mean",
            "x_scale",
            "y_mean",
            "y_scale",
            "weights_mean",
            "weights_chol",
            "chol_mm",
        ):
            setattr(model, f"{name}_", np.asarray(arrays[f"{prefix}{name}"], dtype=np.float64))
        model.exact_ = bool(scalars[0])
        model.log_marginal_likelihood_ = float(scalars[1])
        model.n_iter_ = 0
        p, d = model.params_.phi.shape[1], model.params_.phi.shape[0]
        m = model.inducing_.shape[0]
        shapes_ok = (
            model.params_.theta.shape == (p, 3)
            and model.params_.noise.shape == (d,)
            and model.weights_mean_.shape == (p, m)
            and model.weights_chol_.shape == (p * m, p * m)
            and model.chol_mm_.shape == (p, m, m)
            and model.x_mean_.shape == (model.inducing_.shape[1],)
        )
        if not shapes_ok:
            raise ValueError(f"inconsistent SLFM arrays under {prefix!r}")
        return model
