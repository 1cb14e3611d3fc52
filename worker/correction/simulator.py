"""A Kinect v1 capture simulator: what a sensor at a given position reports for a clean clip.

No public paired Kinect + optical recordings exist in ``../shared/data``, so training and
evaluation pairs are simulated from clean mocap. Steps, per frame (camera space, metres):

1. **Placement.** The clip is turned so that its initial facing points at the sensor, rotated by
   the camera's ``azimuth_deg``, and its first root position is put ``distance_m`` in front of
   the sensor, whose lens is ``height_m`` above the floor (y = 0 of the clip).
2. **Body scale and bone lengths.** The whole body is scaled by a per-recording factor; each bone
   then gets a fixed per-recording bias and an AR(1) fluctuation of its length (the Kinect
   skeleton "breathes"). Optionally (``definition_offsets`` > 0, off by default) the centre,
   hip and shoulder joints are moved by :data:`DEFINITION_OFFSETS_CM`, the systematic
   difference between Kinect v1's joint centres (measured on MSR Action3D) and the optical
   skeleton's.
3. **Self-occlusion.** Each bone is a capsule (torso, head, limbs, with radii of a slim adult).
   A joint is *occluded* when the ray from the sensor to it passes through a capsule that does
   not end at the joint, in front of it. Occluded joints are reported *inferred* and drift
   (first-order, rate ``drift_rate`` per frame) toward a wrong but plausible place: onto the
   front surface of the occluder along the ray and partly toward the torso, the way Kinect v1
   folds hidden arms into the body; a random offset per occlusion episode varies the drift.
4. **Spurious inferred states.** Visible joints are also reported inferred in Markov episodes
   with a per-joint rate (MSR Action3D reports the hip centre, spine, shoulder centre and feet as
   inferred most of the time although they sit in plausible places).
5. **Jitter.** AR(1) noise whose standard deviation grows with depth (``σ(z) = σ₀ (1 + (z/z₀)²)``,
   twice as large along z), mostly common to the whole body plus a per-joint part.
6. **Dropouts.** Joints go *not tracked* (reported at 0, 0, 0) in short Markov episodes, and
   whole frames are lost (all joints zero, state 0) in longer ones.

The statistics of the result are measured by :mod:`worker.correction.stats` exactly as on the
real MSR Action3D recordings (``mocap eval correction`` reports both side by side).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from motion import skeleton
from motion.clip import FloatArray
from worker.correction.frames import (
    CHILD_IDX,
    CM_PER_M,
    bone_lengths,
    facing_yaw,
    rotate_yaw,
    with_lengths,
)

_I = skeleton.INDEX

# (joint a, joint b, radius m): the body as capsules; a == b is a sphere.
CAPSULES: tuple[tuple[int, int, float], ...] = (
    (_I["HipCenter"], _I["Spine"], 0.13),
    (_I["Spine"], _I["ShoulderCenter"], 0.14),
    (_I["ShoulderCenter"], _I["Head"], 0.06),
    (_I["Head"], _I["Head"], 0.10),
    (_I["ShoulderCenter"], _I["ShoulderLeft"], 0.07),
    (_I["ShoulderCenter"], _I["ShoulderRight"], 0.07),
    (_I["ShoulderLeft"], _I["HipLeft"], 0.07),
    (_I["ShoulderRight"], _I["HipRight"], 0.07),
    (_I["HipCenter"], _I["HipLeft"], 0.09),
    (_I["HipCenter"], _I["HipRight"], 0.09),
    (_I["ShoulderLeft"], _I["ElbowLeft"], 0.05),
    (_I["ElbowLeft"], _I["WristLeft"], 0.04),
    (_I["WristLeft"], _I["HandLeft"], 0.04),
    (_I["ShoulderRight"], _I["ElbowRight"], 0.05),
    (_I["ElbowRight"], _I["WristRight"], 0.04),
    (_I["WristRight"], _I["HandRight"], 0.04),
    (_I["HipLeft"], _I["KneeLeft"], 0.08),
    (_I["KneeLeft"], _I["AnkleLeft"], 0.06),
    (_I["AnkleLeft"], _I["FootLeft"], 0.04),
    (_I["HipRight"], _I["KneeRight"], 0.08),
    (_I["KneeRight"], _I["AnkleRight"], 0.06),
    (_I["AnkleRight"], _I["FootRight"], 0.04),
)
_CAP_A = np.array([c[0] for c in CAPSULES])
_CAP_B = np.array([c[1] for c in CAPSULES])
_CAP_R = np.array([c[2] for c in CAPSULES])
_CAP_INCIDENT = (_CAP_A[None, :] == np.arange(skeleton.N_JOINTS)[:, None]) | (
    _CAP_B[None, :] == np.arange(skeleton.N_JOINTS)[:, None]
)
DEFINITION_OFFSETS_CM: dict[str, tuple[float, float, float]] = {
    "HipCenter": (0.0, -3.1, -11.8),
    "Spine": (0.0, 15.7, -8.8),
    "ShoulderCenter": (0.0, -0.6, 6.7),
    "HipLeft": (7.8, 0.0, 0.0),
    "HipRight": (-7.8, 0.0, 0.0),
    "ShoulderLeft": (1.4, 0.0, 0.0),
    "ShoulderRight": (-1.4, 0.0, 0.0),
}
"""Where Kinect v1 puts a joint relative to the optical skeleton's joint, in the body frame (cm).

Measured as the difference of medians between MSR Action3D (all 567 recordings, frames with
every joint present) and the Bandai-Namco training clips, each in its own body frame (x left,
y up, z forward): the hip centre relative to the hips' midpoint (MSR 12.1 cm behind it, Bandai
0.3 cm), the shoulder centre relative to the shoulders' midpoint (MSR 10.5 cm in front, Bandai
3.8 cm), the spine along and off the line from the hips' to the shoulders' midpoint (MSR 0.64 of
the way up and 10.0 cm behind it, Bandai 0.28 and 0.5 cm), half the hip width (MSR 17.2 cm,
Bandai 9.5 cm) and half the shoulder width (17.9 against 16.5 cm). Left and right are mirrored,
and the tiny sideways parts of the centre joints are set to 0. See docs/correction.md.
"""


def definition_offsets(scale: float = 1.0) -> FloatArray:
    """:data:`DEFINITION_OFFSETS_CM` as an array of shape (20, 3), times ``scale`` (cm)."""
    out = np.zeros((skeleton.N_JOINTS, 3))
    for name, offset in DEFINITION_OFFSETS_CM.items():
        out[_I[name]] = offset
    return out * scale


_ARM = {_I[n] for n in skeleton.JOINTS if n.startswith(("Elbow", "Wrist", "Hand"))}
_SNAP_TO = np.array([max(p, 0) for p in skeleton.PARENTS], dtype=np.intp)
LIMBS: tuple[tuple[int, ...], ...] = tuple(
    tuple(_I[f"{part}{side}"] for part in parts)
    for side in ("Left", "Right")
    for parts in (("Elbow", "Wrist", "Hand"), ("Knee", "Ankle", "Foot"))
)
"""The joints a whole-limb dropout loses together: forearm chains and lower legs."""

# Share of frames in which MSR Action3D reports each joint "inferred" (confidence 0), measured by
# ``mocap eval correction`` on all 567 recordings; used as the spurious-inferred rate.
MSR_INFERRED: tuple[float, ...] = (
    0.94, 0.97, 0.87, 0.02, 0.04, 0.02, 0.02, 0.07, 0.06, 0.03,
    0.03, 0.09, 0.16, 0.01, 0.02, 0.89, 0.05, 0.01, 0.02, 0.85,
)  # fmt: skip


@dataclass(frozen=True)
class Camera:
    """Where the virtual sensor stands relative to the performer's start.

    Attributes
    ----------
    distance_m : float
        From the lens to the performer's first root position, horizontally.
    height_m : float
        Lens height above the floor.
    azimuth_deg : float
        The performer's initial facing relative to facing the sensor (0: frontal).
    """

    distance_m: float = 2.5
    height_m: float = 0.8
    azimuth_deg: float = 0.0

    def label(self) -> str:
        return f"d{self.distance_m:g}_h{self.height_m:g}_az{self.azimuth_deg:g}"


@dataclass(frozen=True)
class SimulatorConfig:
    """Parameters of the simulator (defaults calibrated against MSR Action3D, see docs)."""

    body_scale_range: tuple[float, float] = (0.92, 1.08)
    bone_bias: float = 0.015
    bone_fluctuation: float = 0.008
    bone_fluctuation_rho: float = 0.9
    jitter_common_cm: float = 0.25
    jitter_joint_cm: float = 0.1
    jitter_depth_m: float = 3.0
    jitter_rho: float = 0.5
    occlusion_margin_m: float = 0.03
    drift_rate: float = 0.25
    fold_arm: float = 0.35
    fold_leg: float = 0.1
    drift_offset_cm: float = 4.0
    spurious_inferred: tuple[float, ...] = MSR_INFERRED
    spurious_episode_frames: float = 20.0
    spurious_jitter_gain: float = 1.5
    dropout_rate: float = 0.002
    dropout_episode_frames: float = 5.0
    zero_frame_rate: float = 0.01
    zero_episode_frames: float = 15.0
    definition_offsets: float = 0.0
    seed_offset: int = field(default=0)
    occlusion_model: str = "capsules"
    """``"capsules"`` (rays against body capsules) or ``"silhouette"`` (a rendered depth image,
    :mod:`worker.correction.noise.silhouette`)."""
    inferred_mode: str = "drift"
    """What a hidden joint does: ``"drift"`` onto the occluder and the torso, ``"freeze"`` at
    its last seen place, ``"snap"`` onto its parent joint."""
    dropout_mode: str = "single"
    """``"single"`` joints in short episodes, ``"bursty"`` (a bad-tracking state with many
    dropouts), ``"limb"`` (a whole arm or leg at once)."""
    jitter_model: str = "ar1"
    """``"ar1"`` (the base model), ``"msr"`` or ``"utkinect"`` (measured spectra,
    :mod:`worker.correction.noise.jitter`)."""

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class SimulatedRecording:
    """A simulated capture and its ground truth, both in camera space (metres).

    Attributes
    ----------
    kinect : ndarray of shape (n_frames, 20, 3)
        What the sensor reports (zeros where not tracked).
    tracking : ndarray of shape (n_frames, 20) of int8
    truth : ndarray of shape (n_frames, 20, 3)
        The clean clip at the same placement.
    occluded : ndarray of shape (n_frames, 20) of bool
        Joints hidden by the body from the sensor's viewpoint.
    timestamps : ndarray of shape (n_frames,)
    fps : float
    name : str
    swapped : ndarray of shape (n_frames,) of bool, optional
    noise : dict, optional
    """

    kinect: FloatArray
    tracking: NDArray[np.int8]
    truth: FloatArray
    occluded: NDArray[np.bool_]
    timestamps: FloatArray
    fps: float
    name: str = ""
    swapped: NDArray[np.bool_] | None = None
    """Frames in which the sensor swapped the left and right legs, shape (n_frames,)."""
    noise: dict[str, str] | None = None
    """The noise family of each axis this pair was simulated with
    (:mod:`worker.correction.noise.families`)."""

    @property
    def n_frames(self) -> int:
        return int(self.kinect.shape[0])


def place(clean_cm: FloatArray, camera: Camera, fps: float) -> FloatArray:
    """Clean world positions (Y-up cm, floor at y = 0) in the camera space of ``camera`` (m)."""
    head = clean_cm[: max(1, round(0.5 * fps))]
    yaw = facing_yaw(head)
    yaw0 = float(np.arctan2(np.sin(yaw).mean(), np.cos(yaw).mean()))
    # Facing -Z (towards the sensor) is yaw pi.
    turn = np.pi + np.deg2rad(camera.azimuth_deg) - yaw0
    root0 = clean_cm[0, skeleton.ROOT].copy()
    root0[1] = 0.0
    centred = clean_cm - root0
    turned = rotate_yaw(centred, np.full(clean_cm.shape[0], turn))
    out = turned / CM_PER_M
    out[..., 1] -= camera.height_m
    out[..., 2] += camera.distance_m
    return np.asarray(out, dtype=np.float64)


def _segment_distances(points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Closest approach of the rays sensor→joint to every capsule axis.

    Returns
    -------
    dist : ndarray of shape (n_frames, 20, n_capsules)
    s : ndarray of shape (n_frames, 20, n_capsules)
        Where along the ray (0 at the sensor, 1 at the joint) the closest approach is.
    """
    d1 = points[:, :, None, :]
    a = points[:, None, _CAP_A, :]
    d2 = points[:, None, _CAP_B, :] - a
    r = -a
    aa = np.sum(d1 * d1, axis=-1)
    e = np.sum(d2 * d2, axis=-1)
    f = np.sum(d2 * r, axis=-1)
    c = np.sum(d1 * r, axis=-1)
    b = np.sum(d1 * d2, axis=-1)
    denom = aa * e - b * b
    eps = 1e-12
    safe_e = np.where(e > eps, e, 1.0)
    s = np.where(denom > eps, np.clip((b * f - c * e) / np.where(denom > eps, denom, 1.0), 0, 1), 0)
    t = (b * s + f) / safe_e
    s = np.where(t < 0, np.clip(-c / aa, 0, 1), np.where(t > 1, np.clip((b - c) / aa, 0, 1), s))
    t = np.clip(t, 0, 1)
    point_case = e <= eps
    s = np.where(point_case, np.clip(-c / aa, 0, 1), s)
    t = np.where(point_case, 0.0, t)
    gap = s[..., None] * d1 - (a + t[..., None] * d2)
    return np.asarray(np.linalg.norm(gap, axis=-1)), np.asarray(s)


def _inside_capsules(points: FloatArray) -> NDArray[np.bool_]:
    """Whether each joint lies inside each capsule (a capsule never hides a joint it holds)."""
    a = points[:, _CAP_A][:, None]
    d = points[:, _CAP_B][:, None] - a
    rel = points[:, :, None, :] - a
    e = np.maximum(np.sum(d * d, axis=-1), 1e-12)
    t = np.clip(np.sum(rel * d, axis=-1) / e, 0.0, 1.0)
    gap = np.linalg.norm(rel - t[..., None] * d, axis=-1)
    return np.asarray(gap < _CAP_R, dtype=np.bool_)


def occlusion(points: FloatArray, margin_m: float = 0.03) -> tuple[NDArray[np.bool_], FloatArray]:
    """Which joints the body hides from the sensor, and where the occluding surface is.

    Parameters
    ----------
    points : ndarray of shape (n_frames, 20, 3)
        Camera space, metres.
    margin_m : float
        The occluder must be at least this much nearer than the joint.

    Returns
    -------
    occluded : ndarray of shape (n_frames, 20) of bool
    surface : ndarray of shape (n_frames, 20, 3)
        For occluded joints, the point where the ray meets the nearest occluder's front surface
        (the joint itself elsewhere).
    """
    dist, s = _segment_distances(points)
    depth = np.linalg.norm(points, axis=-1)
    limit = 1.0 - margin_m / np.maximum(depth, 1e-9)
    inside = _inside_capsules(points)
    hit = (dist < _CAP_R) & (s < limit[..., None]) & ~_CAP_INCIDENT[None] & ~inside
    s_hit = np.where(hit, s, np.inf)
    nearest = np.argmin(s_hit, axis=-1)
    occluded = np.isfinite(np.take_along_axis(s_hit, nearest[..., None], axis=-1)[..., 0])
    s_near = np.take_along_axis(s, nearest[..., None], axis=-1)[..., 0]
    s_front = np.clip(s_near - _CAP_R[nearest] / np.maximum(depth, 1e-9), 0.0, 1.0)
    surface = np.where(occluded[..., None], points * s_front[..., None], points)
    return np.asarray(occluded, dtype=np.bool_), np.asarray(surface)


def _markov(
    rng: np.random.Generator, shape: tuple[int, int], rate: FloatArray, mean_len: float
) -> NDArray[np.bool_]:
    """Two-state episodes with stationary share ``rate`` and mean episode length ``mean_len``."""
    rate = np.clip(np.broadcast_to(rate, shape[1:]), 0.0, 0.999)
    p_end = 1.0 / max(mean_len, 1.0)
    p_start = np.where(rate > 0, rate * p_end / np.maximum(1.0 - rate, 1e-9), 0.0)
    p_start = np.clip(p_start, 0.0, 1.0)
    on = np.zeros(shape, dtype=bool)
    state = rng.random(shape[1:]) < rate
    draws = rng.random(shape)
    for t in range(shape[0]):
        state = np.where(state, draws[t] >= p_end, draws[t] < p_start)
        on[t] = state
    return on


def _ar1(rng: np.random.Generator, shape: tuple[int, ...], rho: float) -> FloatArray:
    """Unit-variance AR(1) series along the first axis."""
    noise = rng.standard_normal(shape)
    out = np.empty(shape)
    out[0] = noise[0]
    gain = np.sqrt(max(1.0 - rho * rho, 0.0))
    for t in range(1, shape[0]):
        out[t] = rho * out[t - 1] + gain * noise[t]
    return out


def simulate(
    clean_cm: FloatArray,
    *,
    fps: float,
    camera: Camera,
    config: SimulatorConfig | None = None,
    seed: int = 0,
    name: str = "",
) -> SimulatedRecording:
    """Simulate a Kinect v1 capture of a clean clip.

    Parameters
    ----------
    clean_cm : ndarray of shape (n_frames, 20, 3)
        Common-skeleton joints in Y-up centimetres, floor at y = 0 (e.g.
        ``NormalisedMotion.world_positions`` lifted by the root height).
    fps : float
    camera : Camera
    config : SimulatorConfig, optional
    seed : int
        Everything random is drawn from ``numpy.random.default_rng(seed)``.
    name : str

    Returns
    -------
    SimulatedRecording
    """
    cfg = config or SimulatorConfig()
    rng = np.random.default_rng(seed + cfg.seed_offset)
    n = clean_cm.shape[0]
    n_j = skeleton.N_JOINTS
    scale = rng.uniform(*cfg.body_scale_range)
    truth_cm = clean_cm * scale
    truth = place(truth_cm, camera, fps)

    # Bone lengths: a per-recording bias and an AR(1) fluctuation, walking from the root.
    base = bone_lengths(truth)
    factor = 1.0 + cfg.bone_bias * rng.standard_normal(len(CHILD_IDX))
    factor = factor + cfg.bone_fluctuation * _ar1(
        rng, (n, len(CHILD_IDX)), cfg.bone_fluctuation_rho
    )
    sensed = with_lengths(truth, base * factor)
    if cfg.definition_offsets:
        # Kinect's joint definitions: fixed offsets in the body frame, turned with the facing.
        body = definition_offsets(cfg.definition_offsets)
        yaw = facing_yaw(truth)
        sensed = sensed + rotate_yaw(np.broadcast_to(body, (n, n_j, 3)), yaw) / CM_PER_M

    # Jitter: AR(1), growing with depth, twice as large along z, mostly common to the body.
    depth = np.maximum(sensed[..., 2], 0.3)
    sigma = (1.0 + (depth / cfg.jitter_depth_m) ** 2) / CM_PER_M
    axis_gain = np.array([1.0, 1.0, 2.0])
    common = cfg.jitter_common_cm * _ar1(rng, (n, 1, 3), cfg.jitter_rho)
    own = cfg.jitter_joint_cm * _ar1(rng, (n, n_j, 3), cfg.jitter_rho)
    noise = (common + own) * axis_gain * sigma[..., None]
    if cfg.jitter_model != "ar1":
        from worker.correction.noise.jitter import MSR_JITTER, UTKINECT_JITTER, spectral_jitter

        spectrum = {"msr": MSR_JITTER, "utkinect": UTKINECT_JITTER}[cfg.jitter_model]
        # The measured std is at the real recordings' depths (~2.5–3 m); keep the depth growth.
        depth_gain = (1.0 + (depth / cfg.jitter_depth_m) ** 2) / (1.0 + (2.7 / 3.0) ** 2)
        noise = spectral_jitter(rng, n, n_j, spectrum) * depth_gain[..., None] / CM_PER_M

    if cfg.occlusion_model == "silhouette":
        from worker.correction.noise.silhouette import silhouette_occlusion

        occluded, surface = silhouette_occlusion(truth)
    else:
        occluded, surface = occlusion(truth, cfg.occlusion_margin_m)
    spurious = _markov(
        rng, (n, n_j), np.asarray(cfg.spurious_inferred), cfg.spurious_episode_frames
    )
    noise = np.where(spurious[..., None], noise * cfg.spurious_jitter_gain, noise)
    observed = sensed + noise

    # Occluded joints drift toward the occluder's surface and the torso.
    torso = truth[:, _I["Spine"]] - np.array([0.0, 0.0, 0.1])
    fold = np.array([cfg.fold_arm if j in _ARM else cfg.fold_leg for j in range(n_j)])
    target = (1.0 - fold[None, :, None]) * surface + fold[None, :, None] * torso[:, None, :]
    offsets = cfg.drift_offset_cm / CM_PER_M * rng.standard_normal((n, n_j, 3))
    reported = observed.copy()
    estimate = observed[0].copy()
    offset = offsets[0].copy()
    held = np.zeros((n_j, 3))
    for t in range(n):
        hidden = occluded[t]
        onset = hidden & ~(occluded[t - 1] if t else np.zeros(n_j, dtype=bool))
        offset = np.where(onset[:, None], offsets[t], offset)
        if cfg.inferred_mode == "freeze":
            # Held where it was last seen relative to the root (carried with the body).
            held = np.where(onset[:, None], estimate - observed[t, skeleton.ROOT], held)
            moved = observed[t, skeleton.ROOT] + held
        elif cfg.inferred_mode == "snap":
            # Onto the parent joint as the sensor reports it, a few cm off.
            moved = observed[t, _SNAP_TO] + 0.25 * offset
        else:
            moved = estimate + cfg.drift_rate * (target[t] + offset - estimate)
        estimate = np.where(hidden[:, None], moved, observed[t])
        reported[t] = estimate

    tracking = np.full((n, n_j), 2, dtype=np.int8)
    tracking[spurious | occluded] = 1
    dropped = _markov(rng, (n, n_j), np.full(n_j, cfg.dropout_rate), cfg.dropout_episode_frames)
    if cfg.dropout_mode == "bursty":
        # A bad-tracking state (10 % of the time, 1 s episodes) losing 15 % of the joints.
        bad = _markov(rng, (n, 1), np.array([0.1]), fps)
        burst = _markov(rng, (n, n_j), np.full(n_j, 0.15), 3.0)
        dropped |= bad & burst
    elif cfg.dropout_mode == "limb":
        limbs = _markov(rng, (n, len(LIMBS)), np.full(len(LIMBS), 0.01), 8.0)
        for k, limb in enumerate(LIMBS):
            dropped[:, list(limb)] |= limbs[:, k : k + 1]
    lost = _markov(rng, (n, 1), np.array([cfg.zero_frame_rate]), cfg.zero_episode_frames)[:, 0]
    dropped |= lost[:, None]
    tracking[dropped] = 0
    reported[dropped] = 0.0
    return SimulatedRecording(
        kinect=np.asarray(reported, dtype=np.float64),
        tracking=tracking,
        truth=truth,
        occluded=occluded,
        timestamps=np.arange(n) / fps,
        fps=fps,
        name=name,
    )


def clean_positions(path: str | Path) -> tuple[FloatArray, float]:
    """A clean clip's common-skeleton positions in Y-up cm with the floor at 0, and its fps."""
    from motion.normalise import normalise
    from motion.pipeline import read_common

    common = read_common(path)
    norm = normalise(common, mode="clip")
    world = norm.world_positions.copy()
    # Clip mode keeps the root's height relative to the first frame; put the feet on the floor.
    world[..., 1] += norm.transform.origin[0, 1]
    floor = np.percentile(world[..., 1].min(axis=1), 5)
    world[..., 1] -= floor
    return np.asarray(world, dtype=np.float64), float(common.fps)


__all__ = [
    "CAPSULES",
    "DEFINITION_OFFSETS_CM",
    "Camera",
    "SimulatedRecording",
    "SimulatorConfig",
    "clean_positions",
    "definition_offsets",
    "occlusion",
    "place",
    "simulate",
]
