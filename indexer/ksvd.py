"""K-SVD dictionary learning (Aharon, Elad & Bruckstein 2006) over pose frames (SPEC §1.1).

Sparse step: Batch-OMP with at most ``n_nonzero`` atoms per frame. Update step: for each atom, the
rank-1 SVD of the residual restricted to the frames that use it (exact, ``numpy.linalg.svd``);
atoms no frame uses are replaced by the worst-represented frame.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from indexer.omp import batch_omp, codes_to_csr
from mocap_common.estimator import Estimator
from mocap_common.model_io import load_bundle, save_bundle
from mocap_common.progress import progress_bar

FORMAT_VERSION = 1
FloatArray = NDArray[np.float64]


class KSVD(Estimator):
    """Learn a dictionary of unit-norm atoms that sparsely codes pose frames.

    Parameters
    ----------
    n_atoms : int
        Number of atoms q (SPEC: 700 for the thesis's setting).
    n_nonzero : int
        Atoms per frame m in the sparse step (SPEC: 35).
    n_iter : int
        K-SVD iterations.
    max_frames : int
        Frames subsampled (uniformly at random) from the training set.
    random_state : int
        Seed for the subsample, the initial atoms and the atom order.
    progress : bool
        Show a progress bar with the reconstruction error per iteration (not a model
        parameter: left out of ``get_params``).

    Attributes
    ----------
    components_ : ndarray of shape (n_atoms, n_features)
        The atoms, one per row, unit L2 norm.
    errors_ : list of float
        Root-mean-square reconstruction error per frame after each iteration.
    n_features_in_ : int
    n_frames_fit_ : int
        Frames actually used for training.
    """

    _run_options = ("progress",)

    def __init__(
        self,
        n_atoms: int = 700,
        n_nonzero: int = 35,
        n_iter: int = 10,
        max_frames: int = 20_000,
        random_state: int = 0,
        progress: bool = False,
    ) -> None:
        self.n_atoms = n_atoms
        self.n_nonzero = n_nonzero
        self.n_iter = n_iter
        self.max_frames = max_frames
        self.random_state = random_state
        self.progress = progress

    def fit(self, frames: FloatArray) -> KSVD:
        """Learn the atoms.

        Parameters
        ----------
        frames : ndarray of shape (n_frames, n_features)

        Returns
        -------
        self
        """
        X = np.ascontiguousarray(frames, dtype=np.float64)
        if X.ndim != 2 or X.shape[0] == 0:
            raise ValueError(f"frames must be a non-empty 2-D array, got shape {X.shape}")
        rng = np.random.default_rng(self.random_state)
        if X.shape[0] > self.max_frames:
            X = X[np.sort(rng.choice(X.shape[0], self.max_frames, replace=False))]
        D = self._initial_atoms(X, rng)
        errors: list[float] = []
        bar = progress_bar(range(self.n_iter), "K-SVD", enabled=self.progress)
        for _ in bar:
            idx, coef = batch_omp(D.T, X, self.n_nonzero)
            codes = codes_to_csr(idx, coef, D.shape[0]).tocsc()
            residual = X - codes @ D
            self._update_atoms(D, codes, residual, X, rng)
            errors.append(float(np.sqrt(np.mean(np.sum(residual**2, axis=1)))))
            bar.set_postfix_str(f"rmse {errors[-1]:.3f}")
        self.components_ = D
        self.errors_ = errors
        self.n_features_in_ = int(X.shape[1])
        self.n_frames_fit_ = int(X.shape[0])
        return self

    def _initial_atoms(self, X: FloatArray, rng: np.random.Generator) -> FloatArray:
        n_atoms = self.n_atoms
        pick = rng.choice(X.shape[0], size=min(n_atoms, X.shape[0]), replace=False)
        D = X[pick].copy()
        if D.shape[0] < n_atoms:
            D = np.vstack([D, rng.normal(size=(n_atoms - D.shape[0], X.shape[1]))])
        D += 1e-6 * rng.normal(size=D.shape)  # separate duplicate frames
        return np.asarray(D / np.linalg.norm(D, axis=1, keepdims=True), dtype=np.float64)

    def _update_atoms(
        self,
        D: FloatArray,
        codes: sparse.csc_matrix,
        residual: FloatArray,
        X: FloatArray,
        rng: np.random.Generator,
    ) -> None:
        """Rank-1 updates in place; ``residual`` is kept equal to ``X - codes @ D``."""
        replaced: set[int] = set()
        for k in rng.permutation(D.shape[0]):
            start, end = codes.indptr[k], codes.indptr[k + 1]
            users = codes.indices[start:end]
            if users.size == 0:
                worst = np.argsort(-np.einsum("ij,ij->i", residual, residual))
                pick = next((int(i) for i in worst if int(i) not in replaced), int(worst[0]))
                replaced.add(pick)
                norm = np.linalg.norm(X[pick])
                if norm > 0:
                    D[k] = X[pick] / norm
                continue
            weights = codes.data[start:end]
            E = residual[users] + np.outer(weights, D[k])
            u, s, vt = np.linalg.svd(E, full_matrices=False)
            D[k] = vt[0]
            new_weights = s[0] * u[:, 0]
            codes.data[start:end] = new_weights
            residual[users] = E - np.outer(new_weights, D[k])

    def transform(self, frames: FloatArray) -> tuple[NDArray[np.int32], FloatArray]:
        """Sparse codes of frames (n_frames, n_features): atom indices and coefficients,
        each of shape (n_frames, n_nonzero), indices -1 where unused."""
        return batch_omp(
            self.components_.T, np.ascontiguousarray(frames, dtype=np.float64), self.n_nonzero
        )

    def state(self) -> tuple[dict[str, Any], dict[str, FloatArray]]:
        """The learned state as JSON-able metadata and arrays (for enclosing bundles)."""
        meta = {
            "params": self.get_params(),
            "errors": self.errors_,
            "n_frames_fit": self.n_frames_fit_,
        }
        return meta, {"components": self.components_}

    @classmethod
    def from_state(cls, meta: dict[str, Any], arrays: dict[str, Any]) -> KSVD:
        model = cls(**meta["params"])
        model.components_ = np.asarray(arrays["components"], dtype=np.float64)
        model.errors_ = list(meta["errors"])
        model.n_features_in_ = int(model.components_.shape[1])
        model.n_frames_fit_ = int(meta["n_frames_fit"])
        return model

    def save(self, path: str | Path) -> Path:
        """Write a versioned ``.npz`` bundle (parameters, atoms, errors)."""
        meta, arrays = self.state()
        return save_bundle(path, fmt="ksvd", version=FORMAT_VERSION, meta=meta, arrays=arrays)

    @classmethod
    def load(cls, path: str | Path) -> KSVD:
        """Read a bundle written by :meth:`save`; refuses other formats and versions."""
        return cls.from_state(*load_bundle(path, fmt="ksvd", version=FORMAT_VERSION))
