"""A generator of a small labelled BVH library, for demos and self-contained tests.

Every clip is a different synthetic "performer" on an Unreal-style 22-joint hierarchy (not the
20-joint common skeleton), so that the readers, the mapping table and the normalisation all get
exercised: bone lengths, rotation order, frame rate, speed, amplitude, timing, style, heading and
start position vary from clip to clip, deterministically for a given seed.

The motions are built from joint-angle curves (gait tables, keyframes, periodic patterns) in a
body frame facing +Z; the root is then placed by kinematics: its height puts the lowest foot point
on the floor (plus a flight parabola when airborne) and its horizontal path keeps the supporting
foot from sliding. Rest pose: T-pose, Y up, facing +Z, the character's left on +X, centimetres.
"""

from __future__ import annotations

import csv
import warnings
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rich.progress import track
from scipy.interpolate import CubicSpline, PchipInterpolator
from scipy.spatial.transform import Rotation

from motion.clip import POSITION_CHANNELS, BvhClip, BvhJoint, FloatArray
from motion.formats.bvh import write_bvh
from motion.kinematics import global_transforms

CLASSES: tuple[str, ...] = ("walk", "run", "jump", "wave", "kick", "punch", "squat", "clap")

# --- performers ---------------------------------------------------------------------------------
ROTATION_ORDERS: tuple[str, ...] = ("ZXY", "ZYX", "XYZ", "YXZ")
FPS_CHOICES: tuple[int, ...] = (30, 60)
DURATION_RANGE_S = (2.0, 4.0)
OVERALL_SCALE_RANGE = (0.9, 1.1)
SEGMENT_SCALE_RANGE = (0.95, 1.05)
SPEED_RANGE = (0.8, 1.2)
AMPLITUDE_RANGE = (0.8, 1.2)
START_RANGE_CM = 200.0
TIME_WARP = 0.15
"""Peak relative deviation of the time-warp rate from 1 (the warp stays monotone)."""
STYLE_NOISE_DEG = 2.5
NOISE_MAX_HZ = 0.7
NOISE_TERMS = 3
DECIMALS = 4
"""Rounding of the written channel values (1e-4 cm, 1e-4 degree)."""
GRAVITY_CM_S2 = 981.0

# --- hierarchy ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class _JointSpec:
    name: str
    parent: str | None
    offset: tuple[float, float, float]
    group: str
    """Bone-length group the offset scales with (one factor per group and performer)."""
    end_site: tuple[float, float, float] | None = None
    end_group: str = ""


def _side(spec: _JointSpec, side: str) -> _JointSpec:
    """The left-side spec ``spec`` (names ending ``_l``) mirrored onto ``side``."""
    if side == "l":
        return spec

    def mirror(v: tuple[float, float, float] | None) -> tuple[float, float, float] | None:
        return None if v is None else (-v[0], v[1], v[2])

    def rename(name: str | None) -> str | None:
        return None if name is None else name.replace("_l", "_r") if name.endswith("_l") else name

    offset = mirror(spec.offset)
    assert offset is not None
    return _JointSpec(
        str(rename(spec.name)),
        rename(spec.parent),
        offset,
        spec.group,
        mirror(spec.end_site),
        spec.end_group,
    )


# Base proportions of a 175 cm adult (offsets in the parent's frame, T-pose).
_CENTRE: tuple[_JointSpec, ...] = (
    _JointSpec("pelvis", None, (0.0, 97.0, 0.0), "none"),
    _JointSpec("spine_01", "pelvis", (0.0, 9.0, -1.0), "spine"),
    _JointSpec("spine_02", "spine_01", (0.0, 12.0, -0.5), "spine"),
    _JointSpec("spine_03", "spine_02", (0.0, 12.0, 0.5), "spine"),
    _JointSpec("neck_01", "spine_03", (0.0, 17.0, -1.0), "spine"),
    _JointSpec("head", "neck_01", (0.0, 9.0, 1.5), "head", (0.0, 19.0, 1.0), "head"),
)
_ARM_L: tuple[_JointSpec, ...] = (
    _JointSpec("clavicle_l", "spine_03", (3.0, 12.5, 1.0), "shoulder"),
    _JointSpec("upperarm_l", "clavicle_l", (15.0, 0.0, -1.5), "shoulder"),
    _JointSpec("lowerarm_l", "upperarm_l", (28.5, 0.0, 0.0), "upperarm"),
    _JointSpec("hand_l", "lowerarm_l", (26.0, 0.0, 0.0), "forearm", (18.0, 0.0, 0.0), "hand"),
)
_LEG_L: tuple[_JointSpec, ...] = (
    _JointSpec("thigh_l", "pelvis", (9.0, -6.0, 0.0), "hips"),
    _JointSpec("calf_l", "thigh_l", (0.0, -42.5, 0.5), "thigh"),
    _JointSpec("foot_l", "calf_l", (0.0, -40.5, -1.5), "shank"),
    _JointSpec("ball_l", "foot_l", (0.0, -6.5, 13.0), "foot", (0.0, -1.5, 6.5), "foot"),
)
HIERARCHY: tuple[_JointSpec, ...] = (
    _CENTRE
    + tuple(_side(s, "l") for s in _ARM_L)
    + tuple(_side(s, "r") for s in _ARM_L)
    + tuple(_side(s, "l") for s in _LEG_L)
    + tuple(_side(s, "r") for s in _LEG_L)
)
"""The source hierarchy in depth-first file order (22 joints)."""
JOINT_NAMES: tuple[str, ...] = tuple(s.name for s in HIERARCHY)
_INDEX = {name: i for i, name in enumerate(JOINT_NAMES)}
_GROUPS = ("spine", "head", "shoulder", "upperarm", "forearm", "hand", "hips", "thigh", "shank",
           "foot")  # fmt: skip
_HEEL = np.array([0.0, -8.0, -5.0])
"""The heel (a contact point, not a joint) in the foot's frame, scaled with the foot."""

SIDES: tuple[tuple[str, float], ...] = (("l", 1.0), ("r", -1.0))
"""Side suffix and the sign that mirrors a left-side rotation about Y or Z onto it."""


@dataclass(frozen=True)
class _Performer:
    scale: float
    segments: Mapping[str, float]
    rotation_order: str
    fps: int
    duration: float
    speed: float
    amplitude: float
    heading_deg: float
    start_xz: tuple[float, float]


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    return float(rng.uniform(*bounds))


def _sample_performer(rng: np.random.Generator) -> _Performer:
    scale = _uniform(rng, OVERALL_SCALE_RANGE)
    return _Performer(
        scale=scale,
        segments={g: scale * _uniform(rng, SEGMENT_SCALE_RANGE) for g in _GROUPS} | {"none": 1.0},
        rotation_order=str(rng.choice(ROTATION_ORDERS)),
        fps=int(rng.choice(FPS_CHOICES)),
        duration=_uniform(rng, DURATION_RANGE_S),
        speed=_uniform(rng, SPEED_RANGE),
        amplitude=_uniform(rng, AMPLITUDE_RANGE),
        heading_deg=_uniform(rng, (0.0, 360.0)),
        start_xz=(
            _uniform(rng, (-START_RANGE_CM, START_RANGE_CM)),
            _uniform(rng, (-START_RANGE_CM, START_RANGE_CM)),
        ),
    )


def _rest_root_height(offsets: Mapping[str, FloatArray], heel: FloatArray) -> float:
    """Height of the pelvis that puts the lowest rest-pose foot point on the floor."""
    ankle = offsets["thigh_l"][1] + offsets["calf_l"][1] + offsets["foot_l"][1]
    ball = ankle + offsets["ball_l"][1]
    return -float(min(ankle + heel[1], ball, ball + offsets["ball_l/End"][1]))


@dataclass(frozen=True)
class _Body:
    """A performer's scaled hierarchy."""

    offsets: dict[str, FloatArray]
    """Scaled offsets by joint name, and End Sites as ``<joint>/End``."""
    heel: FloatArray
    joints: list[BvhJoint]


def _build_body(perf: _Performer) -> _Body:
    def scaled(offset: tuple[float, float, float], group: str) -> FloatArray:
        # Rounded as written, and + 0.0 turns the mirrored -0.0 into 0.0.
        rounded: FloatArray = np.round(np.array(offset) * perf.segments[group], DECIMALS) + 0.0
        return rounded

    offsets: dict[str, FloatArray] = {}
    for spec in HIERARCHY:
        offsets[spec.name] = scaled(spec.offset, spec.group)
        if spec.end_site is not None:
            offsets[spec.name + "/End"] = scaled(spec.end_site, spec.end_group)
    heel = _HEEL * perf.segments["foot"]
    offsets["pelvis"] = np.array([0.0, round(_rest_root_height(offsets, heel), DECIMALS), 0.0])
    rotations = tuple(f"{axis}rotation" for axis in perf.rotation_order)
    joints = [
        BvhJoint(
            name=spec.name,
            parent=-1 if spec.parent is None else _INDEX[spec.parent],
            offset=offsets[spec.name],
            channels=(POSITION_CHANNELS + rotations) if spec.parent is None else rotations,
            end_site=offsets.get(spec.name + "/End"),
        )
        for spec in HIERARCHY
    ]
    return _Body(offsets=offsets, heel=heel, joints=joints)


# --- time and noise -----------------------------------------------------------------------------


def _smooth_noise(rng: np.random.Generator, t: FloatArray, n: int) -> FloatArray:
    """Smooth low-frequency noise in [-1, 1].

    Parameters
    ----------
    t : ndarray of shape (F,)
        Seconds.
    n : int
        Number of independent channels.

    Returns
    -------
    ndarray of shape (F, n)
    """
    freqs = rng.uniform(0.1, NOISE_MAX_HZ, (NOISE_TERMS, n))
    phases = rng.uniform(0.0, 2 * np.pi, (NOISE_TERMS, n))
    weights = rng.uniform(0.2, 1.0, (NOISE_TERMS, n))
    weights /= weights.sum(axis=0)
    waves = np.sin(2 * np.pi * freqs[None] * t[:, None, None] + phases[None])
    return np.asarray((weights[None] * waves).sum(axis=1), dtype=np.float64)


def _motion_time(t: FloatArray, speed: float, rng: np.random.Generator) -> FloatArray:
    """Performer time: real time ``t`` (F,) sped up by ``speed`` and smoothly, monotonically
    warped. Returns shape (F,)."""
    rate = speed * (1.0 + TIME_WARP * _smooth_noise(rng, t, 1)[:, 0])
    steps = 0.5 * (rate[1:] + rate[:-1]) * np.diff(t)
    return np.concatenate([[0.0], np.cumsum(steps)])


# --- poses: named joint-angle parameters (degrees) ----------------------------------------------

_NEUTRAL_CENTRE: dict[str, float] = {
    "pelvis_tilt": 0.0, "pelvis_yaw": 0.0, "pelvis_roll": 0.0,
    "spine_flex": 2.0, "spine_twist": 0.0, "spine_bend": 0.0,
    "neck_flex": 0.0, "head_yaw": 0.0,
}  # fmt: skip
_NEUTRAL_SIDE: dict[str, float] = {
    "clav_elev": 0.0, "clav_prot": 0.0,
    "sh_abd": 7.0, "sh_flex": 3.0, "sh_horiz": 0.0, "sh_twist": 0.0,
    "elbow": 12.0, "wrist": 5.0, "wrist_dev": 0.0,
    "hip_flex": 1.0, "hip_abd": 2.0, "hip_rot": 6.0, "knee": 3.0, "ankle": 0.0, "toe": 0.0,
    "flat": 1.0,
}  # fmt: skip
"""Arm and leg parameters, one copy per side (``<name>_l``, ``<name>_r``).

``sh_abd`` is measured from the arm hanging down (90 = T-pose), ``sh_flex`` raises the arm
forwards, ``sh_horiz`` swings it outwards in the horizontal plane, ``sh_twist`` turns it about
its own axis (external rotation); ``ankle`` is dorsiflexion (toes up) and ``toe`` toe extension;
``flat`` (0..1) adds the dorsiflexion that keeps the sole parallel to the pelvis floor plane.
"""
NEUTRAL: dict[str, float] = _NEUTRAL_CENTRE | {
    f"{name}_{side}": value for side, _ in SIDES for name, value in _NEUTRAL_SIDE.items()
}
PARAMS: tuple[str, ...] = tuple(NEUTRAL)

Pose = dict[str, float]
Curves = dict[str, FloatArray]


def _pose(**overrides: float) -> Pose:
    """The neutral standing pose with some parameters changed."""
    unknown = set(overrides) - set(NEUTRAL)
    if unknown:
        raise KeyError(f"unknown pose parameters {sorted(unknown)}")
    return NEUTRAL | overrides


def _both(**values: float) -> Pose:
    """The same parameter values on both sides: ``_both(knee=10)`` → knee_l, knee_r."""
    return {f"{name}_{side}": v for name, v in values.items() for side, _ in SIDES}


def _complete(curves: Mapping[str, FloatArray], n_frames: int) -> Curves:
    """All parameters as arrays of shape (n_frames,), neutral where ``curves`` has none."""
    return {
        name: np.asarray(curves[name], dtype=np.float64)
        if name in curves
        else np.full(n_frames, NEUTRAL[name])
        for name in PARAMS
    }


def _rot(axis: str, degrees: FloatArray | float) -> Rotation:
    return Rotation.from_euler(axis, np.asarray(degrees, dtype=np.float64)[..., None], degrees=True)


def _chain(*rotations: Rotation) -> Rotation:
    """The product ``r0 * r1 * ...`` (``r_last`` applied first, in the parent's frame)."""
    out = rotations[0]
    for r in rotations[1:]:
        out = out * r
    return out


_SPINE_SHARE = {"spine_01": 0.3, "spine_02": 0.35, "spine_03": 0.35}
_HINGES = {"calf_l": 0, "calf_r": 0, "lowerarm_l": 1, "lowerarm_r": 1}
"""Joints that only bend, and the axis (x, y, z) they bend about."""
_NECK_SHARE = {"neck_01": 0.5, "head": 0.5}


def _arm_rotations(q: Mapping[str, FloatArray], side: str, sign: float) -> dict[str, Rotation]:
    """Local rotations of one arm. At rest the left arm points +X; sign -1 mirrors it."""

    def p(name: str) -> FloatArray:
        return q[f"{name}_{side}"]

    return {
        f"clavicle_{side}": _chain(
            _rot("y", -sign * p("clav_prot")), _rot("z", sign * p("clav_elev"))
        ),
        f"upperarm_{side}": _chain(
            _rot("y", sign * p("sh_horiz")),
            _rot("x", -p("sh_flex")),
            _rot("z", -sign * (90.0 - p("sh_abd"))),
            _rot("x", -p("sh_twist")),
        ),
        f"lowerarm_{side}": _rot("y", -sign * p("elbow")),
        f"hand_{side}": _chain(_rot("y", -sign * p("wrist")), _rot("z", sign * p("wrist_dev"))),
    }


def _leg_rotations(q: Mapping[str, FloatArray], side: str, sign: float) -> dict[str, Rotation]:
    """Local rotations of one leg. At rest the leg points -Y and the foot +Z."""

    def p(name: str) -> FloatArray:
        return q[f"{name}_{side}"]

    flat = p("knee") - p("hip_flex") + q["pelvis_tilt"]
    return {
        f"thigh_{side}": _chain(
            _rot("z", sign * p("hip_abd")),
            _rot("x", -p("hip_flex")),
            _rot("y", sign * p("hip_rot")),
        ),
        f"calf_{side}": _rot("x", p("knee")),
        f"foot_{side}": _rot("x", -(p("ankle") + p("flat") * flat)),
        f"ball_{side}": _rot("x", -p("toe")),
    }


def _joint_rotations(q: Mapping[str, FloatArray]) -> dict[str, Rotation]:
    """Local rotation of every joint (each of length F) from complete parameter curves."""
    rots = {
        "pelvis": _chain(
            _rot("y", q["pelvis_yaw"]), _rot("x", q["pelvis_tilt"]), _rot("z", q["pelvis_roll"])
        ),
    }
    for name, share in _SPINE_SHARE.items():
        rots[name] = _chain(
            _rot("y", share * q["spine_twist"]),
            _rot("x", share * q["spine_flex"]),
            _rot("z", share * q["spine_bend"]),
        )
    for name, share in _NECK_SHARE.items():
        rots[name] = _chain(_rot("y", share * q["head_yaw"]), _rot("x", share * q["neck_flex"]))
    for side, sign in SIDES:
        rots |= _arm_rotations(q, side, sign) | _leg_rotations(q, side, sign)
    return rots


# --- motion classes -----------------------------------------------------------------------------


@dataclass(frozen=True)
class _Context:
    tau: FloatArray
    """Performer time (F,), seconds after speed and warp."""
    amplitude: float
    rng: np.random.Generator
    body: _Body


@dataclass
class _Motion:
    curves: Curves
    support: FloatArray
    """Weight (F, 2) of the left and right foot in carrying the body; 0, 0 when airborne."""
    rolling: bool = False
    """Supporting feet roll over their lowest point (gait); otherwise they stay planted on the
    ball and the toes."""
    flight: FloatArray | None = None
    """Height above the ground contact (F,) in cm, > 0 when airborne."""
    flight_speed: float | None = None
    """Forward speed (cm/s) while airborne; None: the mean speed on the ground."""
    noise: float = 1.0
    """Gain of the style noise (lower where a contact between the hands must survive it)."""


def _planted(n_frames: int, *sides: str) -> FloatArray:
    """Support weights (n_frames, 2) with ``sides`` planted for the whole clip."""
    weights = np.array([1.0 if side in sides else 0.0 for side, _ in SIDES])
    return np.tile(weights / weights.sum(), (n_frames, 1))


def _gait_support(phase: FloatArray, stance: float) -> FloatArray:
    """Support weights (F, 2) of a gait whose feet are down for ``stance`` of the cycle; the
    weight passes linearly from the trailing to the leading foot in double support."""
    weights = []
    for offset in (0.0, 0.5):
        p = (phase + offset) % 1.0
        down = (p < stance).astype(np.float64)
        if stance > 0.5:
            overlap = stance - 0.5
            down = np.where((p >= 0.5) & (p < stance), 1.0 - (p - 0.5) / overlap, down)
            down = np.where(p >= 1.0 - overlap, (p - 1.0 + overlap) / overlap, down)
        weights.append(down)
    return np.stack(weights, axis=1)


def _periodic(table: tuple[tuple[float, float], ...]) -> CubicSpline:
    """A smooth periodic curve through (cycle fraction, degrees) knots in [0, 1)."""
    phase = np.array([k for k, _ in table] + [1.0])
    value = np.array([v for _, v in table] + [table[0][1]])
    return CubicSpline(phase, value, bc_type="periodic")


def _scaled(curve: CubicSpline, phase: FloatArray, gain: float) -> FloatArray:
    """``curve`` at ``phase`` (wrapped), its deviation from the cycle mean scaled by ``gain``."""
    mean = float(curve.integrate(0.0, 1.0))
    return np.asarray(mean + gain * (curve(phase % 1.0) - mean), dtype=np.float64)


# Sagittal gait tables (cycle fraction, degrees), 0 = this foot's heel strike: thigh angle from
# the vertical (forward +), knee flexion, ankle dorsiflexion and toe extension. Started from
# normative walking and running curves, then the stance knots were fitted (offline, on the base
# body) so that the pelvis moves at a near-constant speed over a non-sliding supporting foot
# while the swinging foot clears the floor.
WALK_STRIDE_HZ = 0.95
WALK_TOE_OFF = 0.62
WALK_THIGH = _periodic(((0.0, 15.2), (0.1, 18.3), (0.3, 3.4), (0.5, -12.6), (0.56, -13.7),
                        (0.64, -6.7), (0.75, 21.3), (0.87, 30.1)))  # fmt: skip
WALK_KNEE = _periodic(((0.0, 4.0), (0.12, 13.8), (0.2, 15.2), (0.4, 1.6), (0.5, 6.3),
                       (0.62, 39.7), (0.72, 66.6), (0.8, 43.2), (0.9, 21.4)))  # fmt: skip
WALK_ANKLE = _periodic(((0.0, -4.6), (0.07, 1.1), (0.14, -2.5), (0.3, 12.6), (0.45, 9.7),
                        (0.52, 7.4), (0.62, -13.7), (0.7, -4.5), (0.76, 4.6),
                        (0.9, 3.6)))  # fmt: skip
WALK_TOE = _periodic(((0.0, 0.0), (0.4, 0.0), (0.52, 16.0), (0.6, 30.0), (0.68, 5.0),
                      (0.8, 0.0)))  # fmt: skip
WALK_ARM_SWING_DEG = 16.0
WALK_PELVIS_YAW_DEG = 4.0
WALK_PELVIS_ROLL_DEG = 3.0
WALK_TRUNK_TWIST_DEG = 7.0
WALK_THIGH_PEAK = 0.87
"""Cycle fraction of maximal thigh flexion, the phase the arm and trunk swings follow."""

RUN_STRIDE_HZ = 1.4
RUN_TOE_OFF = 0.38
RUN_THIGH = _periodic(((0.0, 19.0), (0.15, 11.0), (0.3, -9.2), (0.38, -17.5), (0.45, -12.4),
                       (0.55, -5.0), (0.7, 25.0), (0.85, 38.0)))  # fmt: skip
RUN_KNEE = _periodic(((0.0, 23.8), (0.15, 40.4), (0.3, 29.8), (0.38, 20.1), (0.5, 62.0),
                      (0.65, 102.0), (0.75, 95.0), (0.88, 45.0)))  # fmt: skip
RUN_ANKLE = _periodic(((0.0, 3.9), (0.15, 23.2), (0.3, 10.1), (0.38, -18.2), (0.45, -21.7),
                       (0.6, -5.0), (0.8, 5.0)))  # fmt: skip
RUN_TOE = _periodic(((0.0, 0.0), (0.25, 0.0), (0.33, 25.0), (0.42, 10.0), (0.5, 0.0)))
RUN_ARM_SWING_DEG = 30.0
RUN_ARM_MEAN_DEG = -15.0
RUN_ELBOW_DEG = 88.0
RUN_FLIGHT_CM = 6.0
RUN_LEAN_DEG = 10.0
RUN_PELVIS_YAW_DEG = 6.0
RUN_TRUNK_TWIST_DEG = 10.0
RUN_THIGH_PEAK = 0.85


def _gait(
    ctx: _Context,
    stride_hz: float,
    tables: tuple[CubicSpline, CubicSpline, CubicSpline, CubicSpline],
) -> tuple[Curves, FloatArray]:
    """Leg curves of a gait on both sides (right half a cycle behind) and the left cycle phase.

    Returns
    -------
    curves : dict of ndarray of shape (F,)
    phase : ndarray of shape (F,)
        Left-foot cycle fraction (unwrapped).
    """
    thigh, knee, ankle, toe = tables
    gain = ctx.amplitude
    phase = stride_hz * ctx.tau + ctx.rng.uniform(0.0, 1.0)
    curves: Curves = {}
    for side, offset in (("l", 0.0), ("r", 0.5)):
        p = phase + offset
        curves[f"hip_flex_{side}"] = _scaled(thigh, p, gain)
        curves[f"knee_{side}"] = _scaled(knee, p, 0.5 + 0.5 * gain)
        curves[f"ankle_{side}"] = _scaled(ankle, p, 1.0)
        curves[f"toe_{side}"] = _scaled(toe, p, 1.0)
        curves[f"flat_{side}"] = np.zeros_like(p)
    return curves, phase


def _walk(ctx: _Context) -> _Motion:
    curves, phase = _gait(ctx, WALK_STRIDE_HZ, (WALK_THIGH, WALK_KNEE, WALK_ANKLE, WALK_TOE))
    swing = phase - WALK_THIGH_PEAK
    gain = ctx.amplitude
    cos = np.cos(2 * np.pi * swing)
    for side, sign in SIDES:
        arm = -sign * gain * WALK_ARM_SWING_DEG * cos  # opposite to the same-side thigh
        curves[f"sh_flex_{side}"] = arm
        curves[f"elbow_{side}"] = 10.0 + 0.35 * (arm + gain * WALK_ARM_SWING_DEG)
        curves[f"sh_abd_{side}"] = np.full_like(arm, 8.0)
    curves["pelvis_yaw"] = -gain * WALK_PELVIS_YAW_DEG * cos
    curves["spine_twist"] = gain * WALK_TRUNK_TWIST_DEG * cos
    curves["pelvis_roll"] = WALK_PELVIS_ROLL_DEG * np.sin(2 * np.pi * phase)
    return _Motion(curves, _gait_support(phase, WALK_TOE_OFF), rolling=True)


def _run_flight(phase: FloatArray, height: float) -> FloatArray:
    """Parabolic bounce between each toe-off and the other foot's strike, shape (F,)."""
    half = (phase % 0.5) / 0.5
    start = RUN_TOE_OFF / 0.5
    s = np.clip((half - start) / (1.0 - start), 0.0, 1.0)
    return np.asarray(height * 4.0 * s * (1.0 - s), dtype=np.float64)


def _run(ctx: _Context) -> _Motion:
    curves, phase = _gait(ctx, RUN_STRIDE_HZ, (RUN_THIGH, RUN_KNEE, RUN_ANKLE, RUN_TOE))
    swing = phase - RUN_THIGH_PEAK
    gain = ctx.amplitude
    cos = np.cos(2 * np.pi * swing)
    lean = RUN_LEAN_DEG * 0.5
    for side, sign in SIDES:
        curves[f"hip_flex_{side}"] = curves[f"hip_flex_{side}"] + lean
        arm = RUN_ARM_MEAN_DEG - sign * gain * RUN_ARM_SWING_DEG * cos
        curves[f"sh_flex_{side}"] = arm
        curves[f"elbow_{side}"] = RUN_ELBOW_DEG + 0.3 * (arm - RUN_ARM_MEAN_DEG)
        curves[f"sh_abd_{side}"] = np.full_like(arm, 12.0)
    curves["pelvis_tilt"] = np.full_like(cos, lean)
    curves["spine_flex"] = np.full_like(cos, lean)
    curves["neck_flex"] = np.full_like(cos, -1.5 * lean)
    curves["pelvis_yaw"] = -gain * RUN_PELVIS_YAW_DEG * cos
    curves["spine_twist"] = gain * RUN_TRUNK_TWIST_DEG * cos
    flight = _run_flight(phase, RUN_FLIGHT_CM * gain)
    return _Motion(curves, _gait_support(phase, RUN_TOE_OFF), rolling=True, flight=flight)


Keys = list[tuple[float, Pose]]


def _keyframed(tau: FloatArray, keys: Keys) -> Curves:
    """Shape-preserving interpolation of full poses at increasing times; held outside them."""
    times = np.array([t for t, _ in keys])
    table = np.array([[pose[name] for name in PARAMS] for _, pose in keys])
    curve = PchipInterpolator(times, table, axis=0)
    values = np.asarray(curve(np.clip(tau, times[0], times[-1])), dtype=np.float64)
    return {name: values[:, i] for i, name in enumerate(PARAMS)}


def _amplified(pose: Pose, gain: float) -> Pose:
    """``pose`` with its deviation from neutral scaled by ``gain`` (the flat flags excepted)."""
    return {
        k: v if k.startswith("flat") else NEUTRAL[k] + gain * (v - NEUTRAL[k])
        for k, v in pose.items()
    }


def _crouch(thigh: float, shank: float, trunk: float, **extra: float) -> Pose:
    """Both legs bent with flat feet: thighs ``thigh`` deg forward of vertical, shanks ``shank``
    deg forward at the knee, pelvis ``trunk`` deg forward."""
    return _pose(
        pelvis_tilt=trunk,
        neck_flex=-0.7 * trunk,
        **_both(hip_flex=thigh + trunk, knee=thigh + shank),
        **extra,
    )


JUMP_HEIGHT_CM = 22.0
JUMP_HOP_CM = (0.0, 35.0)
JUMP_CYCLE_S = 1.9
"""Performer time one jump takes from standing to standing again."""


def _jump_keys(t0: float, flight: float, gain: float) -> Keys:
    """Keyframes of one jump starting to crouch at ``t0`` with an airborne time ``flight``."""
    deep = _amplified(_crouch(55.0, 28.0, 30.0, **_both(sh_flex=-45.0, elbow=20.0)), gain)
    take_off = _pose(
        pelvis_tilt=5.0,
        **_both(hip_flex=5.0, knee=2.0, ankle=-35.0, toe=25.0, sh_flex=150.0, elbow=10.0),
    )
    tuck = _pose(**_both(hip_flex=25.0, knee=35.0, ankle=-25.0, flat=0.0, sh_flex=120.0))
    touch = _pose(**_both(hip_flex=12.0, knee=10.0, ankle=-20.0, flat=0.3, sh_flex=90.0))
    absorb = _amplified(_crouch(38.0, 22.0, 20.0, **_both(sh_flex=60.0, elbow=25.0)), gain)
    lift = t0 + 0.45
    land = lift + 0.2 + flight
    return [
        (t0, _pose()),
        (lift, deep),
        (lift + 0.2, take_off),
        (lift + 0.2 + 0.5 * flight, tuck),
        (land, touch),
        (land + 0.2, absorb),
        (land + 0.75, _pose()),
    ]


def _jump(ctx: _Context) -> _Motion:
    gain = ctx.amplitude
    height = JUMP_HEIGHT_CM * gain
    flight_s = float(np.sqrt(8.0 * height / GRAVITY_CM_S2))
    n_jumps = 2 if ctx.tau[-1] > 2 * JUMP_CYCLE_S else 1
    start = ctx.rng.uniform(0.1, max(0.15, ctx.tau[-1] - n_jumps * JUMP_CYCLE_S))
    keys: Keys = [(0.0, _pose())]
    flight = np.zeros_like(ctx.tau)
    for _ in range(n_jumps):
        jump = _jump_keys(start, flight_s, gain)
        keys += jump
        lift, land = jump[2][0], jump[4][0]
        s = np.clip((ctx.tau - lift) / (land - lift), 0.0, 1.0)
        flight += height * 4.0 * s * (1.0 - s)
        start = jump[-1][0] + ctx.rng.uniform(0.05, 0.3)
    hop = ctx.rng.uniform(*JUMP_HOP_CM)
    return _Motion(
        _keyframed(ctx.tau, keys),
        _planted(len(ctx.tau), "l", "r"),
        flight=flight,
        flight_speed=hop / flight_s,
    )


WAVE_HZ = 2.0
WAVE_SWING_DEG = 25.0
WAVE_RAISE_S = 0.5


def _wave(ctx: _Context) -> _Motion:
    """The right arm raised to the side, the forearm up and swinging side to side."""
    raised = ctx.tau > WAVE_RAISE_S
    ramp = np.clip(ctx.tau / WAVE_RAISE_S, 0.0, 1.0)
    ramp = ramp * ramp * (3.0 - 2.0 * ramp)
    swing = np.where(raised, np.sin(2 * np.pi * WAVE_HZ * (ctx.tau - WAVE_RAISE_S)), 0.0)
    curves: Curves = {
        "sh_abd_r": 7.0 + ramp * 103.0,
        "sh_twist_r": ramp * 90.0,
        "sh_flex_r": ramp * 10.0,
        "elbow_r": 12.0 + ramp * 63.0 + ctx.amplitude * WAVE_SWING_DEG * swing,
        "wrist_r": 5.0 + 10.0 * swing,
        "clav_elev_r": ramp * 8.0,
        "spine_bend": -ramp * 3.0,
        "head_yaw": -ramp * 10.0,
        "hip_abd_l": np.full_like(ramp, 4.0),
    }
    return _Motion(curves, _planted(len(ctx.tau), "l", "r"))


KICK_CYCLE_S = 1.45


def _kick_keys(t0: float, side: str, gain: float) -> Keys:
    other = "r" if side == "l" else "l"
    guard = _both(sh_flex=30.0, sh_abd=18.0, elbow=85.0)
    stand = _pose(**guard, **{f"knee_{other}": 12.0})
    chamber = _pose(
        pelvis_tilt=-5.0,
        **guard,
        **{
            f"hip_flex_{side}": 65.0 * gain,
            f"knee_{side}": 100.0,
            f"ankle_{side}": -10.0,
            f"flat_{side}": 0.0,
            f"hip_flex_{other}": -2.0,
            f"knee_{other}": 15.0,
        },
    )
    strike = _pose(
        pelvis_tilt=-12.0,
        spine_flex=-4.0,
        **guard,
        **{
            f"hip_flex_{side}": 80.0 * gain,
            f"knee_{side}": 4.0,
            f"ankle_{side}": -30.0,
            f"flat_{side}": 0.0,
            f"hip_flex_{other}": -5.0,
            f"knee_{other}": 10.0,
        },
    )
    return [
        (t0, stand),
        (t0 + 0.3, chamber),
        (t0 + 0.45, strike),
        (t0 + 0.6, strike),
        (t0 + 0.8, chamber),
        (t0 + 1.15, stand),
    ]


def _kick(ctx: _Context) -> _Motion:
    side = str(ctx.rng.choice(("l", "r")))
    n_kicks = 2 if ctx.tau[-1] > 2 * KICK_CYCLE_S + 0.6 else 1
    start = ctx.rng.uniform(0.2, 0.5)
    keys: Keys = [(0.0, _pose())]
    for _ in range(n_kicks):
        keys += _kick_keys(start, side, ctx.amplitude)
        start = keys[-1][0] + ctx.rng.uniform(0.2, 0.4)
    other = "r" if side == "l" else "l"
    return _Motion(_keyframed(ctx.tau, keys), _planted(len(ctx.tau), other))


PUNCH_STANCE = _both(knee=14.0) | {"hip_flex_l": 14.0, "hip_flex_r": -8.0, "hip_rot_r": 20.0}


def _guard() -> Pose:
    return _pose(
        **PUNCH_STANCE, **_both(sh_flex=30.0, sh_abd=12.0, sh_horiz=-15.0, elbow=108.0, wrist=0.0)
    )


def _punch_pose(side: str, gain: float) -> Pose:
    sign = dict(SIDES)[side]
    reach = {
        f"sh_flex_{side}": 85.0,
        f"sh_abd_{side}": 5.0,
        f"sh_horiz_{side}": -12.0,
        f"elbow_{side}": 8.0,
        f"clav_prot_{side}": 10.0,
    }
    twist = -sign * 16.0 * gain  # the punching shoulder comes forward
    return _guard() | reach | {"spine_twist": twist, "pelvis_yaw": 0.3 * twist}


def _punch(ctx: _Context) -> _Motion:
    """Alternating straight punches from a guard, left foot forward."""
    side = str(ctx.rng.choice(("l", "r")))
    t = ctx.rng.uniform(0.2, 0.4)
    keys: Keys = [(0.0, _pose(**PUNCH_STANCE)), (t, _guard())]
    while t < ctx.tau[-1]:
        t += ctx.rng.uniform(0.1, 0.35)
        keys.append((t, _guard()))
        keys.append((t + 0.15, _punch_pose(side, ctx.amplitude)))
        keys.append((t + 0.2, _punch_pose(side, ctx.amplitude)))
        t += 0.45
        keys.append((t, _guard()))
        side = "r" if side == "l" else "l"
    return _Motion(_keyframed(ctx.tau, keys), _planted(len(ctx.tau), "l", "r"))


SQUAT_DOWN_S = 0.8
SQUAT_HOLD_S = 0.2
SQUAT_UP_S = 0.7


def _squat(ctx: _Context) -> _Motion:
    """Repeated knee bends with the arms forward for balance."""
    bottom = _amplified(
        _crouch(80.0, 30.0, 35.0, spine_flex=8.0, **_both(sh_flex=80.0, elbow=10.0, sh_abd=5.0)),
        ctx.amplitude,
    )
    t = ctx.rng.uniform(0.1, 0.4)
    keys: Keys = [(0.0, _pose()), (t, _pose())]
    while t < ctx.tau[-1]:
        t += SQUAT_DOWN_S
        keys.append((t, bottom))
        t += SQUAT_HOLD_S
        keys.append((t, bottom))
        t += SQUAT_UP_S
        keys.append((t, _pose()))
        t += ctx.rng.uniform(0.1, 0.4)
        keys.append((t, _pose()))
    return _Motion(_keyframed(ctx.tau, keys), _planted(len(ctx.tau), "l", "r"))


CLAP_HZ = 2.2
CLAP_OPEN_DEG = 30.0
CLAP_FLEX_DEG = 50.0
CLAP_ELBOW_DEG = 45.0
CLAP_PALMS_CM = 6.0
"""Distance between the wrists when the palms touch."""
CLAP_NOISE = 0.3
CLAP_RAISE_S = 0.5
CLAP_SHARPNESS = 3.0
"""Concentration of the hands-together moment in the clap cycle (von Mises kappa)."""


def _clap_arms(body: _Body, flex: float, elbow: float) -> tuple[float, float]:
    """The inward horizontal swing and the outward wrist deviation (degrees) that bring the palms
    together on the mid-line, fingers forward, with the trunk upright and both arms raised
    ``flex`` with the elbows bent ``elbow``."""
    candidates = np.arange(-80.0, 0.01, 0.25)
    zeros = np.zeros_like(candidates)
    q = _complete(
        {
            "sh_horiz_l": candidates,
            "sh_flex_l": zeros + flex,
            "sh_abd_l": zeros,
            "elbow_l": zeros + elbow,
            "wrist_l": zeros,
        },
        len(candidates),
    )
    rots = _arm_rotations(q, "l", 1.0)
    off = body.offsets
    upper = rots["upperarm_l"]
    fore = upper * rots["lowerarm_l"]
    wrist_x = (
        off["clavicle_l"][0]
        + off["upperarm_l"][0]
        + upper.apply(off["lowerarm_l"])[:, 0]
        + fore.apply(off["hand_l"])[:, 0]
    )
    best = int(np.argmin(np.abs(wrist_x - 0.5 * CLAP_PALMS_CM)))
    direction = fore[best].apply([1.0, 0.0, 0.0])
    inward = float(np.degrees(np.arctan2(-direction[0], direction[2])))
    return float(candidates[best]), inward


def _clap(ctx: _Context) -> _Motion:
    """Both arms raised forward, hands swinging together in front of the chest and apart."""
    flex = CLAP_FLEX_DEG * (0.9 + 0.1 * ctx.amplitude)
    meet, deviation = _clap_arms(ctx.body, flex, CLAP_ELBOW_DEG)
    ramp = np.clip(ctx.tau / CLAP_RAISE_S, 0.0, 1.0)
    ramp = ramp * ramp * (3.0 - 2.0 * ramp)
    cycle = CLAP_HZ * np.maximum(ctx.tau - CLAP_RAISE_S, 0.0) + 0.5
    together = np.exp(CLAP_SHARPNESS * (np.cos(2 * np.pi * cycle) - 1.0))
    horiz = meet + ctx.amplitude * CLAP_OPEN_DEG * (1.0 - together)
    curves: Curves = {"spine_flex": 2.0 + 3.0 * ramp, "neck_flex": 5.0 * ramp}
    for side, _ in SIDES:
        curves[f"sh_flex_{side}"] = NEUTRAL["sh_flex_l"] + ramp * (flex - NEUTRAL["sh_flex_l"])
        curves[f"sh_abd_{side}"] = NEUTRAL["sh_abd_l"] * (1.0 - ramp)
        curves[f"sh_horiz_{side}"] = ramp * horiz
        curves[f"elbow_{side}"] = NEUTRAL["elbow_l"] + ramp * (CLAP_ELBOW_DEG - NEUTRAL["elbow_l"])
        curves[f"wrist_{side}"] = (1.0 - ramp) * NEUTRAL["wrist_l"]
        curves[f"wrist_dev_{side}"] = ramp * deviation * together
    return _Motion(curves, _planted(len(ctx.tau), "l", "r"), noise=CLAP_NOISE)


_GENERATORS: dict[str, Callable[[_Context], _Motion]] = {
    "walk": _walk, "run": _run, "jump": _jump, "wave": _wave,
    "kick": _kick, "punch": _punch, "squat": _squat, "clap": _clap,
}  # fmt: skip

# --- from rotations to a clip -------------------------------------------------------------------


def _style_noise(
    rotations: dict[str, Rotation], t: FloatArray, gain: float, rng: np.random.Generator
) -> None:
    """Pre-multiply every joint rotation by a smooth random rotation of a few degrees."""
    noise = _smooth_noise(rng, t, 3 * len(JOINT_NAMES)).reshape(len(t), len(JOINT_NAMES), 3)
    for j, name in enumerate(JOINT_NAMES):
        # The spine and neck joints share one bend between them: so does their noise.
        share = 0.5 if name in _SPINE_SHARE or name in _NECK_SHARE else 1.0
        if name in _HINGES:
            # Knees and elbows only bend: off-axis wobble would also send their Euler channels
            # spinning whenever the bend passes 90 degrees about a middle Euler axis.
            noise[:, j] *= np.eye(3)[_HINGES[name]]
        rotvec = np.deg2rad(STYLE_NOISE_DEG * gain * share * noise[:, j])
        rotations[name] = Rotation.from_rotvec(rotvec) * rotations[name]


def _continuous_euler(angles: FloatArray) -> FloatArray:
    """Per frame and joint, the one of the two equivalent Tait-Bryan solutions, each angle
    shifted by a multiple of 360, closest to the previous frame, so that channels stay continuous
    (except where a joint passes right by gimbal lock, where no Euler path is smooth).

    Parameters
    ----------
    angles : ndarray of shape (F, J, 3)
        Degrees, as scipy returns them (middle angle in [-90, 90]).

    Returns
    -------
    ndarray of shape (F, J, 3)
    """
    # (a, b, c) and (a + 180, 180 - b, c + 180) are the same rotation for every Tait-Bryan order.
    other = angles + np.array([180.0, 0.0, 180.0])
    other[..., 1] = 180.0 - angles[..., 1]
    out = np.empty_like(angles)
    out[0] = angles[0]
    for f in range(1, len(angles)):
        prev = out[f - 1]
        options = np.stack([angles[f], other[f]])  # (2, J, 3)
        options += 360.0 * np.round((prev - options) / 360.0)
        jumps = np.abs(options - prev).sum(axis=2)  # (2, J)
        out[f] = np.where((jumps[1] < jumps[0])[:, None], options[1], options[0])
    return out


def _euler_values(joints: list[BvhJoint], rotations: Mapping[str, Rotation]) -> FloatArray:
    """Channel values (F, n_channels) with the root position channels left at zero."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*[Gg]imbal lock.*")
        raw = [rotations[j.name].as_euler(j.rotation_order, degrees=True) for j in joints]
    angles = _continuous_euler(np.stack(raw, axis=1).astype(np.float64))
    columns: list[FloatArray] = []
    for j, joint in enumerate(joints):
        if joint.parent < 0:
            columns.append(np.zeros((len(angles), 3)))
        columns.append(angles[:, j])
    return np.concatenate(columns, axis=1)


def _foot_points(clip: BvhClip, heel: FloatArray) -> FloatArray:
    """Ankle, ball, toe tip and heel of the left then the right foot, relative to the clip's
    root channels. Returns shape (F, 8, 3)."""
    world_r, world_p = global_transforms(clip)
    points: list[FloatArray] = []
    for side, _ in SIDES:
        foot, ball = _INDEX[f"foot_{side}"], _INDEX[f"ball_{side}"]
        toe = clip.joints[ball].end_site
        assert toe is not None
        points += [
            world_p[:, foot],
            world_p[:, ball],
            world_p[:, ball] + world_r[:, ball] @ toe,
            world_p[:, foot] + world_r[:, foot] @ heel,
        ]
    return np.stack(points, axis=1)


_POINTS_PER_FOOT = 4
_PLANTED_POINTS = (1, 2)
"""Ball and toe: what stays on the floor when a planted foot rises onto its toes."""


def _root_track(
    points: FloatArray,
    motion: _Motion,
    dt: float,
    heading: FloatArray,
    start_xz: tuple[float, float],
) -> FloatArray:
    """Root positions (F, 3) that put the feet on the floor and keep the support from sliding.

    Parameters
    ----------
    points : ndarray of shape (F, 8, 3)
        Foot points relative to a root at the origin.
    heading : ndarray of shape (3,)
        Unit forward direction of the clip, for the airborne drift.
    """
    n = len(points)
    flight = np.zeros(n) if motion.flight is None else motion.flight
    height = flight - points[:, :, 1].min(axis=1)
    moves = np.diff(points[:, :, [0, 2]], axis=0)
    foot_moves = []
    for i in range(len(SIDES)):
        cols = slice(i * _POINTS_PER_FOOT, (i + 1) * _POINTS_PER_FOOT)
        if motion.rolling:
            lowest = points[:-1, cols, 1].argmin(axis=1)
            foot_moves.append(moves[:, cols][np.arange(n - 1), lowest])
        else:
            foot_moves.append(moves[:, cols][:, list(_PLANTED_POINTS)].mean(axis=1))
    weights = motion.support[:-1]
    total = weights.sum(axis=1)
    steps = (
        -np.einsum("fs,sfc->fc", weights, np.stack(foot_moves)) / np.maximum(total, 1e-9)[:, None]
    )
    airborne = (total <= 0) | (flight[:-1] > 0) | (flight[1:] > 0)
    if airborne.any():
        if motion.flight_speed is not None:
            velocity = motion.flight_speed * heading[[0, 2]]
        elif (~airborne).any():
            velocity = steps[~airborne].mean(axis=0) / dt
        else:
            velocity = np.zeros(2)
        steps[airborne] = velocity * dt
    xz = np.asarray(start_xz) + np.concatenate([np.zeros((1, 2)), np.cumsum(steps, axis=0)])
    return np.stack([xz[:, 0], height, xz[:, 1]], axis=1)


def generate_clip(label: str, rng: np.random.Generator) -> BvhClip:
    """One clip of ``label`` by a freshly drawn performer.

    Parameters
    ----------
    label : str
        One of ``CLASSES``.
    rng : numpy.random.Generator
        The only source of randomness (the clip is a function of its state).

    Returns
    -------
    BvhClip
        22 joints (``JOINT_NAMES``), 2-4 s at 30 or 60 fps, in cm, Y up, on the floor.
    """
    if label not in _GENERATORS:
        raise ValueError(f"unknown class {label!r}, expected one of {', '.join(CLASSES)}")
    perf = _sample_performer(rng)
    body = _build_body(perf)
    n_frames = round(perf.duration * perf.fps)
    dt = 1.0 / perf.fps
    t: FloatArray = np.arange(n_frames, dtype=np.float64) * dt
    ctx = _Context(
        tau=_motion_time(t, perf.speed, rng), amplitude=perf.amplitude, rng=rng, body=body
    )
    motion = _GENERATORS[label](ctx)
    rotations = _joint_rotations(_complete(motion.curves, n_frames))
    _style_noise(rotations, t, motion.noise, rng)
    heading = _rot("y", perf.heading_deg)
    rotations["pelvis"] = heading * rotations["pelvis"]
    values = _euler_values(body.joints, rotations)
    clip = BvhClip(joints=body.joints, values=values, frame_time=dt)
    forward = np.asarray(heading.apply([0.0, 0.0, 1.0]), dtype=np.float64)
    root = _root_track(_foot_points(clip, body.heel), motion, dt, forward, perf.start_xz)
    values[:, :3] = root
    return BvhClip(joints=body.joints, values=np.round(values, DECIMALS) + 0.0, frame_time=dt)


@dataclass(frozen=True)
class SampleClip:
    """One generated file of the library."""

    path: Path
    label: str
    frames: int
    fps: float


def _jobs(clips_per_class: int) -> Iterator[tuple[int, str, int]]:
    for c, label in enumerate(CLASSES):
        for i in range(clips_per_class):
            yield c, label, i


def generate_library(
    out_dir: Path, *, clips_per_class: int = 6, seed: int = 0, progress: bool = False
) -> list[SampleClip]:
    """Write a labelled library: ``<label>_<nn>.bvh`` files and ``labels.csv`` (``file,label``).

    Parameters
    ----------
    out_dir : Path
        Created if missing; existing files of the same names are overwritten.
    clips_per_class : int
        At least 1.
    seed : int
        Non-negative; clip ``i`` of class ``c`` depends only on ``(seed, c, i)``.
    progress : bool
        Show a rich progress bar.

    Returns
    -------
    list of SampleClip
        In ``CLASSES`` order, then by number.
    """
    if clips_per_class < 1:
        raise ValueError(f"clips_per_class must be at least 1, got {clips_per_class}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = list(_jobs(clips_per_class))
    samples: list[SampleClip] = []
    for c, label, i in track(jobs, description="Generating clips", disable=not progress):
        clip = generate_clip(label, np.random.default_rng([seed, c, i]))
        path = write_bvh(clip, out_dir / f"{label}_{i:02d}.bvh")
        samples.append(SampleClip(path=path, label=label, frames=clip.n_frames, fps=clip.fps))
    with (out_dir / "labels.csv").open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(["file", "label"])
        writer.writerows([s.path.name, s.label] for s in samples)
    return samples
