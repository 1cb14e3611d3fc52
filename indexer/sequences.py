"""Compact per-frame sequences for DTW and a fixed-length embedding for the first stage.

Each clip becomes a sequence at a common rate (15 fps by default, so Kinect and 120 fps mocap
compare alike) of its per-frame features (``FrameFeatures``) projected on a PCA basis learned
without labels from the library's own frames. The embedding samples that sequence at T
evenly spaced instants (uniform time scaling) and appends the clip's log duration; Euclidean
distance between embeddings approximates banded DTW and serves the FAISS first stage.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from indexer.body import Body
from indexer.features import LEGACY_VELOCITY, FrameFeatures, VelocityFrame
from indexer.weighted_steps import BodySteps, QueryReliability, body_metric
from mocap_common.estimator import Estimator
from mocap_common.model_io import load_bundle, save_bundle
from motion.normalise import NormalisedMotion

FORMAT_VERSION = 4
"""2 added ``weigh_reliability``, 3 the heading-frame, smoothed, saturating root velocity
(``velocity_frame`` …), 4 the joint velocities and the centred stance by default
(``joint_velocity_s``, ``stance_centring``); older bundles still load, ranking as they did
(version 1 with reliability weighting off, 1 and 2 with the linear clip-frame velocity, 1 to 3
without joint velocities and with the stance as it was)."""
LEGACY_POSTURE: dict[str, object] = {
    "joint_velocity_s": 0.0,
    "joint_velocity_cap_cm": None,
    "stance_centring": 0.0,
}
"""The per-frame parameters of encoders saved before version 4 that they did not store."""
FloatArray = NDArray[np.float64]


def resample(frames: FloatArray, fps: float, target_fps: float) -> FloatArray:
    """Linear interpolation of (n, d) frames from ``fps`` to ``target_fps``; keeps ≥ 2 frames."""
    n = frames.shape[0]
    if n < 2:
        return np.ascontiguousarray(frames, dtype=np.float64)
    duration = (n - 1) / fps
    count = max(2, round(duration * target_fps) + 1)
    src = np.linspace(0.0, n - 1, count)
    lo = np.floor(src).astype(np.int64)
    hi = np.minimum(lo + 1, n - 1)
    w = (src - lo)[:, None]
    out: FloatArray = frames[lo] * (1.0 - w) + frames[hi] * w
    return out


class SequenceEncoder(Estimator):
    """Learn a PCA basis of pose frames; produce DTW sequences and first-stage embeddings.

    Parameters
    ----------
    n_components : int
        PCA dimensions kept per frame (8 keep 94% of the variance of Bandai-Namco frames and
        retrieve as well as all 63 there; the noisier Kinect clips of MSR Action3D need 24).
    target_fps : float
        Common frame rate of the sequences.
    n_keyframes : int
        Instants T of the embedding.
    duration_weight : float
        Weight of log(duration / 1 s) in the embedding.
    root_velocity, velocity_seconds, velocity_frame, velocity_smooth_s, velocity_cap_cm, \
    velocity_saturation_cm_s, joint_velocity_cap_cm
        See :class:`indexer.features.FrameFeatures`.
    joint_velocity_s, stance_centring
        See :class:`indexer.features.FrameFeatures`. The retrieval default adds the joints'
        velocities (0.3 s) and centres the legs' stance (1.0), which lift Kinect-against-Kinect
        retrieval over DTW (issue 13, docs/retrieval.md); bundles before version 4 load with
        neither.
    weigh_reliability : bool
        Project a frame whose joints are not all measured (inferred, derived or interpolated:
        :mod:`motion.reliability`) by weighted least squares, so that the basis fills the
        unreliable joints in from the reliable ones; a fully measured frame is projected as
        before. Bundles written before this parameter existed load with it off.

    Attributes
    ----------
    mean_ : ndarray of shape (n_features,)
    components_ : ndarray of shape (n_components, n_features)
    explained_variance_ratio_ : ndarray of shape (n_components,)
    """

    def __init__(
        self,
        n_components: int = 24,
        target_fps: float = 15.0,
        n_keyframes: int = 16,
        duration_weight: float = 10.0,
        root_velocity: bool = True,
        velocity_seconds: float = 0.1,
        weigh_reliability: bool = True,
        velocity_frame: VelocityFrame = "travel",
        velocity_smooth_s: float = 0.25,
        velocity_cap_cm: float | None = 80.0,
        velocity_saturation_cm_s: float = 30.0,
        joint_velocity_s: float = 0.3,
        joint_velocity_cap_cm: float | None = None,
        stance_centring: float = 1.0,
    ) -> None:
        self.n_components = n_components
        self.target_fps = target_fps
        self.n_keyframes = n_keyframes
        self.duration_weight = duration_weight
        self.root_velocity = root_velocity
        self.velocity_seconds = velocity_seconds
        self.weigh_reliability = weigh_reliability
        self.velocity_frame = velocity_frame
        self.velocity_smooth_s = velocity_smooth_s
        self.velocity_cap_cm = velocity_cap_cm
        self.velocity_saturation_cm_s = velocity_saturation_cm_s
        self.joint_velocity_s = joint_velocity_s
        self.joint_velocity_cap_cm = joint_velocity_cap_cm
        self.stance_centring = stance_centring

    @property
    def features(self) -> FrameFeatures:
        # The fields are read directly: get_params() inspects the constructor's signature on
        # every call (≈ 0.3 ms, three times a query).
        return FrameFeatures.from_params({name: getattr(self, name) for name in _feature_names()})

    @property
    def embedding_dim(self) -> int:
        return self.n_keyframes * self.n_components + 1

    def _frames(self, motion: NormalisedMotion) -> FloatArray:
        return resample(self.features(motion), motion.fps, self.target_fps)

    def fit(self, motions: list[NormalisedMotion]) -> SequenceEncoder:
        """Learn the PCA basis from the frames of ``motions``."""
        X = np.concatenate([self._frames(m) for m in motions], axis=0)
        self.mean_ = X.mean(axis=0)
        _, s, vt = np.linalg.svd(X - self.mean_, full_matrices=False)
        k = min(self.n_components, vt.shape[0])
        self.components_ = vt[:k]
        self.explained_variance_ratio_ = (s[:k] ** 2) / np.sum(s**2)
        return self

    def sequence(self, motion: NormalisedMotion) -> NDArray[np.float32]:
        """The DTW sequence of a clip, shape (n_frames at ``target_fps``, n_components)."""
        centred = self._frames(motion) - self.mean_
        projected = centred @ self.components_.T
        if self.weigh_reliability:
            weights = resample(self.features.weights(motion), motion.fps, self.target_fps)
            partial = (weights < 1.0).any(axis=1)
            if partial.any():
                projected[partial] = self._weighted_projection(centred[partial], weights[partial])
        return np.ascontiguousarray(projected, dtype=np.float32)

    def reliability(self, motion: NormalisedMotion) -> QueryReliability | None:
        """The step-cost weights of a query whose joints are not all measured, else None.

        See :class:`indexer.weighted_steps.QueryReliability`; None also when
        ``weigh_reliability`` is off.
        """
        if not self.weigh_reliability:
            return None
        weights = resample(self.features.weights(motion), motion.fps, self.target_fps)
        return QueryReliability.of(weights, self.components_)

    def body_steps(self, motion: NormalisedMotion, body: Body) -> BodySteps:
        """The step cost of a query matched on a part of the body only (:mod:`indexer.body`).

        The part's weights times, with ``weigh_reliability``, the query's reliability per frame.
        """
        frames = None
        if self.weigh_reliability:
            frames = resample(self.features.weights(motion), motion.fps, self.target_fps)
        n = motion.n_frames
        n_frames = n if n < 2 else max(2, round((n - 1) / motion.fps * self.target_fps) + 1)
        features = self.features
        return BodySteps.of(
            body.feature_weights(features),
            frames,
            self.components_,
            n_frames,
            rows=body.relative_rows(features),
        )

    def body_root(self, body: Body) -> FloatArray:
        """The keyframe transform of the first stage for ``body`` (:func:`body_metric`)."""
        features = self.features
        return body_metric(
            body.feature_weights(features), self.components_, body.relative_rows(features)
        )

    def _weighted_projection(self, centred: FloatArray, weights: FloatArray) -> FloatArray:
        """argmin_c ||W^½ (x − Cᵀc)|| per frame, for (n, d) frames and weights; (n, k) codes.

        The weights are ≥ ``ABSENT_WEIGHT`` > 0 and the components orthonormal, so C W Cᵀ is
        at least that times the identity: the system is always well conditioned.
        """
        C = self.components_
        gram = np.einsum("kd,nd,ld->nkl", C, weights, C)
        rhs = np.einsum("kd,nd->nk", C, weights * centred)
        codes: FloatArray = np.linalg.solve(gram, rhs[..., None])[..., 0]
        return codes

    def embed(self, sequence: NDArray[np.floating[Any]]) -> NDArray[np.float32]:
        """The first-stage vector of a sequence, shape (embedding_dim,)."""
        seq = np.asarray(sequence, dtype=np.float64)
        keys = resample(seq, 1.0, 1.0) if seq.shape[0] < 2 else seq
        instants = np.linspace(0.0, keys.shape[0] - 1, self.n_keyframes)
        lo = np.floor(instants).astype(np.int64)
        hi = np.minimum(lo + 1, keys.shape[0] - 1)
        w = (instants - lo)[:, None]
        sampled = keys[lo] * (1.0 - w) + keys[hi] * w
        duration = max(seq.shape[0] - 1, 1) / self.target_fps
        vec = np.concatenate(
            [sampled.ravel() / np.sqrt(self.n_keyframes), [self.duration_weight * np.log(duration)]]
        )
        return vec.astype(np.float32)

    def save(self, path: str | Path) -> Path:
        """Write the encoder as a versioned ``.npz`` bundle."""
        return save_bundle(
            path,
            fmt="sequence-encoder",
            version=FORMAT_VERSION,
            meta={"params": self.get_params()},
            arrays={
                "mean": self.mean_,
                "components": self.components_,
                "explained": self.explained_variance_ratio_,
            },
        )

    @classmethod
    def load(cls, path: str | Path) -> SequenceEncoder:
        """Read a bundle written by :meth:`save`, or an older one; refuses other versions."""
        version, meta, arrays = _load_any_version(path)
        params = dict(meta["params"])
        if version == 1:
            # An index built before reliability weighting keeps ranking its queries as it did.
            params["weigh_reliability"] = False
        if version <= 2:
            params = {**LEGACY_VELOCITY, **params}
        if version <= 3:
            params = {**LEGACY_POSTURE, **params}
        enc = cls(**params)
        enc.mean_ = np.asarray(arrays["mean"], dtype=np.float64)
        enc.components_ = np.asarray(arrays["components"], dtype=np.float64)
        enc.explained_variance_ratio_ = np.asarray(arrays["explained"], dtype=np.float64)
        return enc


@functools.cache
def _feature_names() -> tuple[str, ...]:
    """The encoder's parameters that are :class:`FrameFeatures` fields."""
    fields = {f.name for f in dataclasses.fields(FrameFeatures)}
    params = inspect.signature(SequenceEncoder.__init__).parameters
    return tuple(n for n in params if n in fields)


def _load_any_version(path: str | Path) -> tuple[int, dict[str, Any], dict[str, NDArray[Any]]]:
    """The bundle's version, meta and arrays, trying this version first, then the older ones;
    a bundle of no known version raises the ``ValueError`` of the oldest."""
    for version in range(FORMAT_VERSION, 1, -1):
        try:
            meta, arrays = load_bundle(path, fmt="sequence-encoder", version=version)
        except ValueError:
            continue
        return version, meta, arrays
    meta, arrays = load_bundle(path, fmt="sequence-encoder", version=1)
    return 1, meta, arrays
