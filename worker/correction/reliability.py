"""Reliability of each joint in each frame, in [0, 1] (thesis §5.2.3, after Shum et al. [85]).

Three cues, each in [0, 1], computed causally (only the current and earlier frames are used):

- **behaviour** ``r_b``: the cosine between the joint's two latest displacement vectors. A joint
  that suddenly reverses is suspect, but only when it moves: with ``g`` rising linearly from 0 at
  ``speed_low`` to 1 at ``speed_high`` (cm/s, the slower of the two displacements),
  ``r_b = 1 − g (1 − cos) / 2``. Jitter of a joint at rest therefore costs nothing.
- **kinematics** ``r_k``: for every bone at the joint whose other end is present, the relative
  change ``δ = |L − L_ref| / L_ref`` of its length against the subject's running bone length
  (:class:`BoneLengthTracker`) scores ``exp(−½ (δ / length_tolerance)²)`` (with
  ``length_noise_cm``, the tolerance has that absolute floor: ``hypot(tol · L_ref, noise)``
  against the change ``|L − L_ref|``); the joint takes the
  worst of its bones (1 when no reference exists yet). A bone whose other end has a lower
  tracking-state score (inferred against tracked) is not held against the joint
  (``blame_less_trusted``): the wrong length is the less trusted end's doing.
- **tracking state** ``r_s``: tracked 1, inferred ``inferred`` (0.1), not tracked 0.

Combination: the product ``r = r_s · r_b · r_k``: each cue can veto a joint, none can vouch for a
joint another cue rejects. A missing joint (NaN, all-zero, state 0) has ``r = 0``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from motion import skeleton
from motion.clip import FloatArray
from worker.correction.frames import (
    CANONICAL_LENGTHS,
    CHILD_IDX,
    INCIDENT,
    N_BONES,
    PARENT_IDX,
)

_MIRROR = {
    b: next(
        (
            k
            for k, (p2, c2) in enumerate(skeleton.BONES)
            if skeleton.JOINTS[c2]
            == skeleton.JOINTS[c]
            .replace("Left", "#")
            .replace("Right", "Left")
            .replace("#", "Right")
            and k != b
        ),
        b,
    )
    for b, (_, c) in enumerate(skeleton.BONES)
}
MIRROR_BONE = np.array([_MIRROR[b] for b in range(N_BONES)], dtype=np.intp)
"""The left/right counterpart of each bone (itself on the spine)."""


@dataclass(frozen=True)
class ReliabilityConfig:
    """Parameters of the three cues (see the module docstring)."""

    tracked: float = 1.0
    inferred: float = 0.1
    speed_low: float = 30.0
    speed_high: float = 90.0
    length_tolerance: float = 0.1
    skip_state_changes: bool = True
    blame_less_trusted: bool = True
    length_noise_cm: float = 0.0
    """Absolute floor of the length tolerance (cm): the tolerance is
    ``hypot(length_tolerance · L_ref, length_noise_cm)``, so a short bone is not blamed for the
    sensor's noise (issue 14; 0 = the relative tolerance alone, as in issue 7)."""


class BoneLengthTracker:
    """The subject's bone lengths, estimated online from the bones seen in each frame.

    A weighted running mean per bone (the corrector gives weight 1 to a bone whose two ends are
    tracked and ``inferred_weight`` = 0.1 to one with an inferred end); samples more than
    ``reject`` relative deviation away are ignored once ``warmup`` samples are in; left and right
    bones are pooled when both have estimates.
    """

    def __init__(self, min_rate: float = 0.005, warmup: int = 10, reject: float = 0.3) -> None:
        self.min_rate = min_rate
        self.warmup = warmup
        self.reject = reject
        self.reset()

    def reset(self) -> None:
        self.mean = np.zeros(N_BONES)
        self.count = np.zeros(N_BONES, dtype=np.int64)
        self.weight = np.zeros(N_BONES)

    def reference(self) -> FloatArray:
        """Current estimate per bone (NaN where there is none yet), pooled left/right."""
        est = np.where(self.count > 0, self.mean, np.nan)
        mirror = est[MIRROR_BONE]
        both = np.isfinite(est) & np.isfinite(mirror)
        pooled = np.where(both, 0.5 * (est + mirror), np.where(np.isfinite(est), est, mirror))
        return np.asarray(pooled, dtype=np.float64)

    def lengths(self) -> FloatArray:
        """Estimates for every bone: unseen bones get the canonical length × the median ratio."""
        ref = self.reference()
        seen = np.isfinite(ref)
        if seen.all():
            return ref
        ratio = float(np.median(ref[seen] / CANONICAL_LENGTHS[seen])) if seen.any() else 1.0
        return np.asarray(np.where(seen, ref, CANONICAL_LENGTHS * ratio), dtype=np.float64)

    def update(self, lengths: FloatArray, weights: FloatArray) -> None:
        """Add one frame's bone lengths (cm, shape (19,)) with sample weights (0 = unused).

        The estimate is the weighted running mean (its rate floored at ``min_rate``).
        """
        ok = (weights > 0) & (lengths > 1e-6)
        settled = self.count >= self.warmup
        dev = np.abs(lengths - self.mean) / np.maximum(self.mean, 1e-9)
        ok &= ~(settled & (dev > self.reject))
        self.count[ok] += 1
        self.weight = np.where(ok, self.weight + weights, self.weight)
        rate = np.maximum(weights / np.maximum(self.weight, 1e-12), self.min_rate)
        self.mean = np.where(ok, self.mean + rate * (lengths - self.mean), self.mean)


class ReliabilityEstimator:
    """Stateful per-frame reliability (one instance per stream)."""

    def __init__(self, config: ReliabilityConfig | None = None) -> None:
        self.config = config or ReliabilityConfig()
        self.reset()

    def reset(self) -> None:
        self._prev: FloatArray | None = None
        self._prev_disp: FloatArray | None = None
        self._prev_dt = 0.0
        self._prev_time: float | None = None
        self._prev_state: NDArray[np.integer] | None = None

    def forget_motion(self) -> None:
        """Drop the displacement history (after a gap in the stream)."""
        self._prev = None
        self._prev_disp = None
        self._prev_time = None
        self._prev_state = None

    def __call__(
        self,
        positions_cm: FloatArray,
        present: NDArray[np.bool_],
        tracking: NDArray[np.integer],
        timestamp: float,
        reference: FloatArray,
    ) -> FloatArray:
        """Reliability of the 20 joints of one frame.

        Parameters
        ----------
        positions_cm : ndarray of shape (20, 3)
            The frame (camera space, cm); values at missing joints are ignored.
        present : ndarray of shape (20,) of bool
        tracking : ndarray of shape (20,)
        timestamp : float
            Seconds.
        reference : ndarray of shape (19,)
            The subject's bone lengths (NaN where unknown), :meth:`BoneLengthTracker.reference`.

        Returns
        -------
        ndarray of shape (20,)
        """
        cfg = self.config
        state = np.clip(np.asarray(tracking), 0, 2)
        r_s = np.where(state == 2, cfg.tracked, np.where(state == 1, cfg.inferred, 0.0))

        r_b = np.ones(skeleton.N_JOINTS)
        # A displacement across a change of tracking state (typically the jump back when a
        # hidden joint is re-acquired) is not abnormal behaviour: the state cue covers it.
        same = (
            np.ones(skeleton.N_JOINTS, dtype=bool)
            if self._prev_state is None or not cfg.skip_state_changes
            else state == self._prev_state
        )
        disp = np.full((skeleton.N_JOINTS, 3), np.nan)
        dt = 0.0
        if self._prev is not None and self._prev_time is not None:
            dt = max(timestamp - self._prev_time, 1e-3)
            disp = np.where((present & same)[:, None], positions_cm - self._prev, np.nan)
            if self._prev_disp is not None:
                a, b = disp, self._prev_disp
                na, nb = np.linalg.norm(a, axis=1), np.linalg.norm(b, axis=1)
                ok = np.isfinite(na) & np.isfinite(nb) & (na > 1e-9) & (nb > 1e-9)
                cos = np.where(ok, np.sum(np.nan_to_num(a * b), axis=1) / (na * nb + 1e-12), 1.0)
                speed = np.minimum(na / dt, nb / max(self._prev_dt, 1e-3))
                span = max(cfg.speed_high - cfg.speed_low, 1e-9)
                gate = np.where(ok, np.clip((speed - cfg.speed_low) / span, 0.0, 1.0), 0.0)
                r_b = 1.0 - gate * (1.0 - np.clip(cos, -1.0, 1.0)) / 2.0

        r_k = np.ones(skeleton.N_JOINTS)
        bones = positions_cm[CHILD_IDX] - positions_cm[PARENT_IDX]
        length = np.linalg.norm(bones, axis=1)
        both = present[CHILD_IDX] & present[PARENT_IDX] & np.isfinite(reference)
        if both.any():
            ref = np.where(both, reference, 1.0)
            tol = np.sqrt((cfg.length_tolerance * ref) ** 2 + cfg.length_noise_cm**2)
            dev = np.abs(length - reference) / tol
            score = np.where(both, np.exp(-0.5 * dev**2), 1.0)
            per_joint = np.where(INCIDENT, score[None, :], 1.0)
            if cfg.blame_less_trusted:
                # A bone whose other end the sensor trusts less (inferred against tracked) is
                # that end's fault: a hidden hand drawn onto the torso stretches the forearm,
                # and the wrist the sensor still sees is not to blame for it.
                other = np.where(
                    np.arange(skeleton.N_JOINTS)[:, None] == PARENT_IDX[None, :],
                    r_s[CHILD_IDX][None, :],
                    r_s[PARENT_IDX][None, :],
                )
                per_joint = np.where(other < r_s[:, None], 1.0, per_joint)
            r_k = per_joint.min(axis=1)

        self._prev = np.where(present[:, None], positions_cm, np.nan)
        self._prev_disp = disp
        self._prev_dt = dt
        self._prev_time = timestamp
        self._prev_state = state
        r = r_s * r_b * r_k
        return np.asarray(np.where(present, r, 0.0), dtype=np.float64)
