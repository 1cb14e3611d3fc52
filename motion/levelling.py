"""Levelling a tilted camera: the floor's up direction of a recording, found from the skeleton.

A Kinect is rarely level: MSR Action3D's skeletons lean by about 15-25°, UTKinect's by 5-10°.
Up-axis detection (:func:`motion.units.detect_up_axis`) only picks the nearest axis; this module
estimates the remaining tilt so normalisation can rotate it away. Three cues, in order of trust:

``floor-plane``
    The Kinect SDK's floor clip plane ``[a, b, c, d]`` (``a·x + b·y + c·z + d = 0`` in camera
    space, the normal ``(a, b, c)`` pointing up), when the recording carries one
    (see ``docs/formats.md``). Taken as it is, confidence 1.
``feet``
    The feet's support plane over the recording: in every frame the lower foot (relative to the
    current estimate) is taken as standing on the floor, a plane is fitted to those points by
    total least squares, lifted feet and outliers are trimmed, and the fit is repeated. A walk
    spreads the points over metres and pins the plane well along its path; a subject standing
    still spreads them over a stance width only.
``trunk``
    The mean trunk direction (HipCenter → ShoulderCenter) over the upright frames (both legs
    nearly straight and below the hips). People stand within a few degrees of vertical, so this
    cue has a floor of uncertainty (:data:`TRUNK_POSTURE_SD_DEG`) however many frames there are.

The feet and trunk cues are fused in the tilt plane (the horizontal components of the up
vector) by their information matrices, so a walk's plane decides the tilt along the path and the
trunk across it. The result's standard deviation gives the confidence; below
:data:`MIN_CONFIDENCE`, beyond :data:`MAX_TILT_DEG`, or with fewer than :data:`MIN_FRAMES` usable
frames (a seated subject has no upright frame and no spread of the feet) the estimate is not used
and normalisation falls back to the up axis alone, saying why.

All positions here are already Y up (after :func:`motion.units.detect_up_axis`), in centimetres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from motion import skeleton
from motion.clip import FloatArray

LevellingSource = Literal["floor-plane", "feet", "trunk", "none"]
SOURCES: tuple[LevellingSource, ...] = ("floor-plane", "feet", "trunk", "none")

MIN_FRAMES = 10
"""Fewer usable frames than this: no estimate."""
MAX_TILT_DEG = 35.0
"""A larger tilt is not a camera's lean but a misread body (or a lying subject): not used."""
MIN_CONFIDENCE = 0.4
"""Estimates below this confidence are reported but not applied."""
CONFIDENCE_SD_DEG = 3.0
"""The estimate's standard deviation at which the confidence is 0.5: ``1 / (1 + (sd / this)²)``."""
TRUNK_POSTURE_SD_DEG = 3.0
"""How far an upright trunk is from the vertical, as a standard deviation (posture, not noise)."""
FEET_NOISE_FLOOR_CM = 1.5
"""The smallest residual the feet fit may claim (Kinect foot joints are never better)."""
FEET_FRAMES_PER_SAMPLE = 4
"""Consecutive contact points are correlated (a stance lasts several frames): n_eff = n / this."""
UPRIGHT_STRAIGHTNESS = 0.9
"""Hip-to-ankle distance over thigh + shank length above which a leg counts as straight."""
UPRIGHT_TRUNK_DEG = 20.0
"""Largest angle between the trunk and the legs' axis in an upright frame."""
FEET_MIN_SPREAD_CM = 15.0
"""The contact points' spread (standard deviation along their longest direction) below which
the feet give no plane (a subject standing still)."""
FEET_AGREEMENT_DEG = 15.0
"""A feet plane further than this from the body axis is a misfit (feet out of view): dropped."""
_TRIM_SIGMAS = 2.5
_ITERATIONS = 4

_I = skeleton.INDEX
_FEET = (_I["FootLeft"], _I["FootRight"])
_LEGS = (
    (_I["HipLeft"], _I["KneeLeft"], _I["AnkleLeft"]),
    (_I["HipRight"], _I["KneeRight"], _I["AnkleRight"]),
)


@dataclass(frozen=True)
class Cue:
    """One cue's estimate of the up direction.

    Attributes
    ----------
    up : ndarray of shape (3,)
        Unit vector, Y-up coordinates.
    information : ndarray of shape (2, 2)
        Inverse covariance of the up vector's (x, z) components (rad⁻²).
    samples : int
        Frames (trunk) or contact points (feet) behind it.
    """

    up: FloatArray
    information: FloatArray
    samples: int

    @property
    def tilt_deg(self) -> float:
        return _tilt_deg(self.up)

    @property
    def sd_deg(self) -> float:
        """The largest standard deviation of the tilt (degrees); inf if a direction is free."""
        return _sd_deg(self.information)


@dataclass(frozen=True)
class Levelling:
    """The tilt found in a recording and the rotation that levels it.

    Attributes
    ----------
    rotation : ndarray of shape (3, 3)
        Applied as ``levelled = positions @ rotation.T`` (identity when not applied): the
        smallest rotation taking ``up`` onto +Y, so it adds no turn about the vertical.
    up : ndarray of shape (3,)
        The up direction found, in the Y-up coordinates before levelling.
    tilt_deg : float
        Angle between ``up`` and +Y.
    source : {"floor-plane", "feet", "trunk", "none"}
        The cue that decided (the one carrying most information; "none" without an estimate).
    confidence : float
        In [0, 1]; 1 for the SDK's floor plane.
    applied : bool
    note : str
        Why it was (not) applied, in words.
    cues : dict of str to dict
        Each cue's own tilt, standard deviation and sample count (JSON-able).
    """

    rotation: FloatArray = field(default_factory=lambda: np.eye(3))
    up: FloatArray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    tilt_deg: float = 0.0
    source: LevellingSource = "none"
    confidence: float = 0.0
    applied: bool = False
    note: str = "not estimated"
    cues: dict[str, dict[str, float | int | None]] = field(default_factory=dict)

    def as_dict(self) -> dict[str, object]:
        """What ``mocap info`` reports."""
        return {
            "applied": self.applied,
            "tilt_deg": round(self.tilt_deg, 2),
            "source": self.source,
            "confidence": round(self.confidence, 3),
            "up": [round(float(v), 5) for v in self.up],
            "note": self.note,
            "cues": self.cues,
        }

    def not_applied(self, note: str) -> Levelling:
        """The same estimate, reported but not applied."""
        return Levelling(
            up=self.up,
            tilt_deg=self.tilt_deg,
            source=self.source,
            confidence=self.confidence,
            applied=False,
            note=note,
            cues=self.cues,
        )


def _unit(v: FloatArray) -> FloatArray:
    return np.asarray(v / np.linalg.norm(v), dtype=np.float64)


def _tilt_deg(up: FloatArray) -> float:
    return math.degrees(math.acos(float(np.clip(_unit(up)[1], -1.0, 1.0))))


def _sd_deg(information: FloatArray) -> float:
    smallest = float(np.linalg.eigvalsh(information)[0])
    return math.degrees(1.0 / math.sqrt(smallest)) if smallest > 1e-12 else math.inf


def rotation_to_y(up: FloatArray) -> FloatArray:
    """The smallest rotation taking the unit vector ``up`` onto +Y (Rodrigues), shape (3, 3).

    Its axis is horizontal (``up × Y``), so a heading is kept.
    """
    u = _unit(np.asarray(up, dtype=np.float64))
    y = np.array([0.0, 1.0, 0.0])
    axis = np.cross(u, y)
    s, c = float(np.linalg.norm(axis)), float(u @ y)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.asarray(np.eye(3) + s * cross + (1.0 - c) * cross @ cross, dtype=np.float64)


def floor_plane_cue(normal: FloatArray) -> Cue | None:
    """The SDK floor plane's normal as a cue (None when it is zero: the SDK found no floor).

    Parameters
    ----------
    normal : ndarray of shape (3,)
        ``(a, b, c)`` of the plane, already in Y-up coordinates.
    """
    n = np.asarray(normal, dtype=np.float64)
    length = float(np.linalg.norm(n))
    if not math.isfinite(length) or length < 1e-9:
        return None
    up = n / length
    if up[1] < 0:  # a plane written with the normal pointing down
        up = -up
    return Cue(up=up, information=np.eye(2) * 1e8, samples=1)


def _usable(
    positions: FloatArray, missing: NDArray[np.bool_] | None, joints: list[int]
) -> NDArray[np.bool_]:
    ok = np.all(np.isfinite(positions[:, joints]), axis=(1, 2))
    if missing is not None:
        ok &= ~missing[:, joints].any(axis=1)
    return np.asarray(ok, dtype=np.bool_)


def upright_frames(
    positions: FloatArray, missing: NDArray[np.bool_] | None = None
) -> NDArray[np.bool_]:
    """Frames standing upright: both legs nearly straight below the hips, the trunk in line.

    A leg is straight when its hip-to-ankle distance is at least :data:`UPRIGHT_STRAIGHTNESS`
    of thigh + shank; the trunk (HipCenter → ShoulderCenter) must be within
    :data:`UPRIGHT_TRUNK_DEG` of the legs' axis (mid-ankles → HipCenter), which leaves out
    bending over with straight legs. A seated subject has no upright frame.

    Parameters
    ----------
    positions : ndarray of shape (n_frames, 20, 3), Y up
    missing : ndarray of shape (n_frames, 20) of bool, optional

    Returns
    -------
    ndarray of shape (n_frames,) of bool
    """
    joints = [j for leg in _LEGS for j in leg] + [_I["HipCenter"], _I["ShoulderCenter"]]
    ok = _usable(positions, missing, joints)
    with np.errstate(invalid="ignore", divide="ignore"):
        for hip, knee, ankle in _LEGS:
            h, k, a = positions[:, hip], positions[:, knee], positions[:, ankle]
            chain = np.linalg.norm(k - h, axis=1) + np.linalg.norm(a - k, axis=1)
            reach = np.linalg.norm(a - h, axis=1)
            ok &= np.nan_to_num(reach / chain) >= UPRIGHT_STRAIGHTNESS
            ok &= np.nan_to_num(h[:, 1] - a[:, 1]) >= 0.7 * np.nan_to_num(reach)
        ankles = positions[:, [_LEGS[0][2], _LEGS[1][2]]].mean(axis=1)
        legs = positions[:, _I["HipCenter"]] - ankles
        trunk = positions[:, _I["ShoulderCenter"]] - positions[:, _I["HipCenter"]]
        cos = np.sum(legs * trunk, axis=1) / (
            np.linalg.norm(legs, axis=1) * np.linalg.norm(trunk, axis=1)
        )
        ok &= np.nan_to_num(cos) >= math.cos(math.radians(UPRIGHT_TRUNK_DEG))
        ok &= np.nan_to_num(legs[:, 1]) > 0
    return np.asarray(ok, dtype=np.bool_)


def trunk_cue(positions: FloatArray, missing: NDArray[np.bool_] | None = None) -> Cue | None:
    """The body's axis over the upright frames: from the feet to the centre of the joints.

    Measured on the level Bandai-Namco takes, this axis (standing balance keeps the centre of
    mass above the feet) is nearer the vertical than HipCenter → ShoulderCenter (median 2.6°
    against 4.4°, 90th percentile 4.6° against 10°), and on MSR Action3D the trunk leans by
    ≈25° against the legs, so the trunk alone would read a posture as a tilt.

    Parameters
    ----------
    positions : ndarray of shape (n_frames, 20, 3), Y up
    missing : ndarray of shape (n_frames, 20) of bool, optional

    Returns
    -------
    Cue or None
        None with fewer than :data:`MIN_FRAMES` upright frames.
    """
    upright = upright_frames(positions, missing)
    if int(upright.sum()) < MIN_FRAMES:
        return None
    body = positions[upright]
    support = body[:, [*_FEET, _LEGS[0][2], _LEGS[1][2]]].mean(axis=1)
    axis = body.mean(axis=1) - support
    length = np.linalg.norm(axis, axis=1, keepdims=True)
    good = length[:, 0] > 1e-6
    axis = axis[good] / length[good]
    if len(axis) < MIN_FRAMES:
        return None
    up = _unit(axis.mean(axis=0))
    spread = float(np.sqrt(np.mean(np.sum((axis - up) ** 2, axis=1))))
    variance = math.radians(TRUNK_POSTURE_SD_DEG) ** 2 + spread**2 / len(axis)
    return Cue(up=up, information=np.eye(2) / variance, samples=len(axis))


def _basis(up: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Two horizontal unit vectors orthogonal to ``up``, close to +X and +Z."""
    e1 = _unit(np.cross(up, np.array([0.0, 0.0, 1.0])))
    e2 = _unit(np.cross(e1, up))
    return e1, e2


def feet_cue(
    positions: FloatArray, missing: NDArray[np.bool_] | None = None, start: FloatArray | None = None
) -> Cue | None:
    """The feet's support plane over the recording (iterated, trimmed total least squares).

    Parameters
    ----------
    positions : ndarray of shape (n_frames, 20, 3), Y up, cm
    missing : ndarray of shape (n_frames, 20) of bool, optional
    start : ndarray of shape (3,), optional
        First guess of the up direction (default +Y).

    Returns
    -------
    Cue or None
        None with fewer than :data:`MIN_FRAMES` frames with both feet.
    """
    ok = _usable(positions, missing, list(_FEET))
    feet = positions[ok][:, list(_FEET)]  # (n, 2, 3)
    if len(feet) < MIN_FRAMES:
        return None
    up = _unit(np.asarray(start if start is not None else [0.0, 1.0, 0.0], dtype=np.float64))
    keep = np.ones(len(feet), dtype=bool)
    offset = 0.0
    points = feet[:, 0]
    for iteration in range(_ITERATIONS):
        heights = feet @ up  # (n, 2)
        points = feet[np.arange(len(feet)), np.argmin(heights, axis=1)]
        residual = points @ up - offset
        if iteration > 0:
            scale = max(1.4826 * float(np.median(np.abs(residual[keep]))), FEET_NOISE_FLOOR_CM)
            keep = np.abs(residual) <= _TRIM_SIGMAS * scale
        if keep.sum() < MIN_FRAMES:
            return None
        chosen = points[keep]
        centre = chosen.mean(axis=0)
        _, _, vt = np.linalg.svd(chosen - centre, full_matrices=False)
        normal = vt[2] if vt[2] @ up >= 0 else -vt[2]
        if _tilt_deg(normal) > 2 * MAX_TILT_DEG:
            return None
        up, offset = _unit(normal), float(centre @ _unit(normal))
    chosen = points[keep]
    centre = chosen.mean(axis=0)
    residual = (chosen - centre) @ up
    sigma = max(float(np.sqrt(np.mean(residual**2))), FEET_NOISE_FLOOR_CM)
    n_eff = max(1.0, len(chosen) / FEET_FRAMES_PER_SAMPLE)
    # The tilt about a horizontal direction is pinned by the spread of the points across it:
    # var(slope along e) = σ² / (n_eff · var(points along e)).
    e1, e2 = _basis(up)
    spread = chosen - centre
    if float(np.linalg.svd(spread, compute_uv=False)[0]) / math.sqrt(len(chosen)) < (
        FEET_MIN_SPREAD_CM
    ):
        return None
    cov = np.array([[np.mean((spread @ a) * (spread @ b)) for b in (e1, e2)] for a in (e1, e2)])
    # The (x, z) components of up move with the slopes along e1 and e2.
    to_xz = np.array([[e1[0], e2[0]], [e1[2], e2[2]]])
    information_e = cov * n_eff / sigma**2
    inv = np.linalg.pinv(to_xz)
    information = inv.T @ information_e @ inv
    return Cue(up=up, information=information, samples=int(keep.sum()))


def _xz(up: FloatArray) -> FloatArray:
    return np.array([up[0], up[2]])


def _from_xz(t: FloatArray) -> FloatArray:
    r2 = float(t @ t)
    if r2 >= 1.0:
        return _unit(np.array([t[0], 1e-6, t[1]]))
    return np.array([t[0], math.sqrt(1.0 - r2), t[1]])


def _confidence(sd_deg: float) -> float:
    if not math.isfinite(sd_deg):
        return 0.0
    return 1.0 / (1.0 + (sd_deg / CONFIDENCE_SD_DEG) ** 2)


def _cue_report(cue: Cue | None) -> dict[str, float | int | None]:
    if cue is None:
        return {"tilt_deg": None, "sd_deg": None, "samples": 0}
    sd = cue.sd_deg
    return {
        "tilt_deg": round(cue.tilt_deg, 2),
        "sd_deg": round(sd, 2) if math.isfinite(sd) else None,
        "samples": cue.samples,
    }


def estimate_levelling(
    positions: FloatArray,
    *,
    missing: NDArray[np.bool_] | None = None,
    floor_normal: FloatArray | None = None,
) -> Levelling:
    """The up direction of a recording and the rotation levelling it (not yet applied).

    Never raises on data: a recording without a usable estimate gets ``source="none"``,
    the identity and a note.

    Parameters
    ----------
    positions : ndarray of shape (n_frames, 20, 3)
        Y up (nearest axis), centimetres.
    missing : ndarray of shape (n_frames, 20) of bool, optional
        Joints that were missing in the source (interpolated), left out of the fits.
    floor_normal : ndarray of shape (3,), optional
        The SDK floor plane's normal in the same Y-up coordinates.

    Returns
    -------
    Levelling
        ``applied`` is True when the estimate is usable (confidence ≥ :data:`MIN_CONFIDENCE`,
        tilt ≤ :data:`MAX_TILT_DEG`); the caller decides whether to use it.
    """
    pos = np.asarray(positions, dtype=np.float64)
    if floor_normal is not None and (plane := floor_plane_cue(floor_normal)) is not None:
        cues = {"floor-plane": _cue_report(plane)}
        if plane.tilt_deg > MAX_TILT_DEG:
            return Levelling(
                up=plane.up,
                tilt_deg=plane.tilt_deg,
                source="floor-plane",
                confidence=1.0,
                note=f"floor plane tilted {plane.tilt_deg:.1f}° (> {MAX_TILT_DEG:g}°): not used",
                cues=cues,
            )
        return Levelling(
            rotation=rotation_to_y(plane.up),
            up=plane.up,
            tilt_deg=plane.tilt_deg,
            source="floor-plane",
            confidence=1.0,
            applied=True,
            note="applied: the sensor's floor clip plane",
            cues=cues,
        )
    if pos.ndim != 3 or pos.shape[0] < MIN_FRAMES:
        n = pos.shape[0] if pos.ndim == 3 else 0
        return Levelling(note=f"no usable floor: {n} frames (fewer than {MIN_FRAMES})")
    with np.errstate(all="ignore"):
        trunk = trunk_cue(pos, missing)
        feet = feet_cue(pos, missing, start=trunk.up if trunk is not None else None)
    cues = {"feet": _cue_report(feet), "trunk": _cue_report(trunk)}
    if feet is not None and trunk is not None:
        apart = math.degrees(math.acos(float(np.clip(feet.up @ trunk.up, -1.0, 1.0))))
        if apart > FEET_AGREEMENT_DEG:
            cues["feet"]["dropped"] = 1
            feet = None
    found = [(name, c) for name, c in (("feet", feet), ("trunk", trunk)) if c is not None]
    if not found:
        return Levelling(note="no usable floor: no upright frame and no feet to fit", cues=cues)
    information = sum((c.information for _, c in found), np.zeros((2, 2)))
    weighted = sum((c.information @ _xz(c.up) for _, c in found), np.zeros(2))
    if float(np.linalg.eigvalsh(information)[0]) <= 1e-12:
        return Levelling(note="no usable floor: the cues leave the tilt free", cues=cues)
    up = _unit(_from_xz(np.asarray(np.linalg.solve(information, weighted), dtype=np.float64)))
    sd = _sd_deg(information)
    source: LevellingSource = max(found, key=lambda nc: float(np.trace(nc[1].information)))[0]  # type: ignore[assignment]
    estimate = Levelling(
        rotation=rotation_to_y(up),
        up=up,
        tilt_deg=_tilt_deg(up),
        source=source,
        confidence=_confidence(sd),
        applied=True,
        note=f"applied: levelled from {' and '.join(n for n, _ in found)} (sd {sd:.1f}°)",
        cues=cues,
    )
    if estimate.confidence < MIN_CONFIDENCE:
        return estimate.not_applied(
            f"no usable floor: confidence {estimate.confidence:.2f} < {MIN_CONFIDENCE:g} "
            f"(sd {sd:.1f}°)"
        )
    if estimate.tilt_deg > MAX_TILT_DEG:
        return estimate.not_applied(
            f"tilt {estimate.tilt_deg:.1f}° beyond {MAX_TILT_DEG:g}°: not a camera's lean"
        )
    return estimate
