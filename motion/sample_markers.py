"""Optical markers placed on a motion's joints, for tests and demos of :mod:`motion.markers`.

The placement (centimetres, a 175 cm adult; ``L`` markers mirror ``R`` ones). Frames: the
pelvis's *right* axis runs from the left hip to the right one, its *up* axis from the hips'
centre to ``Spine`` (made perpendicular), *forward* is up × right; the thorax's axes are the
same from the shoulders and from ``Spine`` to ``ShoulderCenter``; a limb's *lateral* direction
is the pelvis's (legs) or thorax's (arms) right axis for the right side, its opposite for the
left.

=========================  ====================================================================
marker                     placed at
=========================  ====================================================================
``RASI``                   right hip + 5 forward + 8 up + 3.5 lateral
``RPSI``                   the ASIS midpoint − 16 forward + 2 lateral
``RTHI``, ``RTIB``         midpoint of hip-knee, knee-ankle, + 6 lateral (wands)
``RKNE``/``RKNM``          knee ± 5 lateral (epicondyles)
``RANK``/``RMED``          ankle ± 3.5 lateral (malleoli)
``RTOE``                   foot + 1 up
``C7``/``CLAV``            ShoulderCenter ∓ 7 forward ± 2 up (thorax)
``T10``/``STRN``           Spine ∓ 9 forward
``RSHO``                   shoulder + 4.7 up (thorax)
``RELB``/``RMEL``          elbow ± 3.5 along the elbow's axis (lateral along the thorax's)
``RWRA``/``RWRB``          wrist ± 2.5 along the elbow's axis
``RFIN``                   hand
``RFHD``/``RBHD``          Head + 10.5 up ± 8 forward + 6 lateral (a head band)
=========================  ====================================================================

The estimates of :mod:`motion.markers` do not invert this table: the hips come from a
regression on the four pelvis markers, the knees and ankles from Plug-in Gait's chord function
with anthropometric widths (or the medial markers), so the comparison with the joints measures
those methods.
"""

from __future__ import annotations

import numpy as np

from motion import skeleton
from motion.clip import FloatArray, PointMotion


def _unit(v: FloatArray) -> FloatArray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.asarray(np.divide(v, n, out=np.zeros_like(v), where=n > 0), dtype=np.float64)


def _frame(right: FloatArray, up: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    right = _unit(right)
    up = _unit(up - np.sum(up * right, axis=1, keepdims=True) * right)
    return right, up, np.cross(up, right)


MEDIAL = frozenset({"knee", "ankle", "elbow"})


def place_markers(
    joints: FloatArray, *, fps: float, cm: float = 1.0, medial: frozenset[str] = MEDIAL
) -> PointMotion:
    """Markers on a common-skeleton motion.

    Parameters
    ----------
    joints : ndarray of shape (n_frames, 20, 3)
        Common joints, Y or Z up, in units of ``cm`` centimetres.
    fps : float
    cm : float
        Centimetres per unit of ``joints``.
    medial : frozenset of {"knee", "ankle", "elbow"}
        Where to add the medial marker too (the OpenSim models have them; Plug-in Gait has
        none, and then the chord function or the hinge axis is used).

    Returns
    -------
    PointMotion
        Named markers, no hierarchy, ``units`` ``"cm"`` scaled back to the input's units.
    """
    j = {name: joints[:, skeleton.INDEX[name]] for name in skeleton.JOINTS}
    d = 1.0 / cm  # input units per centimetre
    right, up, forward = _frame(j["HipRight"] - j["HipLeft"], j["Spine"] - j["HipCenter"])
    t_right, t_up, t_fwd = _frame(
        j["ShoulderRight"] - j["ShoulderLeft"], j["ShoulderCenter"] - j["Spine"]
    )
    out: dict[str, FloatArray] = {}
    for s, side, sign in (("R", "Right", 1.0), ("L", "Left", -1.0)):
        lat, t_lat = sign * right, sign * t_right
        out[f"{s}ASI"] = j[f"Hip{side}"] + d * (5 * forward + 8 * up + 3.5 * lat)
        out[f"{s}THI"] = 0.5 * (j[f"Hip{side}"] + j[f"Knee{side}"]) + 6 * d * lat
        out[f"{s}TIB"] = 0.5 * (j[f"Knee{side}"] + j[f"Ankle{side}"]) + 6 * d * lat
        out[f"{s}KNE"] = j[f"Knee{side}"] + 5 * d * lat
        out[f"{s}ANK"] = j[f"Ankle{side}"] + 3.5 * d * lat
        if "knee" in medial:
            out[f"{s}KNM"] = j[f"Knee{side}"] - 5 * d * lat
        if "ankle" in medial:
            out[f"{s}MED"] = j[f"Ankle{side}"] - 3.5 * d * lat
        out[f"{s}TOE"] = j[f"Foot{side}"] + d * up
        out[f"{s}SHO"] = j[f"Shoulder{side}"] + 4.7 * d * t_up
        upper = j[f"Shoulder{side}"] - j[f"Elbow{side}"]
        fore = j[f"Wrist{side}"] - j[f"Elbow{side}"]
        axis = np.cross(fore, upper) * sign
        bent = np.linalg.norm(axis, axis=1, keepdims=True) > 0.01 * np.linalg.norm(
            upper, axis=1, keepdims=True
        ) * np.linalg.norm(fore, axis=1, keepdims=True)
        axis = np.where(bent, _unit(axis), t_lat)  # a hinge flexes one way: a fixed side
        out[f"{s}ELB"] = j[f"Elbow{side}"] + 3.5 * d * axis
        if "elbow" in medial:
            out[f"{s}MEL"] = j[f"Elbow{side}"] - 3.5 * d * axis
        out[f"{s}WRA"] = j[f"Wrist{side}"] + 2.5 * d * axis
        out[f"{s}WRB"] = j[f"Wrist{side}"] - 2.5 * d * axis
        out[f"{s}FIN"] = j[f"Hand{side}"]
        out[f"{s}FHD"] = j["Head"] + d * (10.5 * t_up + 8 * t_fwd + 6 * t_lat)
        out[f"{s}BHD"] = j["Head"] + d * (10.5 * t_up - 8 * t_fwd + 6 * t_lat)
    mid_asis = 0.5 * (out["RASI"] + out["LASI"])
    for s, sign in (("R", 1.0), ("L", -1.0)):
        out[f"{s}PSI"] = mid_asis + d * (-16 * forward + 2 * sign * right)
    out["C7"] = j["ShoulderCenter"] + d * (-7 * t_fwd + 2 * t_up)
    out["CLAV"] = j["ShoulderCenter"] + d * (7 * t_fwd - 2 * t_up)
    out["T10"] = j["Spine"] - 9 * d * t_fwd
    out["STRN"] = j["Spine"] + 9 * d * t_fwd
    names = sorted(out)
    return PointMotion(
        names=names,
        positions=np.stack([out[n] for n in names], axis=1),
        fps=fps,
        units=None,
    )
