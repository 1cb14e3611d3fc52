"""DTW step costs that count a query's unreliable joints less, without re-encoding the library.

The library stores each clip as PCA codes c (``SequenceEncoder``: features x ≈ μ + Cᵀc, with
orthonormal rows in C). The distance we want between a query frame a and a library frame b
weighs each feature d by the query's reliability w_d (:mod:`motion.reliability`):

    Σ_d w_d ((Cᵀ(a − b))_d)²  =  ‖a − b‖²  −  Σ_{d ∈ U} (1 − w_d) ((Cᵀ(a − b))_d)²

where U holds the features whose weight is below 1 somewhere in the query (a leg the sensor
lost: 18 of 63). The equality holds because the codes live in C's row space, so
‖Cᵀ(a − b)‖ = ‖a − b‖. Each sequence is therefore extended by its reconstruction on U only
(``b @ C[:, U]``), and the banded DTW runs on the extended frames with weights 1 on the codes
and −(1 − w) on the extension (:func:`indexer.band_dtw.band_dtw` accepts per-frame weights).
The library side is extended on the fly, inside the DTW kernel, for the candidates being
re-ranked and only for queries that need it.

On a generated library (32 clips, 8 classes), queries whose legs were snapped to the pelvis and
marked inferred went from 0.38 top-1 (unweighted) to 1.00 at a weight of 0.1; a diagonal
approximation (one weight per PCA component, the diagonal of C W Cᵀ) reached only 0.47 at best,
because the components mix the body's parts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from indexer.band_dtw import SequenceStore, Subsequence

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class _ExtendedSteps:
    """What both step costs share: the query extended by its reconstruction on ``basis`` (the
    components of some features), compared with weights that only :meth:`step_weights` sets."""

    basis: FloatArray

    def step_weights(self, n_components: int) -> FloatArray:
        raise NotImplementedError

    def extend(self, sequence: NDArray[Any]) -> FloatArray:
        """A sequence (n, k) followed by its reconstruction on the basis: shape (n, k + u)."""
        seq = np.asarray(sequence, dtype=np.float64)
        return np.ascontiguousarray(np.concatenate([seq, seq @ self.basis], axis=1))

    def distances(
        self,
        store: SequenceStore,
        query: NDArray[Any],
        rows: IntArray | None,
        window: int,
        *,
        squared: bool,
        subsequence: Subsequence | None = None,
        keep: int = 0,
        penalty: NDArray[Any] | None = None,
    ) -> FloatArray:
        """Weighted banded DTW from ``query`` (n, k) to ``rows`` of ``store`` (all when None);
        ``keep``, ``penalty``: see :meth:`indexer.band_dtw.SequenceStore.distances`."""
        return store.distances_extended(
            self.extend(query),
            rows,
            window,
            squared=squared,
            weights=self.step_weights(store.dims),
            basis=self.basis,
            subsequence=subsequence,
            keep=keep,
            penalty=penalty,
        )


@dataclass(frozen=True)
class QueryReliability(_ExtendedSteps):
    """The part of a query's feature space that counts less, and by how much.

    Attributes
    ----------
    basis : ndarray of shape (n_components, u)
        The columns of the PCA components for the features U that are unreliable somewhere.
    deficit : ndarray of shape (n_frames, u)
        1 − w per frame and feature of U (0 where the feature is measured in that frame).
    """

    basis: FloatArray
    deficit: FloatArray

    @classmethod
    def of(cls, weights: FloatArray, components: FloatArray) -> QueryReliability | None:
        """From per-frame feature weights (n_frames, n_features) and the components (k, n_features).

        None when every weight is 1: the plain step cost is then exact.
        """
        unreliable = np.flatnonzero((weights < 1.0).any(axis=0))
        if unreliable.size == 0:
            return None
        return cls(
            basis=np.ascontiguousarray(components[:, unreliable], dtype=np.float64),
            deficit=np.ascontiguousarray(1.0 - weights[:, unreliable], dtype=np.float64),
        )

    def step_weights(self, n_components: int) -> FloatArray:
        """The weights of the extended query's dimensions, shape (n_frames, k + u)."""
        ones = np.ones((self.deficit.shape[0], n_components))
        return np.ascontiguousarray(np.concatenate([ones, -self.deficit], axis=1))


@dataclass(frozen=True)
class BodySteps(_ExtendedSteps):
    """A step cost on a part of the body only (:mod:`indexer.body`), against stored sequences.

    The cost between a query frame a and a library frame b is Σ_{d ∈ B} v_d ((Cᵀ(a − b))_d)²
    over the features B of the part, with v the part's weight times the query's reliability
    in that frame: the codes themselves weigh 0, their reconstruction on B carries the cost.

    Attributes
    ----------
    basis : ndarray of shape (n_components, u)
        The columns of the PCA components for the part's features B.
    weights : ndarray of shape (n_frames, u)
        v per query frame and feature of B.
    """

    basis: FloatArray
    weights: FloatArray

    @classmethod
    def of(
        cls,
        body_weights: FloatArray,
        frame_weights: FloatArray | None,
        components: FloatArray,
        n_frames: int,
        rows: FloatArray | None = None,
    ) -> BodySteps:
        """From the part's feature weights (n_features,), the query's reliability per frame
        (n_frames, n_features; None: all measured) and the components (k, n_features).

        ``rows`` (r, n_features), optional: more terms (r · (a − b))² of the cost, linear
        combinations of the features (:meth:`indexer.body.Body.relative_rows`: a joint's
        coordinate minus its reference's); each weighs the query's reliability of the features
        it adds (its positive coefficients), not of those it subtracts: an inferred shoulder
        still places the arm's measured hand.
        """
        part = np.flatnonzero(body_weights > 0)
        v = np.broadcast_to(body_weights[part], (n_frames, part.size))
        if frame_weights is not None:
            v = v * frame_weights[:, part]
        basis = components[:, part]
        if rows is not None:
            basis = np.concatenate([basis, components @ rows.T], axis=1)
            extra = np.ones((n_frames, rows.shape[0]))
            if frame_weights is not None:
                for r, row in enumerate(rows):
                    extra[:, r] = frame_weights[:, row > 0].min(axis=1)
            v = np.concatenate([v, extra], axis=1)
        return cls(
            basis=np.ascontiguousarray(basis, dtype=np.float64),
            weights=np.ascontiguousarray(v, dtype=np.float64),
        )

    def step_weights(self, n_components: int) -> FloatArray:
        """0 on the codes, v on the reconstruction: shape (n_frames, k + u)."""
        zeros = np.zeros((self.weights.shape[0], n_components))
        return np.ascontiguousarray(np.concatenate([zeros, self.weights], axis=1))


def body_metric(
    body_weights: FloatArray, components: FloatArray, rows: FloatArray | None = None
) -> FloatArray:
    """S (k, k) with ‖(a − b) S‖² = Σ_d w_d ((Cᵀ(a − b))_d)² for codes a, b (row vectors),
    plus Σ_r (r · Cᵀ(a − b))² over ``rows`` (r, n_features) when given.

    The square root of C diag(w) Cᵀ (+ C Rᵀ R Cᵀ): the first stage compares embeddings (codes
    sampled at keyframes) on the part only by multiplying each keyframe's codes by S.
    """
    metric = (components * body_weights[None, :]) @ components.T
    if rows is not None:
        projected = components @ rows.T
        metric = metric + projected @ projected.T
    values, vectors = np.linalg.eigh(metric)
    root: FloatArray = (vectors * np.sqrt(np.clip(values, 0.0, None))[None, :]) @ vectors.T
    return root


def body_embeddings(embeddings: NDArray[Any], root: FloatArray) -> NDArray[np.float32]:
    """Embeddings (n, T·k + 1) with each keyframe's codes multiplied by ``root`` (k, k); the
    last dimension (log duration) unchanged."""
    emb = np.asarray(embeddings, dtype=np.float64)
    single = emb.ndim == 1
    emb = emb.reshape(1, -1) if single else emb
    k = root.shape[0]
    frames = emb[:, :-1].reshape(emb.shape[0], -1, k) @ root
    out = np.concatenate([frames.reshape(emb.shape[0], -1), emb[:, -1:]], axis=1)
    out32 = np.ascontiguousarray(out, dtype=np.float32)
    return out32[0] if single else out32
