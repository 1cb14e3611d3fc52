"""The spatial prior (thesis §5.2.1): one sparse GP per joint predicting the residual offset.

For joint j the input is the normalised (body-frame, retargeted) position of j and of its bone
neighbours (:data:`worker.correction.frames.NEIGHBOURS`), each with its tracking state, zero-padded
to 20 numbers, then the horizontal direction to the sensor in the body frame (2 numbers). The
state and the view are extensions of the thesis, which uses positions only: the state lets the
prior tell an inferred joint from a tracked one at the same place, the view tells it from which
side the sensor saw the body, which decides where a hidden joint is misplaced (per-frame
normalisation removes exactly that). The output is the 3-D residual y = M − X in the body frame
(cm). The three outputs share one kernel.

Sparse approximation: **FITC** (fully independent training conditional; Quiñonero-Candela and
Rasmussen 2005, the reference the thesis cites) with ``n_inducing`` inducing inputs per joint,
chosen as the k-means centres of that joint's training inputs. Kernel:
``s² exp(−½ Σ_d (a_d − b_d)² / ℓ_d²)`` with one length scale per input (ARD; ``ard=False`` ties
them) plus white noise σₙ²; the hyperparameters (s², ℓ, σₙ²) maximise the exact marginal
likelihood on a random subset of ``n_hyper`` training pairs (scikit-learn's
``GaussianProcessRegressor``, L-BFGS), so no cross-validation is needed. Inputs are then divided
by ℓ (the inducing inputs live in that scaled space: k-means in the kernel's own metric), and
outputs are standardised per joint and axis before fitting.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit
from scipy.linalg import cho_solve, cholesky, solve_triangular

from mocap_common.estimator import Estimator
from mocap_common.model_io import load_bundle, save_bundle
from mocap_common.progress import progress_bar
from mocap_common.threads import one_blas_thread
from motion import skeleton
from motion.clip import FloatArray
from worker.correction.frames import N_FEATURES

BUNDLE_FORMAT = "mocap-correction-gp"
BUNDLE_VERSION = 2
_LEARNED = (
    "inducing_",
    "alpha_",
    "q_",
    "signal_var_",
    "length_scale_",
    "noise_var_",
    "y_mean_",
    "y_scale_",
)


class SparseGPPrior(Estimator):
    """Per-joint FITC sparse GP regression of residual offsets.

    Parameters
    ----------
    n_inducing : int
        Inducing inputs per joint (k-means centres of the training inputs).
    n_hyper : int
        Training pairs per joint used to fit the kernel hyperparameters.
    random_state : int
    progress : bool
        Show a progress bar while fitting (not a model parameter: left out of ``get_params``).
    ard : bool
        One length scale per input (default) or one per joint.

    Attributes
    ----------
    inducing_ : ndarray of shape (20, n_inducing, 22)
        In inputs divided by ``length_scale_``.
    alpha_ : ndarray of shape (20, n_inducing, 3)
        Predictive mean weights (standardised outputs).
    q_ : ndarray of shape (20, n_inducing, n_inducing)
        ``K_mm⁻¹ − Σ``: the variance reduction matrix.
    signal_var_, noise_var_ : ndarray of shape (20,)
    length_scale_ : ndarray of shape (20, 22)
    y_mean_, y_scale_ : ndarray of shape (20, 3)
        Output standardisation.
    n_train_ : ndarray of shape (20,)
    """

    _run_options = ("progress",)

    def __init__(
        self,
        n_inducing: int = 128,
        n_hyper: int = 600,
        random_state: int = 0,
        progress: bool = False,
        ard: bool = True,
    ) -> None:
        self.n_inducing = n_inducing
        self.n_hyper = n_hyper
        self.random_state = random_state
        self.progress = progress
        self.ard = ard

    def fit(self, X: FloatArray, Y: FloatArray, mask: np.ndarray | None = None) -> SparseGPPrior:
        """Fit one GP per joint.

        Parameters
        ----------
        X : ndarray of shape (n_samples, 20, 22)
            Features (:func:`worker.correction.frames.features`).
        Y : ndarray of shape (n_samples, 20, 3)
            Residual offsets, cm.
        mask : ndarray of shape (n_samples, 20) of bool, optional
            Which (sample, joint) pairs to train on (default: all).

        Returns
        -------
        self
        """
        self.__dict__.pop("_joint_slices", None)  # predict_joints' copies of the old fit
        n_j = skeleton.N_JOINTS
        if X.ndim != 3 or X.shape[1:] != (n_j, N_FEATURES) or Y.shape != (X.shape[0], n_j, 3):
            raise ValueError(f"X must have shape (n, 20, {N_FEATURES}) and Y shape (n, 20, 3)")
        keep = np.ones(X.shape[:2], dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        rng = np.random.default_rng(self.random_state)
        m = self.n_inducing
        self.inducing_ = np.zeros((n_j, m, N_FEATURES))
        self.alpha_ = np.zeros((n_j, m, 3))
        self.q_ = np.zeros((n_j, m, m))
        self.signal_var_ = np.ones(n_j)
        self.length_scale_ = np.ones((n_j, N_FEATURES))
        self.noise_var_ = np.ones(n_j)
        self.y_mean_ = np.zeros((n_j, 3))
        self.y_scale_ = np.ones((n_j, 3))
        self.n_train_ = np.zeros(n_j, dtype=np.int64)
        # Small dense problems: BLAS threads only oversubscribe the cores (measured: 10x slower).
        with one_blas_thread():
            for j in progress_bar(range(n_j), "fitting GP per joint", enabled=self.progress):
                self._fit_joint(j, X[keep[:, j], j], Y[keep[:, j], j], rng)
        return self

    def _fit_joint(self, j: int, xs: FloatArray, ys: FloatArray, rng: np.random.Generator) -> None:
        """Hyperparameters, inducing inputs and FITC weights of joint ``j``."""
        from sklearn.cluster import MiniBatchKMeans
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

        m = self.n_inducing
        if xs.shape[0] < 2 * m:
            raise ValueError(
                f"joint {skeleton.JOINTS[j]}: {xs.shape[0]} training pairs, need {2 * m}"
            )
        self.n_train_[j] = xs.shape[0]
        mean, scale = ys.mean(axis=0), np.maximum(ys.std(axis=0), 1e-3)
        ys_std = (ys - mean) / scale
        sub = rng.choice(xs.shape[0], size=min(self.n_hyper, xs.shape[0]), replace=False)
        spread = float(np.median(np.linalg.norm(xs[sub] - xs[sub].mean(0), axis=1))) or 1.0
        d = xs.shape[1]
        start = np.full(d, spread) if self.ard else spread
        kernel = ConstantKernel(1.0, (1e-2, 1e2)) * RBF(start, (1e-1, 1e4)) + WhiteKernel(
            0.1, (1e-4, 1e1)
        )
        gpr = GaussianProcessRegressor(kernel, normalize_y=False, random_state=0)
        with warnings.catch_warnings():
            # ARD: an input that does not matter runs to the length-scale bound; that is the
            # answer, not a failure.
            warnings.simplefilter("ignore", ConvergenceWarning)
            gpr.fit(xs[sub], ys_std[sub])
        params = gpr.kernel_.get_params()
        s2 = float(params["k1__k1__constant_value"])
        ell = np.broadcast_to(np.asarray(params["k1__k2__length_scale"], dtype=float), (d,))
        noise = float(params["k2__noise_level"])
        # Work in inputs scaled by the length scales: the kernel is then isotropic with ℓ = 1
        # and k-means picks inducing inputs in the kernel's own metric.
        scaled = xs / ell
        km = MiniBatchKMeans(
            n_clusters=m, random_state=self.random_state, n_init=1, batch_size=2048
        )
        z = km.fit(scaled).cluster_centers_
        alpha, q = _fitc(scaled, ys_std, z, s2, 1.0, noise)
        self.inducing_[j], self.alpha_[j], self.q_[j] = z, alpha, q
        self.signal_var_[j], self.length_scale_[j], self.noise_var_[j] = s2, ell, noise
        self.y_mean_[j], self.y_scale_[j] = mean, scale

    def predict(self, X: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Predictive mean and variance of the residual of every joint.

        Parameters
        ----------
        X : ndarray of shape (n_samples, 20, 22)

        Returns
        -------
        mean : ndarray of shape (n_samples, 20, 3)
            cm.
        var : ndarray of shape (n_samples, 20, 3)
            cm², per axis (the standardised variance times each axis's scale²).
        """
        X = np.ascontiguousarray(X / self._scale(), dtype=np.float64)
        mean = np.empty((X.shape[0], X.shape[1], 3))
        var = np.empty((X.shape[0], X.shape[1], 3))
        _predict(
            X,
            self.inducing_,
            self.signal_var_,
            _UNIT[: X.shape[1]],
            self.alpha_,
            self.q_,
            self.noise_var_,
            self.y_mean_,
            self.y_scale_,
            mean,
            var,
        )
        return np.asarray(mean), np.asarray(var)

    def predict_joints(
        self, X: FloatArray, joints: tuple[int, ...]
    ) -> tuple[FloatArray, FloatArray]:
        """:meth:`predict` for some joints only: ``X`` of shape (n, len(joints), 22) holds
        those joints' features; the result is :meth:`predict`'s for them, (n, len(joints), 3).
        """
        cache: dict[tuple[int, ...], tuple[FloatArray, ...]] = self.__dict__.setdefault(
            "_joint_slices", {}
        )
        if joints not in cache:
            idx = np.asarray(joints, dtype=np.intp)
            cache[joints] = tuple(
                np.ascontiguousarray(a[idx])
                for a in (
                    self._scale(),
                    self.inducing_,
                    self.signal_var_,
                    self.alpha_,
                    self.q_,
                    self.noise_var_,
                    self.y_mean_,
                    self.y_scale_,
                )
            )
        scale, z, s2, alpha, q, noise, y_mean, y_scale = cache[joints]
        X = np.ascontiguousarray(X / scale, dtype=np.float64)
        mean = np.empty((X.shape[0], X.shape[1], 3))
        var = np.empty((X.shape[0], X.shape[1], 3))
        _predict(
            X, z, s2, _UNIT[: X.shape[1]], alpha, q, noise, y_mean, y_scale, mean, var
        )  # fmt: skip
        return mean, var

    def _scale(self) -> FloatArray:
        """Length scales per joint and input, shape (20, n_features) (isotropic: repeated)."""
        return np.asarray(self.length_scale_, dtype=np.float64)

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {name: np.asarray(getattr(self, name)) for name in (*_LEARNED, "n_train_")}

    @classmethod
    def from_arrays(cls, params: dict[str, Any], arrays: dict[str, np.ndarray]) -> SparseGPPrior:
        prior = cls(**params)
        for name in (*_LEARNED, "n_train_"):
            setattr(prior, name, np.asarray(arrays[name]))
        return prior

    def save(self, path: str | Path) -> Path:
        """Write a versioned bundle (``.npz``)."""
        return save_bundle(
            path,
            fmt=BUNDLE_FORMAT,
            version=BUNDLE_VERSION,
            meta={"params": self.get_params()},
            arrays=self.to_arrays(),
        )

    @classmethod
    def load(cls, path: str | Path) -> SparseGPPrior:
        """Read a bundle written by :meth:`save` (``ValueError`` for anything else)."""
        meta, arrays = load_bundle(path, fmt=BUNDLE_FORMAT, version=BUNDLE_VERSION)
        return cls.from_arrays(meta["params"], arrays)


_UNIT = np.ones(skeleton.N_JOINTS)


@njit(cache=True, fastmath=True)
def _predict(
    X: FloatArray,
    Z: FloatArray,
    s2: FloatArray,
    ell: FloatArray,
    alpha: FloatArray,
    q: FloatArray,
    noise: FloatArray,
    y_mean: FloatArray,
    y_scale: FloatArray,
    mean: FloatArray,
    var: FloatArray,
) -> None:  # pragma: no cover - compiled
    n, n_j, d = X.shape
    m = Z.shape[1]
    k = np.empty(m)
    for i in range(n):
        for j in range(n_j):
            inv = 0.5 / (ell[j] * ell[j])
            for a in range(m):
                sq = 0.0
                for b in range(d):
                    diff = X[i, j, b] - Z[j, a, b]
                    sq += diff * diff
                k[a] = s2[j] * np.exp(-sq * inv)
            reduction = 0.0
            for a in range(m):
                row = 0.0
                for b in range(m):
                    row += q[j, a, b] * k[b]
                reduction += k[a] * row
            v = max(s2[j] - reduction, 0.0) + noise[j]
            for c in range(3):
                acc = 0.0
                for a in range(m):
                    acc += k[a] * alpha[j, a, c]
                mean[i, j, c] = y_mean[j, c] + y_scale[j, c] * acc
                var[i, j, c] = v * y_scale[j, c] * y_scale[j, c]


def _rbf(a: FloatArray, b: FloatArray, s2: float, ell: float) -> FloatArray:
    sq = np.sum(a * a, 1)[:, None] + np.sum(b * b, 1)[None, :] - 2.0 * a @ b.T
    return np.asarray(s2 * np.exp(-0.5 * np.maximum(sq, 0.0) / ell**2))


def _fitc(
    x: FloatArray, y: FloatArray, z: FloatArray, s2: float, ell: float, noise: float
) -> tuple[FloatArray, FloatArray]:
    """FITC: ``alpha = Σ K_mn Λ⁻¹ y``, ``Q = K_mm⁻¹ − Σ``, ``Σ = (K_mm + K_mn Λ⁻¹ K_nm)⁻¹``."""
    m = z.shape[0]
    kmm = _rbf(z, z, s2, ell) + 1e-6 * s2 * np.eye(m)
    kmn = _rbf(z, x, s2, ell)
    chol = cholesky(kmm, lower=True)
    v = solve_triangular(chol, kmn, lower=True)
    lam = np.maximum(s2 - np.sum(v * v, axis=0), 0.0) + noise
    vl = v / np.sqrt(lam)[None, :]
    b = np.eye(m) + vl @ vl.T
    chol_b = cholesky(b, lower=True)
    rhs = vl @ (y / np.sqrt(lam)[:, None])
    inner = cho_solve((chol_b, True), rhs)
    alpha = solve_triangular(chol.T, inner, lower=False)
    b_inv = cho_solve((chol_b, True), np.eye(m))
    l_inv = solve_triangular(chol, np.eye(m), lower=True)
    q = l_inv.T @ (np.eye(m) - b_inv) @ l_inv
    return np.asarray(alpha), np.asarray(0.5 * (q + q.T))
