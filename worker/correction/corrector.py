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
residual is 0. With ``EnergyWeights.data_term="mixture"`` (issue 14) r² in c is replaced by
γ, the posterior probability that the joint's observation is good (:func:`inlier_probability`:
good = off by the sensor's noise u_R, with prior probability r; bad = off by ``outlier_cm``),
and the bone-length projection moves each joint by 1 − γ instead of 1 − r (r² in c is the
thesis's form, "quadratic"). M = X + Y then gets the subject's bone lengths (estimated online
from tracked bones of the input, or with ``lengths_from_output`` of the corrected poses) by
:func:`project_lengths`, which moves the less reliable end of each bone (not part of the thesis;
``length_iterations=0`` switches it off), and is mapped back out of the body frame (rotation and
root translation undone, an exact rigid map) to camera-space metres. With ``angles_from_input``
(the default) an elbow or knee is kept inside the joint limits the sensor's frame kept
(:func:`limit_angles`, before the map), and with ``floor_from_input`` (the default) no foot or
ankle then ends lower than the lowest one the sensor reported.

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

import math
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
    data_term: str = "quadratic"
    """``"quadratic"``: E_R weighs each joint by r² (the thesis; issue-7 models).
    ``"mixture"`` (issue 14, ``--data-term mixture``): by the posterior probability that the
    observation is good (:func:`inlier_probability`), with ``reliability_unit_cm`` the sensor's
    noise; the bone-length projection then moves each joint by 1 − that probability."""
    outlier_cm: float = 15.0
    """Spread of a bad observation (per axis, cm) in the ``"mixture"`` data term."""

    def only(self, terms: tuple[str, ...]) -> EnergyWeights:
        """These weights with every term not in ``terms`` switched off."""
        return replace(
            self,
            spatial=self.spatial if "ES" in terms else 0.0,
            temporal=self.temporal if "ET" in terms else 0.0,
            reliability=self.reliability if "ER" in terms else 0.0,
        )

    def as_dict(self) -> dict[str, Any]:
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
    confidence: FloatArray | None = None
    """Per joint in [0, 1], shape (20,): how far the output can be trusted (see
    :func:`joint_confidence`); 0 for every joint of a held or empty frame."""
    legs_unswapped: bool = False
    """The input's lower legs were found swapped (:func:`legs_swapped`) and swapped back."""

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
    unswap_legs: bool | None = None
    """Undo Kinect v1's left/right leg swaps before correcting. ``None`` (the default): on when
    the model's prior was trained with the ``leg-swap`` noise family
    (:meth:`~worker.correction.model.CorrectionModel.corrector` decides; a bare
    :class:`PostureCorrector` leaves it off), since only such a prior can tell a swapped leg set
    from a kept one."""
    leg_swap_method: str = "evidence"
    """``"evidence"``: a two-state hidden Markov model filtered forward (:class:`LegSwapFilter`,
    issue 14); ``"heuristic"``: the first tracker (jumps toggle, crossed legs set), which fires
    falsely (docs/correction.md)."""
    swap_margin_cm: float = 4.0
    """The heuristic tracker's margin (cm)."""
    swap_switch_prob: float = 0.02
    """Evidence filter: probability per frame (at 30 fps) that the sensor starts or stops a swap
    while the body is turned from it."""
    swap_turned_deg: float = 35.0
    """Evidence filter: the body counts as turned from the sensor beyond this angle (degrees)
    between its facing and the direction to the sensor (Kinect swaps turned bodies; the
    ``leg-swap`` family swaps beyond 45° of the true facing)."""
    swap_frontal_nats: float = 8.0
    """Evidence filter: log-odds against the swapped state while the body faces the sensor."""
    swap_noise_cm: float = 2.0
    """Evidence filter: spread (per axis, cm) of a good leg observation about the prior's
    prediction, added to the prior's own variance."""
    swap_prior_weight: float = 0.2
    """Evidence filter: weight of the spatial prior's log-likelihoods (a temperature: at 1 the
    prior's own errors at side views outweigh the legs' motion, docs/correction.md)."""
    swap_sides_nats: float = 2.0
    """Evidence filter: log-odds against a swap when the raw knees and ankles are clearly on
    their own sides of the hip line (:func:`legs_sides_cm` beyond ``swap_margin_cm``, full at
    twice it); 0 switches the cue off."""
    swap_step_cm: float = 3.0
    """Evidence filter: spread (per axis, cm) of a leg joint's move between two frames 1/30 s
    apart (scaled with the time step)."""
    max_move_tracked_cm: float | None = None
    """Do no harm (issue 14, off by default): a joint the sensor tracks with reliability ≥
    ``well_tracked`` is moved at most this far from its observation (cm)."""
    well_tracked: float = 0.9
    tracked_prior_floor: float = 0.0
    """Mixture data term only: the prior probability that a *tracked* joint's observation is
    good is at least this, whatever the reliability cues say (0: off). The cue's veto then
    hands the joint to the prior only where the prior disagrees with the observation."""
    floor_from_input: bool = True
    """Do no harm at the floor: no corrected foot or ankle ends lower (camera y) than the lowest
    foot or ankle the sensor reported in that frame."""
    length_mobility_floor: float = 0.05
    """Least mobility (1 − trust) of a joint in :func:`project_lengths`: the share of a bone's
    length error a fully trusted joint still takes from an untrusted neighbour."""
    angles_from_input: bool = True
    """Do no harm at the joint limits (:func:`limit_angles`): an elbow or knee the correction
    folded or bent backwards past a limit the sensor's frame kept (or broke less) is moved just
    inside it (the sensor's own frame sets how far out it may stay)."""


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
    pose: FloatArray,
    lengths: FloatArray,
    mobility: FloatArray,
    iterations: int,
    floor: float = 0.05,
) -> FloatArray:
    """Give the bones the subject's lengths, moving the less reliable end of each bone more.

    Gauss-Seidel passes over the bones from the root; a bone's length error is shared between
    its two joints in proportion to their ``mobility`` (1 − reliability, floored at ``floor``),
    so reliable joints stay near their observation and errors do not travel down a chain.

    Parameters
    ----------
    pose : ndarray of shape (1, 20, 3)
    lengths : ndarray of shape (19,)
    mobility : ndarray of shape (20,)
    iterations : int
    floor : float
        Least mobility of a joint (a fully trusted joint still takes this share).

    Returns
    -------
    ndarray of shape (1, 20, 3)
    """
    out = np.ascontiguousarray(pose[0], dtype=np.float64).copy()
    _project(out, np.asarray(lengths, dtype=np.float64), np.maximum(mobility, floor), iterations)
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


_L = skeleton.INDEX
LEG_PAIRS = np.array(
    [(_L[f"{p}Left"], _L[f"{p}Right"]) for p in ("Knee", "Ankle", "Foot")], dtype=np.intp
)
"""The joints a Kinect leg swap exchanges: (left, right) knees, ankles and feet."""
_LEG_PAIRS_C = np.ascontiguousarray(LEG_PAIRS)
_HIP_LEFT, _HIP_RIGHT = _L["HipLeft"], _L["HipRight"]
_SIDE_JOINTS = np.array([*LEG_PAIRS[:2].ravel(), _HIP_LEFT, _HIP_RIGHT], dtype=np.intp)
FEET = np.array([_L[n] for n in ("FootLeft", "FootRight", "AnkleLeft", "AnkleRight")])
"""The joints whose height the floor checks read."""

MIN_INTERIOR_DEG = 25.0
"""Joint limit of the elbows and knees: the least interior angle (degrees) between the two
segments; under it they are folded through each other."""
KNEE_BACK_CM = 5.0
"""Joint limit of the knees: how far (cm) a knee may lie behind the hip–ankle line in the body
frame (facing +Z) before it counts as bent backwards (hyperextended)."""
HINGE_CHAINS = np.array(
    [
        (_L[a + side], _L[b + side], _L[c + side], _L[d + side])
        for side in ("Left", "Right")
        for a, b, c, d in (("Shoulder", "Elbow", "Wrist", "Hand"), ("Hip", "Knee", "Ankle", "Foot"))
    ],
    dtype=np.intp,
)
"""(parent, hinge, child, the child's child) of the elbows and knees, shape (4, 4)."""
HINGES: tuple[tuple[int, int, int], ...] = tuple(
    (int(a), int(b), int(c)) for a, b, c, _ in HINGE_CHAINS
)
"""(parent, hinge, child) joints of the elbows and knees."""
_KNEE_HINGE = np.array([skeleton.JOINTS[b].startswith("Knee") for _, b, _, _ in HINGE_CHAINS])
ANGLE_MARGIN_DEG = 0.5
""":func:`limit_angles` aims this far (degrees) inside the fold limit."""
KNEE_MARGIN_CM = 0.25
""":func:`limit_angles` aims this far (cm) inside the knee's backward limit."""


def limit_angles(
    corrected: FloatArray, observed: FloatArray, present: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """Do no harm at the joint limits: move a hinge that breaks a limit the sensor's frame did
    not break (or broke less) just inside it, in place.

    Where an elbow or knee of ``corrected`` is folded under :data:`MIN_INTERIOR_DEG` or a knee
    is more than :data:`KNEE_BACK_CM` behind the hip–ankle line (the limits of
    :func:`~worker.correction.plausibility.joint_angle_violations`), by more than in
    ``observed``, it gets the least move that puts it back inside (by :data:`ANGLE_MARGIN_DEG`,
    :data:`KNEE_MARGIN_CM`) or, where the sensor's own frame broke the limit, no further out
    than the sensor's: the child turned about the hinge, in the plane of the two segments (its
    length kept, the child's child carried along), then a knee still too far back moved
    forward. The parent joint never moves. (Turning the hinge's segments toward the observed
    directions instead made the simulators' tracked knees worse, docs/correction.md.)

    Parameters
    ----------
    corrected : ndarray of shape (20, 3)
        The corrected frame in the body frame (facing +Z), cm; changed in place.
    observed : ndarray of shape (20, 3)
        The sensor's frame in the same body frame, cm.
    present : ndarray of shape (20,) of bool
        Joints the sensor reported; a hinge with a joint missing is left alone.

    Returns
    -------
    ndarray of shape (4,) of bool
        The hinges (in :data:`HINGE_CHAINS` order) that were moved.
    """
    moved = np.zeros(len(HINGE_CHAINS), dtype=np.bool_)
    _limit_angles(
        corrected,
        np.ascontiguousarray(observed, dtype=np.float64),
        np.ascontiguousarray(present, dtype=np.bool_),
        moved,
    )
    return moved


@njit(cache=True)
def _deficits(
    a: FloatArray, b: FloatArray, c: FloatArray, knee: bool
) -> tuple[float, float]:  # pragma: no cover - compiled
    """How far (degrees, cm) the hinge a–b–c is past the fold and the knee's backward limit
    (negative: inside it), as :func:`~worker.correction.plausibility.joint_angle_violations`."""
    u = a - b
    v = c - b
    nu = np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    nv = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    cos = (u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) / max(nu * nv, 1e-9)
    fold = MIN_INTERIOR_DEG - np.degrees(np.arccos(min(max(cos, -1.0), 1.0)))
    back = -np.inf
    if knee:
        span = c[1] - a[1]
        t = (b[1] - a[1]) / (span if abs(span) > 1e-6 else 1.0)
        t = min(max(t, 0.0), 1.0)
        line_z = a[2] + t * (c[2] - a[2])
        back = line_z - b[2] - KNEE_BACK_CM
    return fold, back


@njit(cache=True)
def _unit(x: FloatArray) -> tuple[FloatArray, float]:  # pragma: no cover - compiled
    n = np.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
    return x / max(n, 1e-9), n


@njit(cache=True)
def _least_move(
    out: FloatArray,
    a: int,
    b: int,
    c: int,
    d: int,
    knee: bool,
    aim_fold: float,
    aim_back: float,
    v_obs: FloatArray,
) -> None:  # pragma: no cover - compiled
    """The least move into the limits: the child turned about the hinge, in the plane of the
    two segments, to the aimed interior angle (its length kept, the child's child carried);
    then a knee still too far back moved forward (+z) onto the aimed distance."""
    fold, back = _deficits(out[a], out[b], out[c], knee)
    if fold > aim_fold:
        u, _ = _unit(out[a] - out[b])
        v = out[c] - out[b]
        lv = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        w = v - (v[0] * u[0] + v[1] * u[1] + v[2] * u[2]) * u
        if np.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) < 1e-6:
            w = v_obs - (v_obs[0] * u[0] + v_obs[1] * u[1] + v_obs[2] * u[2]) * u
        w, nw = _unit(w)
        if nw > 1e-9:
            angle = np.radians(MIN_INTERIOR_DEG - aim_fold)
            child = out[b] + lv * (np.cos(angle) * u + np.sin(angle) * w)
            out[d] += child - out[c]
            out[c] = child
        fold, back = _deficits(out[a], out[b], out[c], knee)
    if knee and back > aim_back:
        out[b, 2] += back - aim_back


@njit(cache=True)
def _limit_angles(
    out: FloatArray, obs: FloatArray, present: NDArray[np.bool_], moved: NDArray[np.bool_]
) -> None:  # pragma: no cover - compiled
    for k in range(HINGE_CHAINS.shape[0]):
        a, b, c, d = HINGE_CHAINS[k, 0], HINGE_CHAINS[k, 1], HINGE_CHAINS[k, 2], HINGE_CHAINS[k, 3]
        if not (present[a] and present[b] and present[c]):
            continue
        knee = _KNEE_HINGE[k]
        fold, back = _deficits(out[a], out[b], out[c], knee)
        if fold <= 0.0 and back <= 0.0:
            continue
        fold_obs, back_obs = _deficits(obs[a], obs[b], obs[c], knee)
        if fold <= max(fold_obs, 0.0) and back <= max(back_obs, 0.0):
            continue  # no worse than the sensor's own frame
        aim_fold = max(fold_obs, -ANGLE_MARGIN_DEG)
        aim_back = max(back_obs, -KNEE_MARGIN_CM)
        _least_move(out, a, b, c, d, knee, aim_fold, aim_back, obs[c] - obs[b])
        moved[k] = True


def legs_crossed(cm: FloatArray, present: NDArray[np.bool_], margin_cm: float) -> int:
    """+1 if the knees and ankles are crossed over the hip line, −1 if clearly not, else 0.

    Crossed: the left knee and ankle are both more than ``margin_cm`` on the right side of the
    right ones, measured along the right-to-left hip direction; clearly not: both more than
    ``margin_cm`` on their own side.

    Parameters
    ----------
    cm : ndarray of shape (20, 3)
        The frame, cm.
    present : ndarray of shape (20,) of bool
    margin_cm : float
    """
    left, right = LEG_PAIRS[:2, 0], LEG_PAIRS[:2, 1]
    hl, hr = _L["HipLeft"], _L["HipRight"]
    if not (present[left].all() and present[right].all() and present[hl] and present[hr]):
        return 0
    axis = cm[hl] - cm[hr]
    axis = axis / max(float(np.linalg.norm(axis)), 1e-6)
    side = (cm[left] - cm[right]) @ axis
    if (side < -margin_cm).all():
        return 1
    if (side > margin_cm).all():
        return -1
    return 0


def legs_sides_cm(cm: FloatArray, present: NDArray[np.bool_]) -> float | None:
    """Mean separation (cm) of the left from the right knee and ankle along the hip line
    (right hip to left hip): positive on their own sides; ``None`` without hips, knees, ankles."""
    if not present[_SIDE_JOINTS].all():
        return None
    return float(_legs_sides(np.ascontiguousarray(cm, dtype=np.float64)))


@njit(cache=True)
def _legs_sides(cm: FloatArray) -> float:  # pragma: no cover - compiled
    hl, hr = _HIP_LEFT, _HIP_RIGHT
    ax = cm[hl, 0] - cm[hr, 0]
    ay = cm[hl, 1] - cm[hr, 1]
    az = cm[hl, 2] - cm[hr, 2]
    n = max(np.sqrt(ax * ax + ay * ay + az * az), 1e-6)
    total = 0.0
    for p in range(2):  # knees, ankles
        a, b = _LEG_PAIRS_C[p, 0], _LEG_PAIRS_C[p, 1]
        total += (
            (cm[a, 0] - cm[b, 0]) * ax + (cm[a, 1] - cm[b, 1]) * ay + (cm[a, 2] - cm[b, 2]) * az
        )
    return total / (2.0 * n)


def legs_jumped(
    cm: FloatArray, present: NDArray[np.bool_], previous: FloatArray, margin_cm: float
) -> bool:
    """Whether the lower legs jumped to each other's places since ``previous`` (both cm).

    The swapped assignment must be nearer than half the kept one, and by more than
    ``margin_cm`` per joint (knees, ankles, feet all present).
    """
    left, right = LEG_PAIRS[:, 0], LEG_PAIRS[:, 1]
    if not (present[left].all() and present[right].all()):
        return False
    keep = np.linalg.norm(cm[left] - previous[left], axis=-1).sum()
    keep += np.linalg.norm(cm[right] - previous[right], axis=-1).sum()
    swap = np.linalg.norm(cm[left] - previous[right], axis=-1).sum()
    swap += np.linalg.norm(cm[right] - previous[left], axis=-1).sum()
    return bool(swap < 0.5 * keep and keep - swap > margin_cm * len(LEG_PAIRS))


def legs_swapped(cm: FloatArray, present: NDArray[np.bool_], margin_cm: float = 4.0) -> bool:
    """The static cue alone: the legs are crossed over the hip line (see :func:`legs_crossed`)."""
    return legs_crossed(cm, present, margin_cm) > 0


def _swap_order() -> NDArray[np.intp]:
    order = np.arange(skeleton.N_JOINTS)
    order[LEG_PAIRS[:, 0]], order[LEG_PAIRS[:, 1]] = LEG_PAIRS[:, 1], LEG_PAIRS[:, 0]
    return order


SWAP_ORDER = _swap_order()
"""Row order that swaps the lower legs of a (20, ...) array (``a[SWAP_ORDER]``)."""
LEG_JOINTS = LEG_PAIRS.ravel()
SWAP_AFFECTED = np.array(sorted([*LEG_JOINTS, _HIP_LEFT, _HIP_RIGHT]), dtype=np.intp)
"""Joints whose prior features a leg swap changes: the legs and their parents, the hips."""
_SWAP_AFFECTED_KEY = tuple(int(j) for j in SWAP_AFFECTED)
_LOG_2PI = float(np.log(2.0 * np.pi))


def leg_prior_loglik(
    mu: FloatArray,
    var: FloatArray,
    states: NDArray[np.integer],
    noise_cm: float,
    outlier_cm: float,
) -> float:
    """Log-likelihood of a frame's lower-leg observations under the spatial prior.

    The observation of each knee, ankle and foot is the truth (residual 0) up to a good
    observation's spread ``noise_cm`` with probability 0.9 if tracked (0.5 otherwise), else up
    to ``outlier_cm``; the prior says the residual is N(μ, σ²) per axis. Scoring one frame as
    observed and with its legs swapped, a prior that has seen swaps (it predicts large
    residuals for a swapped leg set) tells the two apart.

    Parameters
    ----------
    mu, var : ndarray of shape (20, 3)
        The prior's prediction for the frame (cm, cm²).
    states : ndarray of shape (20,)
        Tracking states the prior read.
    noise_cm, outlier_cm : float
    """
    tracked = np.ascontiguousarray(states[LEG_JOINTS] == 2)
    m = np.ascontiguousarray(mu[LEG_JOINTS], dtype=np.float64)
    v = np.ascontiguousarray(var[LEG_JOINTS], dtype=np.float64)
    return float(_leg_prior_loglik(m, v, tracked, float(noise_cm), float(outlier_cm)))


@njit(cache=True)
def _leg_prior_loglik(
    m: FloatArray, v: FloatArray, tracked: NDArray[np.bool_], noise: float, outlier: float
) -> float:  # pragma: no cover - compiled
    total = 0.0
    log_2pi = np.log(2.0 * np.pi)
    for j in range(m.shape[0]):
        good = 0.9 if tracked[j] else 0.5
        lg = 0.0
        lb = 0.0
        for k in range(3):
            gv = v[j, k] + noise * noise
            bv = v[j, k] + outlier * outlier
            lg -= 0.5 * (m[j, k] * m[j, k] / gv + np.log(gv) + log_2pi)
            lb -= 0.5 * (m[j, k] * m[j, k] / bv + np.log(bv) + log_2pi)
        a = np.log(good) + lg
        b = np.log(1.0 - good) + lb
        top = max(a, b)
        total += top + np.log(np.exp(a - top) + np.exp(b - top))
    return total


def leg_step_loglik(
    cm: FloatArray, previous: FloatArray, step_cm: float, outlier_cm: float = 30.0
) -> FloatArray:
    """Log-likelihood of the legs' move since the previous raw frame, kept or crossed, (2,).

    ``cm`` (20, 3) the frame and ``previous`` (6, 3) the previous frame's :data:`LEG_JOINTS`
    (both raw, cm). Entry 0: each joint moved from its own previous place (the sensor kept its
    left/right assignment); entry 1: from the other leg's (the assignment flipped). Each joint's
    move is N(0, step_cm²) per axis with probability 0.9, else N(0, outlier_cm²).
    """
    now = np.ascontiguousarray(cm[LEG_JOINTS], dtype=np.float64)
    prev = np.ascontiguousarray(previous, dtype=np.float64)
    return np.asarray(_leg_step_loglik(now, prev, float(step_cm), float(outlier_cm)))


@njit(cache=True)
def _leg_step_loglik(
    now: FloatArray, prev: FloatArray, step: float, outlier: float
) -> FloatArray:  # pragma: no cover - compiled
    out = np.zeros(2)
    norm_near = np.log(0.9) - 3.0 * np.log(step) - 1.5 * np.log(2.0 * np.pi)
    norm_far = np.log(0.1) - 3.0 * np.log(outlier) - 1.5 * np.log(2.0 * np.pi)
    for flip in range(2):
        for j in range(now.shape[0]):
            other = j ^ 1 if flip else j  # LEG_JOINTS pairs (left, right) side by side
            d2 = 0.0
            for k in range(3):
                d = now[j, k] - prev[other, k]
                d2 += d * d
            a = norm_near - 0.5 * d2 / (step * step)
            b = norm_far - 0.5 * d2 / (outlier * outlier)
            top = max(a, b)
            out[flip] += top + np.log(np.exp(a - top) + np.exp(b - top))
    return out


class LegSwapFilter:
    """Forward filter of a two-state hidden Markov model: are the sensor's legs swapped?

    State 0: the legs as observed; 1: the sensor swapped left and right knees, ankles and feet.
    Each frame brings a log-likelihood per state (``unary``: the spatial prior's score of the
    frame under each hypothesis plus the prior log-odds) and, when the previous frame had legs,
    the log-likelihood of the raw legs' move with the assignment kept or flipped (``step``): a
    flip of the raw assignment between frames is a change of state. The state changes with
    probability ``switch_prob`` per frame.
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.log_alpha = np.array([0.0, np.log(0.1)])
        self.log_alpha -= np.logaddexp(*self.log_alpha)

    def step(self, unary: FloatArray, step: FloatArray | None, switch_prob: float) -> float:
        """Advance one frame; returns the posterior probability of the swapped state."""
        p = min(max(float(switch_prob), 1e-9), 0.5)
        stay, move = math.log1p(-p), math.log(p)
        kept = 0.0 if step is None else float(step[0])
        flip = 0.0 if step is None else float(step[1])
        a0, a1 = float(self.log_alpha[0]), float(self.log_alpha[1])
        # to state 0: from 0 (kept assignment) or from 1 (the raw assignment flipped)
        new0 = float(unary[0]) + _logaddexp(a0 + stay + kept, a1 + move + flip)
        new1 = float(unary[1]) + _logaddexp(a1 + stay + kept, a0 + move + flip)
        norm = _logaddexp(new0, new1)
        self.log_alpha = np.array([new0 - norm, new1 - norm])
        return math.exp(new1 - norm)


def _logaddexp(a: float, b: float) -> float:
    top = max(a, b)
    return top + math.log(math.exp(a - top) + math.exp(b - top))


CONFIDENCE_SD_CM = 3.0
"""The prior's predictive sd (cm) at which a joint the sensor did not vouch for gets half of
the prior's share of the confidence."""


def joint_confidence(reliability: FloatArray, prior_sd_cm: FloatArray | None) -> FloatArray:
    """Confidence of each corrected joint in [0, 1], shape (20,).

    ``c = r + (1 − r) · 1 / (1 + sd / CONFIDENCE_SD_CM)``: a reliable observation (r near 1)
    is trusted as it is; the rest of the trust comes from how sure the spatial prior is (its
    predictive sd over the three axes, root mean square, cm). Without the spatial term it is
    ``r``. ``reliability`` is in [0, 1] (0 for missing joints).

    Parameters
    ----------
    reliability : ndarray of shape (20,)
    prior_sd_cm : ndarray of shape (20,), optional
    """
    if prior_sd_cm is None:
        return np.asarray(reliability, dtype=np.float64)
    # Few numpy calls: this runs on every frame of a stream.
    return np.asarray(reliability + (1.0 - reliability) / (1.0 + prior_sd_cm / CONFIDENCE_SD_CM))


def inlier_probability(
    reliability: FloatArray, mu: FloatArray, var: FloatArray, noise_cm: float, outlier_cm: float
) -> FloatArray:
    """Posterior probability that each joint's observation is good, shape (20,).

    The observation is good (off by the sensor's noise, sd ``noise_cm`` per axis) with prior
    probability ``reliability``, otherwise off by a broad error (sd ``outlier_cm``). The spatial
    prior says the residual truth − observation is N(μ, σ²) per axis, so the observed residual
    0 has likelihood N(0; μ, σ² + s²) under each hypothesis (s the noise or outlier sd); Bayes
    gives the probability of *good*.
    """
    r = np.clip(reliability, 0.0, 1.0)
    good_var = var + noise_cm**2
    bad_var = var + outlier_cm**2
    log_good = -0.5 * (mu * mu / good_var + np.log(good_var)).sum(axis=1)
    log_bad = -0.5 * (mu * mu / bad_var + np.log(bad_var)).sum(axis=1)
    diff = np.clip(log_bad - log_good, -50.0, 50.0)
    odds = np.where(r > 0, (1.0 - r) / np.maximum(r, 1e-12), np.inf) * np.exp(diff)
    return np.asarray(np.where(r > 0, 1.0 / (1.0 + odds), 0.0))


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


@dataclass(frozen=True)
class _Prepared:
    """One frame taken into the body frame under the chosen leg hypothesis."""

    cm: FloatArray
    missing: NDArray[np.bool_]
    states: NDArray[np.integer]
    filled: FloatArray
    body: FloatArray
    yaw: FloatArray
    root: FloatArray
    x_n: FloatArray
    mu: FloatArray
    var: FloatArray
    seen: NDArray[np.integer]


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
        self._swap_filter = LegSwapFilter()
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
        self._prior_sd: FloatArray | None = None
        self._raw_prev: tuple[FloatArray, NDArray[np.bool_]] | None = None
        self._swapped = False
        self._swap_filter.reset()
        self._swap_prev: tuple[FloatArray, float] | None = None
        self.swap_probability = 0.0

    def _legs_state(
        self, cm: FloatArray, present: NDArray[np.bool_], states: NDArray[np.integer]
    ) -> bool:
        """Track whether the sensor's legs are swapped: a raw-to-raw jump toggles the state,
        legs crossed over the hip line set it, clearly uncrossed ones under a tracked hip line
        clear it."""
        margin = self.settings.swap_margin_cm
        raw_prev = self._raw_prev
        if raw_prev is not None and legs_jumped(cm, present & raw_prev[1], raw_prev[0], margin):
            self._swapped = not self._swapped
        if present[LEG_PAIRS].all():
            self._raw_prev = (cm.copy(), present.copy())
        crossed = legs_crossed(cm, present, margin)
        if crossed > 0:
            self._swapped = True
        elif crossed < 0 and (states[_L["HipLeft"]] == 2) & (states[_L["HipRight"]] == 2):
            self._swapped = False
        return self._swapped

    def _restart_motion(self) -> None:
        self._history = []
        self._reliability.forget_motion()
        self._swap_prev = None

    def _legs_evidence(
        self,
        cm: FloatArray,
        missing: NDArray[np.bool_],
        states: NDArray[np.integer],
        timestamp: float,
    ) -> tuple[bool, _Prepared]:
        """Decide by evidence whether the sensor swapped the legs (:class:`LegSwapFilter`).

        While the body is turned from the sensor both hypotheses are taken into the body frame
        (the swap moves no hip or shoulder, so the facing and root are shared) and scored by
        the spatial prior (:func:`leg_prior_loglik`); facing it, only the frontal log-odds
        speak against a swap. The raw legs' move since the previous frame
        (:func:`leg_step_loglik`) links the frames. Returns the decision and the chosen
        hypothesis's frame, prepared as the correction needs it (its prior prediction is
        reused).
        """
        st = self.settings
        observed = self._hypothesis(cm, missing, states, None)
        legs = not missing[LEG_JOINTS].any()
        view = sensor_direction(observed.yaw, observed.root)
        turned = float(view[0, 1]) < math.cos(math.radians(st.swap_turned_deg))
        unary = np.zeros(2)
        swapped: _Prepared | None = None
        if legs and turned:
            swapped = self._hypothesis(cm, missing, states, observed)
            spread = (st.swap_noise_cm, self.weights.outlier_cm)
            unary = st.swap_prior_weight * np.array(
                [leg_prior_loglik(h.mu[0], h.var[0], h.seen, *spread) for h in (observed, swapped)]
            )
        if legs and st.swap_sides_nats > 0:
            sides = legs_sides_cm(cm, ~missing)
            if sides is not None:
                margin = st.swap_margin_cm
                unary[1] -= st.swap_sides_nats * min(max(sides / margin - 1.0, 0.0), 1.0)
        if not turned:
            unary[1] -= st.swap_frontal_nats
        step = None
        prev = self._swap_prev
        rate = 1.0
        if prev is not None and legs:
            rate = min(max((timestamp - prev[1]) * 30.0, 0.5), 8.0)
            step = leg_step_loglik(cm, prev[0], st.swap_step_cm * rate)
        if legs:
            self._swap_prev = (cm[LEG_JOINTS].copy(), timestamp)
        switch = 1.0 - (1.0 - st.swap_switch_prob) ** rate
        self.swap_probability = self._swap_filter.step(unary, step, switch)
        if self.swap_probability <= 0.5:
            return False, observed
        if swapped is None:
            swapped = self._hypothesis(cm, missing, states, observed)
        return True, swapped

    def _hypothesis(
        self,
        cm: FloatArray,
        missing: NDArray[np.bool_],
        states: NDArray[np.integer],
        observed: _Prepared | None,
    ) -> _Prepared:
        """The frame as observed (``observed=None``) or with its legs swapped, in the body
        frame with the prior's prediction.

        The swapped frame reuses the observed one: the same facing and root, the body frame
        permuted, and the prior predicted again only for the joints whose features the swap
        changes (:data:`SWAP_AFFECTED`). Not when a missing root follows the present joints'
        motion, which the swap permutes, nor with a leg joint missing (carried from the
        previous output in its own place).
        """
        if observed is None:
            filled = fill_missing(cm, missing, self._last_out_cm)
            body, yaw, root = to_body(filled[None])
            seen = prior_states(np.where(missing, 0, states), missing)
            x_n = retarget(body)
            mu, var = self.prior.predict(features(x_n, seen[None], sensor_direction(yaw, root)))
            return _Prepared(cm, missing, states, filled, body, yaw, root, x_n, mu, var, seen)
        c, m, k = cm[SWAP_ORDER], missing[SWAP_ORDER], states[SWAP_ORDER]
        rooted = not (missing[skeleton.ROOT] and self._last_out_cm is not None)
        if not rooted or missing[LEG_JOINTS].any():
            return self._hypothesis(c, m, k, None)
        body = observed.body[:, SWAP_ORDER]
        seen_swapped: NDArray[np.integer] = observed.seen[SWAP_ORDER]
        x_n = retarget(body)
        view = sensor_direction(observed.yaw, observed.root)
        x = features(x_n, seen_swapped[None], view)
        part_mu, part_var = self.prior.predict_joints(x[:, SWAP_AFFECTED], _SWAP_AFFECTED_KEY)
        mu, var = observed.mu.copy(), observed.var.copy()
        mu[:, SWAP_AFFECTED], var[:, SWAP_AFFECTED] = part_mu, part_var
        filled = observed.filled[SWAP_ORDER]
        return _Prepared(
            c, m, k, filled, body, observed.yaw, observed.root, x_n, mu, var, seen_swapped
        )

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
                return CorrectedFrame(passed, every, zeros, "empty", timestamp, zeros)
            held = self._last_out_cm / CM_PER_M
            return CorrectedFrame(held, every, zeros, "held", timestamp, zeros)

        present = ~missing
        cm = np.where(present[:, None], np.nan_to_num(pos) * CM_PER_M, 0.0)
        unswapped = False
        prepared: _Prepared | None = None
        if self.settings.unswap_legs and self.settings.leg_swap_method == "heuristic":
            unswapped = self._legs_state(cm, present, states)
            if unswapped:
                cm, missing, states = cm[SWAP_ORDER], missing[SWAP_ORDER], states[SWAP_ORDER]
                present = ~missing
        elif self.settings.unswap_legs:
            unswapped, prepared = self._legs_evidence(cm, missing, states, timestamp)
            cm, missing, states = prepared.cm, prepared.missing, prepared.states
            present = ~missing
        if prepared is None:
            filled = fill_missing(cm, missing, self._last_out_cm)
        else:
            filled = prepared.filled
        reference = self._lengths.reference()
        r = self._reliability(filled, present, states, timestamp, reference)
        tracked = present & (states == 2)
        steady = present & (r >= self.settings.length_min_reliability)
        both = steady[CHILD_IDX] & steady[PARENT_IDX]
        sure = tracked[CHILD_IDX] & tracked[PARENT_IDX]
        weight = np.where(sure, 1.0, np.where(both, self.settings.inferred_length_weight, 0.0))
        self._lengths.update(bone_lengths(filled[None])[0], weight)
        self._length_weight = weight

        if prepared is None:
            body, yaw, root = to_body(filled[None])
            x_n = retarget(body)
        else:
            body, yaw, root, x_n = prepared.body, prepared.yaw, prepared.root, prepared.x_n
        states = np.where(missing, 0, states)
        if self._prev_states is not None:
            back = (states == 2) & (self._prev_states < 2)
            self._since_seen = np.where(back, 0, self._since_seen + 1)
        self._prev_states = states
        self._inlier: FloatArray | None = None
        predicted = None if prepared is None else (prepared.mu, prepared.var)
        y = self._residual(
            body, x_n, prior_states(states, missing), yaw, root, r, timestamp, predicted
        )
        m_b = body + y
        if self.settings.length_iterations > 0:
            target = self._lengths
            if self.settings.lengths_from_output:
                self._out_lengths.update(bone_lengths(m_b)[0], self._length_weight)
                target = self._out_lengths
            # With the mixture data term a joint's trust is the probability that its
            # observation is good; the thesis's form uses the reliability.
            trust = r if self._inlier is None else self._inlier
            m_b = project_lengths(
                m_b,
                target.lengths(),
                1.0 - trust,
                self.settings.length_iterations,
                self.settings.length_mobility_floor,
            )
        if self.settings.angles_from_input:
            limit_angles(m_b[0], body[0], present)
        out_cm = self._do_no_harm(from_body(m_b, yaw, root)[0], cm, present, states, r)
        self._history.append((out_cm, timestamp))
        del self._history[:-2]
        self._last_out_cm = out_cm
        self._last_time = timestamp
        reconstructed = missing | (r < self.settings.reliable)
        confidence = joint_confidence(r * present, self._prior_sd)
        return CorrectedFrame(
            out_cm / CM_PER_M, reconstructed, r, "corrected", timestamp, confidence, unswapped
        )

    def _do_no_harm(
        self,
        out_cm: FloatArray,
        cm: FloatArray,
        present: NDArray[np.bool_],
        states: NDArray[np.integer],
        r: FloatArray,
    ) -> FloatArray:
        """The floor rule and the cap on well-tracked joints' moves, on a camera-space frame."""
        if self.settings.floor_from_input and present[FEET].any():
            lowest = float(cm[FEET[present[FEET]], 1].min())
            out_cm[FEET, 1] = np.maximum(out_cm[FEET, 1], lowest)
        if self.settings.max_move_tracked_cm is not None:
            well = present & (states == 2) & (r >= self.settings.well_tracked)
            move = out_cm - cm
            size = np.sqrt(np.einsum("jk,jk->j", move, move))
            cap = self.settings.max_move_tracked_cm
            shrink = np.where(well & (size > cap), cap / np.maximum(size, 1e-9), 1.0)
            out_cm = cm + move * shrink[:, None]
        return out_cm

    def _residual(
        self,
        body: FloatArray,
        x_n: FloatArray,
        states: NDArray[np.integer],
        yaw: FloatArray,
        root: FloatArray,
        r: FloatArray,
        timestamp: float,
        predicted: tuple[FloatArray, FloatArray] | None = None,
    ) -> FloatArray:
        w = self.weights
        st = self.settings
        num = np.zeros((1, skeleton.N_JOINTS, 3))
        den = np.zeros((1, skeleton.N_JOINTS, 3))
        mu = var = None
        if w.spatial > 0:
            if predicted is None:
                view = sensor_direction(yaw, root)
                mu, var = self.prior.predict(features(x_n, states[None], view))
            else:
                mu, var = predicted
            self._prior_sd = np.sqrt(var[0].mean(axis=1))  # rms over the axes, cm
            a = w.spatial / (2.0 * np.maximum(var, 1e-6))
            num += a * mu
            den += a
        if w.reliability > 0:
            if w.data_term == "mixture" and mu is not None and var is not None:
                prior_r = r
                if st.tracked_prior_floor > 0:
                    # A tracked joint another cue vetoed: let the prior's agreement decide.
                    prior_r = np.where(states == 2, np.maximum(r, st.tracked_prior_floor), r)
                share = inlier_probability(
                    prior_r, mu[0], var[0], w.reliability_unit_cm, w.outlier_cm
                )
                self._inlier = share
            else:
                share = r**2
            den += (w.reliability / w.reliability_unit_cm**2) * share[None, :, None]
        if w.temporal > 0 and len(self._history) == 2:
            (m2, t2), (m1, t1) = self._history
            step, prev_step = timestamp - t1, t1 - t2
            ratio = step / prev_step if prev_step > 1e-9 else 1.0
            ratio = float(np.clip(ratio, 0.0, st.extrapolation_limit))
            target_world = m1 + ratio * (m1 - m2)
            target = rotate_yaw((target_world - root[:, None, :]), -yaw)
            b = np.full((1, skeleton.N_JOINTS, 1), w.temporal / w.temporal_unit_cm**2)
            if st.reacquire_frames > 0:
                # A joint just re-acquired by the sensor: its history is a reconstruction, and
                # constant velocity from it to the observation does not hold at first.
                b[0, :, 0] *= reacquire_gain(
                    self._since_seen, st.reacquire_frames, st.reacquire_ramp
                )
            num += b * (target - body)
            den += b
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
        conf = np.zeros((n, skeleton.N_JOINTS))
        unswapped = np.zeros(n, dtype=bool)
        status: list[str] = []
        for t in range(n):
            frame = self.correct_frame(
                positions[t], None if tracking is None else tracking[t], float(timestamps[t])
            )
            out[t], rec[t], rel[t] = frame.positions, frame.reconstructed, frame.reliability
            if frame.confidence is not None:
                conf[t] = frame.confidence
            unswapped[t] = frame.legs_unswapped
            status.append(frame.status)
            if progress is not None and (t % 256 == 0 or t == n - 1):
                progress(t + 1, n)
        stamps = np.asarray(timestamps, dtype=np.float64)
        return CorrectedSequence(out, rec, rel, status, stamps, conf, unswapped)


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
    confidence : ndarray of shape (n_frames, 20), optional
        :func:`joint_confidence` of every joint (0 in held and empty frames).
    legs_unswapped : ndarray of shape (n_frames,) of bool, optional
        Frames whose input legs were found swapped and swapped back.
    """

    positions: FloatArray
    reconstructed: NDArray[np.bool_]
    reliability: FloatArray
    status: list[str]
    timestamps: FloatArray
    confidence: FloatArray | None = None
    legs_unswapped: NDArray[np.bool_] | None = None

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
