"""The pyramid encoder: normalised motion → frame features → sparse codes → STPM descriptor."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from indexer.features import LEGACY_VELOCITY, FrameFeatures, VelocityFrame
from indexer.ksvd import KSVD
from indexer.pyramid import Descriptor, Normalisation, encoded_frames, key_space, pyramid_descriptor
from mocap_common.estimator import Estimator
from mocap_common.model_io import load_bundle, save_bundle
from mocap_common.progress import progress_bar
from motion.normalise import NormalisedMotion

FORMAT_VERSION = 2
"""2 added the heading-frame, smoothed, saturating root velocity (``velocity_frame`` …);
version 1 bundles still load, with the linear clip-frame velocity they were built with."""
SigmaUnit = Literal["frames", "seconds"]
FloatArray = NDArray[np.float64]
_FEATURE_PARAMS = (
    "root_velocity",
    "velocity_seconds",
    "velocity_frame",
    "velocity_smooth_s",
    "velocity_cap_cm",
    "velocity_saturation_cm_s",
)
"""The encoder's parameters that are :class:`FrameFeatures` fields (a test checks the list)."""


class PyramidEncoder(Estimator):
    """Learn a pose dictionary and turn clips into sparse pyramid descriptors.

    Parameters
    ----------
    n_atoms : int
        Dictionary size q.
    n_nonzero : int
        Atoms per frame m.
    sigma : float
        TSR gap, in ``sigma_unit``.
    sigma_unit : {"frames", "seconds"}
        ``"seconds"`` makes 15 fps Kinect and 120 fps mocap behave alike; ``"frames"`` is the
        thesis's setting (σ = 7 frames).
    n_levels : int
        Pyramid levels L.
    normalisation : {"none", "level", "cube"}
    root_velocity : bool
        Append the root's velocity to the per-frame vector (clip-mode normalisation).
    velocity_seconds, velocity_frame, velocity_smooth_s, velocity_cap_cm, velocity_saturation_cm_s
        The root-velocity feature: see :class:`indexer.features.FrameFeatures`.
    n_iter, max_frames, random_state : int
        K-SVD settings.
    progress : bool
        Show progress bars (not a model parameter: left out of ``get_params``).

    Attributes
    ----------
    dictionary_ : KSVD
    """

    _run_options = ("progress",)

    def __init__(
        self,
        n_atoms: int = 16,
        n_nonzero: int = 5,
        sigma: float = 0.25,
        sigma_unit: SigmaUnit = "seconds",
        n_levels: int = 3,
        normalisation: Normalisation = "level",
        root_velocity: bool = True,
        velocity_seconds: float = 0.1,
        velocity_frame: VelocityFrame = "travel",
        velocity_smooth_s: float = 0.25,
        velocity_cap_cm: float | None = 80.0,
        velocity_saturation_cm_s: float = 30.0,
        n_iter: int = 10,
        max_frames: int = 20_000,
        random_state: int = 0,
        progress: bool = False,
    ) -> None:
        self.n_atoms = n_atoms
        self.n_nonzero = n_nonzero
        self.sigma = sigma
        self.sigma_unit = sigma_unit
        self.n_levels = n_levels
        self.normalisation = normalisation
        self.root_velocity = root_velocity
        self.velocity_seconds = velocity_seconds
        self.velocity_frame = velocity_frame
        self.velocity_smooth_s = velocity_smooth_s
        self.velocity_cap_cm = velocity_cap_cm
        self.velocity_saturation_cm_s = velocity_saturation_cm_s
        self.n_iter = n_iter
        self.max_frames = max_frames
        self.random_state = random_state
        self.progress = progress

    @property
    def features(self) -> FrameFeatures:
        # Read the fields directly: get_params() inspects the constructor's signature on every
        # call (≈ 50 µs, twice an encoded clip).
        return FrameFeatures.from_params({n: getattr(self, n) for n in _FEATURE_PARAMS})

    @property
    def n_columns(self) -> int:
        return key_space(self.n_atoms, self.n_levels)

    def sigma_frames(self, fps: float) -> int:
        if self.sigma_unit == "frames":
            return max(1, round(self.sigma))
        return max(1, round(self.sigma * fps))

    def fit(self, motions: list[NormalisedMotion]) -> PyramidEncoder:
        """Learn the dictionary over the frames of ``motions`` (subsampled to ``max_frames``)."""
        frames = np.concatenate([self.features(m) for m in motions], axis=0)
        self.dictionary_ = KSVD(
            n_atoms=self.n_atoms,
            n_nonzero=self.n_nonzero,
            n_iter=self.n_iter,
            max_frames=self.max_frames,
            random_state=self.random_state,
            progress=self.progress,
        ).fit(frames)
        return self

    def transform_one(self, motion: NormalisedMotion) -> Descriptor:
        """The descriptor of one clip; only the frames the TSR needs are encoded."""
        sigma = self.sigma_frames(motion.fps)
        rows = encoded_frames(motion.n_frames, sigma)
        idx, coef = self.dictionary_.transform(self.features(motion)[rows])
        return pyramid_descriptor(
            idx,
            coef,
            rows,
            motion.n_frames,
            n_atoms=self.n_atoms,
            sigma=sigma,
            n_levels=self.n_levels,
            normalisation=self.normalisation,
        )

    def transform(self, motions: list[NormalisedMotion]) -> list[Descriptor]:
        bar = progress_bar(motions, "descriptors", enabled=self.progress)
        return [self.transform_one(m) for m in bar]

    def bag_of_codes(self, motion: NormalisedMotion) -> FloatArray:
        """The order-less baseline: max-pooled |x| over all frames, L1-normalised, shape (q,)."""
        idx, coef = self.dictionary_.transform(self.features(motion))
        pooled = np.zeros(self.n_atoms)
        ok = idx >= 0
        np.maximum.at(pooled, idx[ok], np.abs(coef[ok]))
        total = pooled.sum()
        out: FloatArray = pooled / total if total > 0 else pooled
        return out

    def save(self, path: str | Path) -> Path:
        """Write the encoder (parameters and atoms) as a versioned ``.npz`` bundle."""
        meta, arrays = self.dictionary_.state()
        return save_bundle(
            path,
            fmt="pyramid-encoder",
            version=FORMAT_VERSION,
            meta={"params": self.get_params(), "dictionary": meta},
            arrays=arrays,
        )

    @classmethod
    def load(cls, path: str | Path) -> PyramidEncoder:
        """Read a bundle written by :meth:`save`, or a version 1 one; refuses other versions."""
        try:
            meta, arrays = load_bundle(path, fmt="pyramid-encoder", version=FORMAT_VERSION)
        except ValueError:
            meta, arrays = load_bundle(path, fmt="pyramid-encoder", version=1)
            meta["params"] = {**LEGACY_VELOCITY, **meta["params"]}
        encoder = cls(**meta["params"])
        encoder.dictionary_ = KSVD.from_state(meta["dictionary"], arrays)
        return encoder
