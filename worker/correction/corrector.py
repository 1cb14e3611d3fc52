"""Per-frame posture reconstruction (thesis §5.2.4, SPEC §3) and the stateful corrector.

For each frame, in the body frame of the (gap-filled) input X̃ (root at the origin, facing +Z,
canonical bone lengths), the residual Y minimises

    E(Y) = w_S ‖Y − μ‖² / (2σ²) + w_T ‖Y − (−X + 2M_{t−1} − M_{t−2})‖² / u_T² + w_R ‖R Y‖²_F / u_R²

where X is the frame in its body frame (root at the origin, facing +Z, the observed bone
lengths), μ, σ² the GP's prediction (per joint and axis; the GP reads the *retargeted* frame),
M_{t−1}, M_{t−2} the two previous reconstructions expressed in the current body frame, R = diag(r)
the reliabilities and u_T, u_R (``temporal_unit_cm``, ``reliability_unit_cm``) the length units of
the temporal and reliability terms. The thesis leaves units open; E_S is dimensionless and the
other two are lengths squared, so the units fix the balance of the terms: they are chosen on
validation pairs at training time. With μ, σ fixed E is a separable quadratic, so per joint and
axis

    y = (a μ + b p) / (a + b + c r²),   a = w_S / (2σ²),  b = w_T / u_T²,  c = w_R / u_R².

A term whose weight is 0 drops out (the ablation); if every remaining coefficient is 0 the
residual is 0. M = X + Y then gets the subject's bone lengths (estimated online from tracked
bones of the input, or with ``lengths_from_output`` of the corrected poses) by
:func:`project_lengths`, which moves the less reliable end of each bone (not part of the thesis;
``length_iterations=0`` switches it off), and is mapped back out of the body frame (rotation and
root translation undone, an exact rigid map) to camera-space metres.

Robustness: joints that are NaN, exactly (0, 0, 0) or not tracked are *missing*; they are filled
before normalisation (from the previous reconstruction, carried with the root; at the start of a
stream by walking the rest pose from their parent) and get reliability 0. A frame with fewer than
``min_present`` joints is *lost*: the previous output is held (or, before any output, the frame is
passed through as it came) and the temporal history is restarted. The temporal term also restarts
after a timestamp gap larger than ``max_gap_s``; its extrapolation uses the timestamps, so for a
steady rate it is exactly 2M_{t−1} − M_{t−2}. A joint the sensor re-acquires (tracked after
inferred or missing) has its E_T blended back in over ``reacquire_frames`` frames
(:func:`reacquire_gain`): its history is the reconstruction of the hidden joint, and constant
velocity from there to the observation does not hold at first.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from motion import skeleton
from motion.clip import FloatArray
from worker.correction.frames import (
    CHILD_IDX,
    CM_PER_M,
    PARENT_IDX,
    bone_lengths,
    facing_yaw,
    features,
    from_body,
    missing_mask,
    prior_states,
    retarget,
    rotate_yaw,
    sensor_direction,
    to_body,
)
from worker.correction.gp import SparseGPPrior
from worker.correction.reliability import BoneLengthTracker, ReliabilityConfig, ReliabilityEstimator

TERMS = ("ES", "ET", "ER")
ABLATIONS: tuple[tuple[str, ...], ...] = (
    ("ET",),
    ("ER",),
    ("ES",),
    ("ER", "ET"),
    ("ES", "ET"),
    ("ES", "ER"),
    ("ES", "ET", "ER"),
)
"""The setups of thesis Table 5.3, in its order."""


def ablation_name(terms: tuple[str, ...]) -> str:
    return "+".join(terms)


@dataclass(frozen=True)
class EnergyWeights:
    """Weights of the energy terms (thesis: 0.6 / 0.2 / 0.2) and the length units of E_T, E_R."""

    spatial: float = 0.6
    temporal: float = 0.2
    reliability: float = 0.2
    temporal_unit_cm: float = 4.0
    reliability_unit_cm: float = 1.0

    def only(self, terms: tuple[str, ...]) -> EnergyWeights:
        """These weights with every term not in ``terms`` switched off."""
        return replace(
            self,
            spatial=self.spatial if "ES" in terms else 0.0,
            temporal=self.temporal if "ET" in terms else 0.0,
            reliability=self.reliability if "ER" in terms else 0.0,
        )

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class CorrectedFrame:
    """One corrected frame.

    Attributes
    ----------
    positions : ndarray of shape (20, 3)
        Camera space, metres (always finite).
    reconstructed : ndarray of shape (20,) of bool
        Joints whose position is not a reliable observation: missing in the input, or with
        reliability below ``CorrectorSettings.reliable`` (their position comes mainly from the
        prior); every joint of a held or empty frame.
    reliability : ndarray of shape (20,)
    status : str
        ``"corrected"``, ``"held"`` (lost frame: the previous output repeated) or ``"empty"``
        (lost frame before any output: passed through).
    timestamp : float
    """

    positions: FloatArray
    reconstructed: NDArray[np.bool_]
    reliability: FloatArray
    status: str
    timestamp: float

    def tracking(self) -> NDArray[np.int8]:
        """Kinect tracking states for the output: 2 observed, 1 reconstructed, 0 empty."""
        if self.status == "empty":
            return np.zeros(skeleton.N_JOINTS, dtype=np.int8)
        return np.where(self.reconstructed, 1, 2).astype(np.int8)


@dataclass(frozen=True)
class CorrectorSettings:
    """Run-time settings of the corrector other than the energy weights."""

    min_present: int = 6
    max_gap_s: float = 0.25
    reliable: float = 0.5
    extrapolation_limit: float = 3.0
    length_iterations: int = 10
    inferred_length_weight: float = 0.1
    length_min_reliability: float = 0.08
    reacquire_frames: int = 3
    reacquire_ramp: bool = True
    lengths_from_output: bool = False


def reacquire_gain(since_seen: NDArray[np.integer], frames: int, ramp: bool) -> FloatArray:
    """Factor on each joint's E_T weight, ``since_seen`` frames after the sensor re-acquired it.

    With ``ramp`` the term is blended back in: ``(k + 1) / (frames + 1)`` in the k-th frame after
    re-acquisition (k = 0 is the frame it is tracked again), 1 from ``k = frames`` on; without
    it, the term is dropped for ``frames`` frames.
    """
    k = np.asarray(since_seen, dtype=np.float64)
    if frames <= 0:
        return np.ones_like(k)
    if ramp:
        return np.asarray(np.clip((k + 1.0) / (frames + 1.0), 0.0, 1.0))
    return np.asarray(np.where(k < frames, 0.0, 1.0))


def project_lengths(
    pose: FloatArray, lengths: FloatArray, mobility: FloatArray, iterations: int
) -> FloatArray:
    """Give the bones the subject's lengths, moving the less reliable end of each bone more.

    Gauss-Seidel passes over the bones from the root; a bone's length error is shared between
    its two joints in proportion to their ``mobility`` (1 − reliability, floored at 0.05), so
    reliable joints stay near their observation and errors do not travel down a chain.

    Parameters
    ----------
    pose : ndarray of shape (1, 20, 3)
    lengths : ndarray of shape (19,)
    mobility : ndarray of shape (20,)
    iterations : int

    Returns
    -------
    ndarray of shape (1, 20, 3)
    """
    out = np.ascontiguousarray(pose[0], dtype=np.float64).copy()
    _project(out, np.asarray(lengths, dtype=np.float64), np.maximum(mobility, 0.05), iterations)
    return out[None]


@njit(cache=True)
def _project(
    out: FloatArray, lengths: FloatArray, weight: FloatArray, iterations: int
) -> None:  # pragma: no cover - compiled
    for _ in range(iterations):
        for b in range(PARENT_IDX.shape[0]):
            p, c = PARENT_IDX[b], CHILD_IDX[b]
            dx = out[c, 0] - out[p, 0]
            dy = out[c, 1] - out[p, 1]
            dz = out[c, 2] - out[p, 2]
            n = np.sqrt(dx * dx + dy * dy + dz * dz)
            if n < 1e-6:
                continue
            k = (n - lengths[b]) / n
            share = weight[p] / (weight[p] + weight[c])
            out[p, 0] += share * k * dx
            out[p, 1] += share * k * dy
            out[p, 2] += share * k * dz
            out[c, 0] -= (1.0 - share) * k * dx
            out[c, 1] -= (1.0 - share) * k * dy
            out[c, 2] -= (1.0 - share) * k * dz


def _rest_offsets() -> FloatArray:
    rest = skeleton.rest_pose()
    offsets = np.zeros_like(rest)
    for j, p in enumerate(skeleton.PARENTS):
        if p >= 0:
            offsets[j] = rest[j] - rest[p]
    return offsets


_REST_OFFSETS = _rest_offsets()


def fill_missing(
    positions_cm: FloatArray, missing: NDArray[np.bool_], previous_cm: FloatArray | None
) -> FloatArray:
    """Positions for the missing joints of one frame (cm, camera space), shape (20, 3).

    With a previous pose, a missing joint keeps its offset to the root from that pose (the root
    itself follows the mean motion of the present joints when it is missing). Without one, it is
    placed from its parent with the rest-pose offset, turned to the facing of the present hip or
    shoulder line (or towards the sensor).
    """
    out = np.where(missing[:, None], 0.0, positions_cm)
    if not missing.any():
        return out
    present = ~missing
    if previous_cm is not None:
        root = skeleton.ROOT
        if missing[root]:
            shift = (out[present] - previous_cm[present]).mean(axis=0)
            out[root] = previous_cm[root] + shift
        carried = previous_cm - previous_cm[root] + out[root]
        return np.where(missing[:, None], carried, out)
    if missing[skeleton.ROOT]:
        out[skeleton.ROOT] = out[present].mean(axis=0)
    yaw = np.pi
    i = skeleton.INDEX
    for left, right in (("HipLeft", "HipRight"), ("ShoulderLeft", "ShoulderRight")):
        if present[i[left]] and present[i[right]]:
            yaw = float(facing_yaw(np.broadcast_to(out, (1, *out.shape)).copy())[0])
            break
    offsets = rotate_yaw(_REST_OFFSETS[None], np.array([yaw]))[0]
    for j in skeleton.hierarchy_order():
        p = skeleton.PARENTS[j]
        if p >= 0 and missing[j]:
            out[j] = out[p] + offsets[j]
    return out


class PostureCorrector:
    """Stateful Kinect posture correction, one frame at a time (one instance per stream).

    Parameters
    ----------
    prior : SparseGPPrior
        The fitted spatial prior.
    weights : EnergyWeights, optional
    reliability : ReliabilityConfig, optional
    settings : CorrectorSettings, optional
    """

    def __init__(
        self,
        prior: SparseGPPrior,
        weights: EnergyWeights | None = None,
        reliability: ReliabilityConfig | None = None,
        settings: CorrectorSettings | None = None,
    ) -> None:
        self.prior = prior
        self.weights = weights or EnergyWeights()
        self.settings = settings or CorrectorSettings()
        self._reliability = ReliabilityEstimator(reliability)
        self._lengths = BoneLengthTracker()
        self._out_lengths = BoneLengthTracker()
        self.reset()

    def reset(self) -> None:
        """Forget the stream: the next frame is treated as the first."""
        self._reliability.reset()
        self._lengths.reset()
        self._out_lengths.reset()
        self._history: list[tuple[FloatArray, float]] = []
        self._prev_states: NDArray[np.integer] | None = None
        self._since_seen = np.full(skeleton.N_JOINTS, 1 << 30, dtype=np.int64)
        self._last_out_cm: FloatArray | None = None
        self._last_time: float | None = None

    def _restart_motion(self) -> None:
        self._history = []
        self._reliability.forget_motion()

    def correct_frame(
        self, positions: FloatArray, tracking: NDArray[np.integer] | None, timestamp: float
    ) -> CorrectedFrame:
        """Correct one frame.

        Parameters
        ----------
        positions : ndarray of shape (20, 3)
            Kinect v1 joints in camera space, metres; NaN or (0, 0, 0) where missing.
        tracking : ndarray of shape (20,), optional
            0 not tracked, 1 inferred, 2 tracked (default: all tracked).
        timestamp : float
            Seconds.

        Returns
        -------
        CorrectedFrame
        """
        pos = np.asarray(positions, dtype=np.float64).reshape(skeleton.N_JOINTS, 3)
        states = (
            np.full(skeleton.N_JOINTS, 2, dtype=np.int8)
            if tracking is None
            else np.asarray(tracking).reshape(skeleton.N_JOINTS)
        )
        timestamp = float(timestamp)
        if self._last_time is not None and (
            not np.isfinite(timestamp) or timestamp - self._last_time > self.settings.max_gap_s
        ):
            self._restart_motion()
        missing = missing_mask(pos[None], states[None])[0]
        zeros = np.zeros(skeleton.N_JOINTS)
        if int((~missing).sum()) < self.settings.min_present:
            self._restart_motion()
            self._last_time = timestamp
            every = np.ones(skeleton.N_JOINTS, dtype=bool)
            if self._last_out_cm is None:
                passed = np.nan_to_num(pos, nan=0.0, posinf=0.0, neginf=0.0)
                return CorrectedFrame(passed, every, zeros, "empty", timestamp)
            held = self._last_out_cm / CM_PER_M
            return CorrectedFrame(held, every, zeros, "held", timestamp)

        present = ~missing
        cm = np.where(present[:, None], np.nan_to_num(pos) * CM_PER_M, 0.0)
        filled = fill_missing(cm, missing, self._last_out_cm)
        reference = self._lengths.reference()
        r = self._reliability(filled, present, states, timestamp, reference)
        tracked = present & (states == 2)
        steady = present & (r >= self.settings.length_min_reliability)
        both = steady[CHILD_IDX] & steady[PARENT_IDX]
        sure = tracked[CHILD_IDX] & tracked[PARENT_IDX]
        weight = np.where(sure, 1.0, np.where(both, self.settings.inferred_length_weight, 0.0))
        self._lengths.update(bone_lengths(filled[None])[0], weight)
        self._length_weight = weight

        body, yaw, root = to_body(filled[None])
        states = np.where(missing, 0, states)
        if self._prev_states is not None:
            back = (states == 2) & (self._prev_states < 2)
            self._since_seen = np.where(back, 0, self._since_seen + 1)
        self._prev_states = states
        y = self._residual(
            body, retarget(body), prior_states(states, missing), yaw, root, r, timestamp
        )
        m_b = body + y
        if self.settings.length_iterations > 0:
            target = self._lengths
            if self.settings.lengths_from_output:
                self._out_lengths.update(bone_lengths(m_b)[0], self._length_weight)
                target = self._out_lengths
            m_b = project_lengths(m_b, target.lengths(), 1.0 - r, self.settings.length_iterations)
        out_cm = from_body(m_b, yaw, root)[0]
        self._history.append((out_cm, timestamp))
        del self._history[:-2]
        self._last_out_cm = out_cm
        self._last_time = timestamp
        reconstructed = missing | (r < self.settings.reliable)
        return CorrectedFrame(out_cm / CM_PER_M, reconstructed, r, "corrected", timestamp)

    def _residual(
        self,
        body: FloatArray,
        x_n: FloatArray,
        states: NDArray[np.integer],
        yaw: FloatArray,
        root: FloatArray,
        r: FloatArray,
        timestamp: float,
    ) -> FloatArray:
        w = self.weights
        num = np.zeros((1, skeleton.N_JOINTS, 3))
        den = np.zeros((1, skeleton.N_JOINTS, 3))
        if w.spatial > 0:
            mu, var = self.prior.predict(features(x_n, states[None], sensor_direction(yaw, root)))
            a = w.spatial / (2.0 * np.maximum(var, 1e-6))
            num += a * mu
            den += a
        if w.temporal > 0 and len(self._history) == 2:
            (m2, t2), (m1, t1) = self._history
            step, prev_step = timestamp - t1, t1 - t2
            ratio = step / prev_step if prev_step > 1e-9 else 1.0
            ratio = float(np.clip(ratio, 0.0, self.settings.extrapolation_limit))
            target_world = m1 + ratio * (m1 - m2)
            target = rotate_yaw((target_world - root[:, None, :]), -yaw)
            b = np.full((1, skeleton.N_JOINTS, 1), w.temporal / w.temporal_unit_cm**2)
            if self.settings.reacquire_frames > 0:
                # A joint just re-acquired by the sensor: its history is a reconstruction, and
                # constant velocity from it to the observation does not hold at first.
                s = self.settings
                b[0, :, 0] *= reacquire_gain(self._since_seen, s.reacquire_frames, s.reacquire_ramp)
            num += b * (target - body)
            den += b
        if w.reliability > 0:
            den += (w.reliability / w.reliability_unit_cm**2) * (r**2)[None, :, None]
        safe = den > 1e-12
        return np.asarray(np.where(safe, num / np.where(safe, den, 1.0), 0.0))

    def correct_sequence(
        self,
        positions: FloatArray,
        tracking: NDArray[np.integer] | None,
        timestamps: FloatArray,
        progress: Callable[[int, int], None] | None = None,
    ) -> CorrectedSequence:
        """Correct a whole recording frame by frame (identical to calling :meth:`correct_frame`).

        The corrector is :meth:`reset` first, so a recording never inherits another's state.

        Parameters
        ----------
        positions : ndarray of shape (n_frames, 20, 3)
        tracking : ndarray of shape (n_frames, 20), optional
        timestamps : ndarray of shape (n_frames,)
        progress : callable (done, total), optional
        """
        self.reset()
        n = positions.shape[0]
        out = np.zeros((n, skeleton.N_JOINTS, 3))
        rec = np.zeros((n, skeleton.N_JOINTS), dtype=bool)
        rel = np.zeros((n, skeleton.N_JOINTS))
        status: list[str] = []
        for t in range(n):
            frame = self.correct_frame(
                positions[t], None if tracking is None else tracking[t], float(timestamps[t])
            )
            out[t], rec[t], rel[t] = frame.positions, frame.reconstructed, frame.reliability
            status.append(frame.status)
            if progress is not None and (t % 256 == 0 or t == n - 1):
                progress(t + 1, n)
        return CorrectedSequence(out, rec, rel, status, np.asarray(timestamps, dtype=np.float64))


@dataclass
class CorrectedSequence:
    """A corrected recording.

    Attributes
    ----------
    positions : ndarray of shape (n_frames, 20, 3)
        Camera space, metres.
    reconstructed : ndarray of shape (n_frames, 20) of bool
    reliability : ndarray of shape (n_frames, 20)
    status : list of str
    timestamps : ndarray of shape (n_frames,)
    """

    positions: FloatArray
    reconstructed: NDArray[np.bool_]
    reliability: FloatArray
    status: list[str]
    timestamps: FloatArray

    def tracking(self) -> NDArray[np.int8]:
        states = np.where(self.reconstructed, 1, 2).astype(np.int8)
        states[np.array([s == "empty" for s in self.status], dtype=bool)] = 0
        return states

    def summary(self) -> dict[str, Any]:
        return {
            "frames": int(self.positions.shape[0]),
            "corrected": sum(s == "corrected" for s in self.status),
            "held": sum(s == "held" for s in self.status),
            "empty": sum(s == "empty" for s in self.status),
            "reconstructed_joint_fraction": round(float(self.reconstructed.mean()), 4)
            if self.reconstructed.size
            else 0.0,
        }
