"""Joint centres from optical markers: Plug-in Gait names (and the OpenSim models' spellings).

A TRC file of markers has no joints. :func:`joints_from_markers` estimates the 20 common joints
frame by frame from the markers a set provides, each by a published or conventional method,
and returns them as named points that the ``kinect_v1`` table maps one to one:

- **hips**: Harrington et al. 2007 (J Biomech 40:595), from the four pelvis markers (``LASI``,
  ``RASI``, ``LPSI``, ``RPSI``; or ``SACR`` for both PSIS); ``HipCenter`` between the hips;
- **knees, ankles, elbows**: the midpoint of the lateral and medial markers when both exist
  (``LKNE``/``LKNM``, ``LANK``/``LMED``, ``LELB``/``LMEL``); else Plug-in Gait's chord function:
  the centre lies at half the joint's width plus the marker's radius from the lateral marker,
  at a right angle to the segment above (widths from the subject unless given: knee 0.057 H,
  ankle 0.04 H, elbow 0.04 H, H the standing height estimated from the markers);
- **shoulders**: the acromion marker (``LSHO``) moved down the thorax by 0.023 H plus a marker
  radius; **wrists**: between ``LWRA`` and ``LWRB``; **hands**: ``LFIN``; **feet**: ``LTOE``;
- **trunk and head**: ``ShoulderCenter`` between ``C7`` and ``CLAV``, ``Spine`` between ``T10``
  and ``STRN``, ``Head`` the centroid of the four head markers.

A set that covers only part of the body (an arm, a leg) gives the joints it can and leaves the
others missing, so the mapping's error names them. All coordinates stay in the file's units; the
constants in millimetres are converted with :data:`motion.units.CM_PER_UNIT`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from motion.clip import FloatArray, PointMotion
from motion.units import CM_PER_UNIT

SKULL_BASE_BELOW_HEADBAND = 0.06
PELVIS_ABOVE_HIPS = 0.035
MARKER_RADIUS_MM = 7.0
"""Plug-in Gait's default marker diameter is 14 mm."""

_ALIASES: dict[str, tuple[str, ...]] = {
    "LASI": ("L.ASIS", "LASIS"),
    "RASI": ("R.ASIS", "RASIS"),
    "LPSI": ("L.PSIS", "LPSIS"),
    "RPSI": ("R.PSIS", "RPSIS"),
    "SACR": ("V.SACRAL", "SACRUM"),
    "LKNE": ("L.KNEE.LAT", "L.KNEE", "LLFC", "LKNEE"),
    "RKNE": ("R.KNEE.LAT", "R.KNEE", "RLFC", "RKNEE"),
    "LKNM": ("L.KNEE.MED", "LMKNE", "LMFC"),
    "RKNM": ("R.KNEE.MED", "RMKNE", "RMFC"),
    "LANK": ("L.ANKLE.LAT", "L.ANKLE", "LLMAL"),
    "RANK": ("R.ANKLE.LAT", "R.ANKLE", "RLMAL"),
    "LMED": ("L.ANKLE.MED", "LMMA", "LMMAL"),
    "RMED": ("R.ANKLE.MED", "RMMA", "RMMAL"),
    "LTHI": ("L.THIGH.UPPER", "L.THIGH"),
    "RTHI": ("R.THIGH.UPPER", "R.THIGH"),
    "LTIB": ("L.SHANK.UPPER", "L.SHANK"),
    "RTIB": ("R.SHANK.UPPER", "R.SHANK"),
    "LTOE": ("L.TOE.TIP", "L.TOE", "L.MT2"),
    "RTOE": ("R.TOE.TIP", "R.TOE", "R.MT2"),
    "LSHO": ("L.ACROMIUM", "L.ACROMION", "L.SHOULDER"),
    "RSHO": ("R.ACROMIUM", "R.ACROMION", "R.SHOULDER"),
    "LELB": ("L.ELBOW.LAT", "L.ELBOW", "LLEL"),
    "RELB": ("R.ELBOW.LAT", "R.ELBOW", "RLEL"),
    "LMEL": ("L.ELBOW.MED", "LMEPI"),
    "RMEL": ("R.ELBOW.MED", "RMEPI"),
    "LWRA": ("L.WRIST.RAD", "L.RADIUS", "LRSP"),
    "RWRA": ("R.WRIST.RAD", "R.RADIUS", "RRSP"),
    "LWRB": ("L.WRIST.ULN", "L.ULNA", "LUSP"),
    "RWRB": ("R.WRIST.ULN", "R.ULNA", "RUSP"),
    "LFIN": ("L.HAND", "L.MH3"),
    "RFIN": ("R.HAND", "R.MH3"),
}
PELVIS = ("LASI", "RASI")

Markers = dict[str, FloatArray]
"""Marker name (canonical) → positions (n_frames, 3)."""


def canonical_markers(points: PointMotion) -> Markers:
    """The points whose names are markers of the set, under their Plug-in Gait names."""
    by_name = {n.rsplit(":", 1)[-1].strip().upper(): i for i, n in enumerate(points.names)}
    out: Markers = {}
    for name in ("LFHD", "RFHD", "LBHD", "RBHD", "C7", "T10", "CLAV", "STRN", *_ALIASES):
        for alias in (name, *_ALIASES.get(name, ())):
            if alias in by_name:
                out[name] = points.positions[:, by_name[alias]]
                break
    return out


def is_marker_set(markers: Markers) -> bool:
    """Whether canonical markers are a set this module reads (both ASIS markers)."""
    return all(m in markers for m in PELVIS)


def _unit(v: FloatArray) -> FloatArray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.asarray(np.divide(v, n, out=np.zeros_like(v), where=n > 0), dtype=np.float64)


def _mid(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.asarray(0.5 * (a + b), dtype=np.float64)


def chord(
    top: FloatArray,
    wand: FloatArray,
    lateral: FloatArray,
    offset: float,
    toward: FloatArray | None = None,
) -> FloatArray:
    """Plug-in Gait's chord function: the joint centre ``j`` with ``|j − lateral| = offset``,
    ``(top − j) ⟂ (lateral − j)``, in the plane of ``top``, ``wand`` and ``lateral``, on the
    side away from the wand (or, given ``toward``, on the side of that point).

    Parameters
    ----------
    top, wand, lateral : ndarray of shape (n_frames, 3)
    offset : float
    toward : ndarray of shape (n_frames, 3), optional

    Returns
    -------
    ndarray of shape (n_frames, 3)
    """
    axis = top - lateral
    length = np.linalg.norm(axis, axis=1, keepdims=True)
    along = _unit(axis)
    # The plane's direction perpendicular to the top-lateral line, pointing away from the wand.
    side = (wand - lateral) if toward is None else (lateral - toward)
    side = side - np.sum(side * along, axis=1, keepdims=True) * along
    away = -_unit(side)
    # Thales: j on the circle with diameter top-lateral, at ``offset`` from ``lateral``.
    d = np.minimum(offset, 0.999 * length)
    cos = d / np.where(length > 0, length, 1.0)
    sin = np.sqrt(np.clip(1.0 - cos**2, 0.0, 1.0))
    return np.asarray(lateral + d * (cos * along + sin * away), dtype=np.float64)


def hinge(
    top: FloatArray,
    bottom: FloatArray,
    lateral: FloatArray,
    offset: float,
    *,
    sign: float,
    toward: FloatArray,
) -> FloatArray:
    """A hinge's centre from its lateral marker: ``offset`` inwards along the hinge's axis.

    The axis is ``sign · (bottom − c) × (top − c)`` (a hinge flexes one way, so its lateral
    side is fixed: ``sign`` is +1 for the right arm, -1 for the left), found by a few
    fixed-point steps from ``c`` = the marker moved towards ``toward``; a straight limb, which
    has no plane, keeps that first guess.

    Parameters
    ----------
    top, bottom, lateral, toward : ndarray of shape (n_frames, 3)
    offset : float
    sign : float
    """
    guess = lateral + offset * _unit(toward - lateral)
    centre = guess
    for _ in range(6):
        normal = sign * np.cross(bottom - centre, top - centre)
        size = np.linalg.norm(normal, axis=1, keepdims=True)
        limbs = np.linalg.norm(top - centre, axis=1, keepdims=True) * np.linalg.norm(
            bottom - centre, axis=1, keepdims=True
        )
        centre = np.where(size > 0.01 * limbs, lateral - offset * _unit(normal), guess)
    return np.asarray(centre, dtype=np.float64)


@dataclass(frozen=True)
class _Pelvis:
    """The pelvis frame of its markers: ASIS midpoint, unit axes, width and depth (per frame)."""

    origin: FloatArray
    right: FloatArray
    forward: FloatArray
    up: FloatArray
    width: FloatArray
    depth: FloatArray


def _pelvis(m: Markers) -> _Pelvis | None:
    """The pelvis frame, or None without both ASIS and the PSIS (or sacrum) markers."""
    back = _mid(m["LPSI"], m["RPSI"]) if "LPSI" in m and "RPSI" in m else m.get("SACR")
    if back is None or not all(k in m for k in PELVIS):
        return None
    origin = _mid(m["LASI"], m["RASI"])
    right = _unit(m["RASI"] - m["LASI"])
    forward = origin - back
    forward = _unit(forward - np.sum(forward * right, axis=1, keepdims=True) * right)
    return _Pelvis(
        origin=origin,
        right=right,
        forward=forward,
        up=np.cross(right, forward),  # right × anterior = superior in a right-handed frame
        width=np.linalg.norm(m["RASI"] - m["LASI"], axis=1, keepdims=True),
        depth=np.linalg.norm(origin - back, axis=1, keepdims=True),
    )


def _harrington(pelvis: _Pelvis, mm: float) -> tuple[FloatArray, FloatArray]:
    """Left and right hip centres."""
    origin, right, forward, up = pelvis.origin, pelvis.right, pelvis.forward, pelvis.up
    width, depth = pelvis.width, pelvis.depth
    x = -0.24 * depth - 9.9 * mm
    y = -0.30 * width - 10.9 * mm
    z = 0.33 * width + 7.3 * mm
    base = origin + x * forward + y * up
    return base - z * right, base + z * right


def joints_from_markers(
    points: PointMotion, markers: Markers | None = None
) -> tuple[PointMotion, dict[str, str]]:
    """Estimated joint centres under ``kinect_v1`` names, and the method of each.

    Parameters
    ----------
    points : PointMotion
        Markers, positions of shape (n_frames, n_markers, 3).
    markers : dict, optional
        ``canonical_markers(points)``, when the caller has it already.

    Returns
    -------
    PointMotion
        One point per joint the markers allow, ``skeleton="kinect_v1"``, tracking 1 (derived).
    dict of str to str
        Common joint name → how it was estimated.
    """
    m = canonical_markers(points) if markers is None else markers
    mm = 0.1 / CM_PER_UNIT.get(points.units or "mm", 0.1)  # source units per millimetre
    out: dict[str, FloatArray] = {}
    how: dict[str, str] = {}

    def put(joint: str, value: FloatArray | None, method: str) -> None:
        if value is not None:
            out[joint], how[joint] = value, method

    height = _height(m, mm)
    pelvis = _pelvis(m)
    if pelvis is not None:
        left, right = _harrington(pelvis, mm)
        put("HipLeft", left, "Harrington 2007 from the pelvis markers")
        put("HipRight", right, "Harrington 2007 from the pelvis markers")
        # The common HipCenter is the pelvis's root joint (BVH rigs' Hips), about 0.035 H above
        # the line between the hip centres.
        put(
            "HipCenter",
            _mid(left, right) + PELVIS_ABOVE_HIPS * height * pelvis.up,
            "0.035 H above the hip centres' midpoint",
        )
    for side, s in (("Left", "L"), ("Right", "R")):
        _limb_joints(m, side, s, out, how, mm, height)
    if "C7" in m and "CLAV" in m:
        put("ShoulderCenter", _mid(m["C7"], m["CLAV"]), "between C7 and CLAV")
    if "T10" in m and "STRN" in m:
        put("Spine", _mid(m["T10"], m["STRN"]), "between T10 and STRN")
    head = [m[k] for k in ("LFHD", "RFHD", "LBHD", "RBHD") if k in m]
    if len(head) == 4:
        centroid = np.mean(head, axis=0)
        # The common skeleton's Head is the skull's base (the head joint of BVH rigs), which
        # lies about 0.06 H below the head band's centre, along the neck-to-head line.
        neck = _mid(m["C7"], m["CLAV"]) if "C7" in m and "CLAV" in m else None
        if neck is not None:
            centroid = centroid - SKULL_BASE_BELOW_HEADBAND * height * _unit(centroid - neck)
        put("Head", centroid, "the four head markers' centroid, 0.06 H down towards the neck")
    names = list(out)
    positions = np.stack([out[n] for n in names], axis=1) if names else np.zeros((0, 0, 3))
    joints = PointMotion(
        names=names,
        positions=positions,
        fps=points.fps,
        tracking=np.ones(positions.shape[:2], dtype=np.int8),
        skeleton="kinect_v1",
        units=points.units,
        meta={"derived": how},
    )
    return joints, how


def _height(m: Markers, mm: float) -> float:
    """Standing height from the head and toe markers (median over frames), else 1,700 mm."""
    tops = [m[k] for k in ("LFHD", "RFHD") if k in m]
    feet = [m[k] for k in ("LTOE", "RTOE") if k in m]
    if tops and feet:
        gap = np.linalg.norm(np.mean(tops, axis=0) - np.mean(feet, axis=0), axis=1)
        gap = gap[np.isfinite(gap)]
        if gap.size:
            return float(np.median(gap)) * 1.04  # forehead markers sit a little below the top
    return 1700.0 * mm


def _limb_joints(
    m: Markers,
    side: str,
    s: str,
    out: dict[str, FloatArray],
    how: dict[str, str],
    mm: float,
    height: float,
) -> None:
    radius = MARKER_RADIUS_MM * mm

    def centre(
        joint: str, lateral: str, medial: str, top: FloatArray | None, wand: str, width: float
    ) -> None:
        if lateral in m and medial in m:
            out[joint] = _mid(m[lateral], m[medial])
            how[joint] = f"between {lateral} and {medial}"
        elif lateral in m and top is not None and wand in m:
            out[joint] = chord(top, m[wand], m[lateral], 0.5 * width * height + radius)
            how[joint] = f"chord function from {lateral}, {wand} (width {width:g} H)"

    hip = out.get(f"Hip{side}")
    centre(f"Knee{side}", f"{s}KNE", f"{s}KNM", hip, f"{s}THI", 0.057)
    centre(f"Ankle{side}", f"{s}ANK", f"{s}MED", out.get(f"Knee{side}"), f"{s}TIB", 0.04)
    neck = _mid(m["C7"], m["CLAV"]) if "C7" in m and "CLAV" in m else None
    below = _mid(m["T10"], m["STRN"]) if "T10" in m and "STRN" in m else out.get("HipCenter")
    if f"{s}SHO" in m and neck is not None and below is not None:
        out[f"Shoulder{side}"] = m[f"{s}SHO"] - (0.023 * height + radius) * _unit(neck - below)
        how[f"Shoulder{side}"] = f"{s}SHO down the thorax by 0.023 H"
    wrist = None
    if f"{s}WRA" in m and f"{s}WRB" in m:
        wrist = _mid(m[f"{s}WRA"], m[f"{s}WRB"])
        out[f"Wrist{side}"], how[f"Wrist{side}"] = wrist, f"between {s}WRA and {s}WRB"
    shoulder = out.get(f"Shoulder{side}")
    if f"{s}ELB" in m and f"{s}MEL" in m:
        out[f"Elbow{side}"] = _mid(m[f"{s}ELB"], m[f"{s}MEL"])
        how[f"Elbow{side}"] = f"between {s}ELB and {s}MEL"
    elif f"{s}ELB" in m and shoulder is not None and wrist is not None and below is not None:
        offset = 0.02 * height + radius
        out[f"Elbow{side}"] = hinge(
            shoulder, wrist, m[f"{s}ELB"], offset, sign=1.0 if s == "R" else -1.0, toward=below
        )
        how[f"Elbow{side}"] = f"{s}ELB moved along the elbow's axis (width 0.04 H)"
    for joint, marker in ((f"Hand{side}", f"{s}FIN"), (f"Foot{side}", f"{s}TOE")):
        if marker in m:
            out[joint], how[joint] = m[marker], f"the {marker} marker"
