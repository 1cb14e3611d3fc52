"""Synthetic gesture frames (:func:`synthesise_clap`) and recordings as Kinect frames."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from motion.clip import FloatArray, PointMotion
from motion.gestures.joints import (
    HAND_LEFT,
    HAND_RIGHT,
    SHOULDER_CENTRE,
    SHOULDER_LEFT,
    SHOULDER_RIGHT,
    V2_SPINE_SHOULDER,
)
from motion.skeleton import INDEX, N_JOINTS


def kinect_frames(motion: PointMotion) -> tuple[FloatArray, NDArray[np.int8], FloatArray]:
    """A read recording as Kinect camera-space frames, ready for
    :class:`~motion.gestures.GestureRecogniser`.

    Kinect JSON lines (``kinect_v1``/``kinect_v2``) are already in camera-space metres and are
    returned as they are (20 or 25 joints). MSR Action3D's Real3D skeletons are also camera-space
    metres (y up, z the distance from the sensor, the subject's right on +x, as Kinect's own
    skeletons; checked on the data: the head is highest, the feet are lowest at z ≈ 2.5–3 m and
    the right hand moves in the one-arm actions), but in MSR's own joint order: they are
    reordered to the Kinect v1 order with the ``msr_action3d`` mapping table.

    Parameters
    ----------
    motion : PointMotion
        From :func:`motion.formats.kinect_jsonl.read_kinect_jsonl` or
        :func:`motion.formats.msr_action3d.read_msr_action3d`.

    Returns
    -------
    positions : ndarray of shape (n_frames, 20 or 25, 3)
        Metres, camera space.
    tracking : ndarray of shape (n_frames, 20 or 25) of int8
    timestamps : ndarray of shape (n_frames,)
        Seconds from the first frame (``meta["timestamps"]`` when the file has them, else
        frame index / fps).

    Raises
    ------
    ValueError
        For another skeleton or unit.
    """
    from motion.mapping import map_to_common

    if motion.skeleton in ("kinect_v1", "kinect_v2"):
        positions = np.asarray(motion.positions, dtype=np.float64)
        tracking = (
            np.full(positions.shape[:2], 2, dtype=np.int8)
            if motion.tracking is None
            else np.asarray(motion.tracking, dtype=np.int8)
        )
    elif motion.skeleton == "msr_action3d":
        common = map_to_common(motion, table="msr_action3d")
        positions, tracking = common.positions, np.asarray(common.tracking, dtype=np.int8)
    else:
        raise ValueError(f"not a Kinect or MSR Action3D recording (skeleton {motion.skeleton!r})")
    if motion.units not in (None, "m"):
        raise ValueError(f"expected metres, the recording is in {motion.units!r}")
    stamps = motion.meta.get("timestamps")
    if isinstance(stamps, np.ndarray) and stamps.shape == (positions.shape[0],):
        timestamps = np.asarray(stamps, dtype=np.float64) - (
            float(stamps[0]) if stamps.size else 0.0
        )
    else:
        timestamps = np.arange(positions.shape[0], dtype=np.float64) / motion.fps
    return positions, tracking, timestamps


def _smoothstep(s: FloatArray) -> FloatArray:
    s = np.clip(s, 0.0, 1.0)
    return np.asarray(s * s * (3.0 - 2.0 * s), dtype=np.float64)


def synthesise_clap(
    base_positions: ArrayLike,
    fps: float,
    *,
    lead_s: float = 0.0,
    tail_s: float = 0.0,
    open_s: float = 0.3,
    close_s: float = 0.15,
    return_s: float = 0.3,
) -> FloatArray:
    """Frames of one clap performed from a pose: the pose held, then hands open in front of the
    chest, meet, open and go back.

    Only the arms move (hands, wrists, elbows); the body stays as in ``base_positions``. The
    clap is sized by the pose's own shoulder width, so
    :class:`~motion.gestures.GestureRecogniser` sees one clap whatever the pose or the frame
    rate.

    Parameters
    ----------
    base_positions : array-like of shape (20, 3) or (25, 3)
        A pose in Kinect camera-space metres (Kinect v1 or v2 order); its shoulders must be
        finite and apart.
    fps : float
    lead_s, tail_s : float
        Seconds the base pose is held before and after the clap (make them longer than the
        recogniser's refractory period, 1 s, to keep the clap apart from claps of the
        recording it brackets).
    open_s, close_s, return_s : float
        Seconds to open the hands, to bring them together (and apart again), and to return.

    Returns
    -------
    ndarray of shape (n_frames, 20 or 25, 3)
    """
    base = np.array(base_positions, dtype=np.float64)
    if base.ndim != 2 or base.shape[1] != 3 or base.shape[0] not in (N_JOINTS, 25):
        raise ValueError(f"base_positions must have shape (20, 3) or (25, 3), got {base.shape}")
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    sc_index = V2_SPINE_SHOULDER if base.shape[0] == 25 else SHOULDER_CENTRE
    sl, sr, sc = base[SHOULDER_LEFT], base[SHOULDER_RIGHT], base[sc_index]
    across = sr - sl
    across[1] = 0.0
    width = float(np.linalg.norm(across))
    if not (np.all(np.isfinite(base[[SHOULDER_LEFT, SHOULDER_RIGHT, sc_index]])) and width > 0.05):
        raise ValueError("base_positions needs finite shoulders that are apart")
    right = across / width
    up = np.array([0.0, 1.0, 0.0])
    forward = np.cross(up, right)
    centre = sc + forward * (1.0 * width) - up * (0.5 * width)
    arms = (
        (INDEX["ElbowLeft"], INDEX["WristLeft"], HAND_LEFT, -1.0, sl),
        (INDEX["ElbowRight"], INDEX["WristRight"], HAND_RIGHT, 1.0, sr),
    )

    def pose(gap: float) -> FloatArray:
        """The arms with the hands ``gap`` × shoulder width apart around ``centre``."""
        out = base.copy()
        for elbow, wrist, hand, side, shoulder in arms:
            h = centre + side * right * (0.5 * gap * width)
            out[hand] = h
            out[elbow] = 0.5 * (shoulder + h) - up * (0.35 * width)
            out[wrist] = h + 0.25 * (out[elbow] - h)
        return out

    def frames(seconds: float) -> int:
        return max(1, round(seconds * fps))

    base_pose = base
    open_pose, shut_pose = pose(1.4), pose(0.15)
    segments: list[FloatArray] = []
    if lead_s > 0:
        segments.append(np.repeat(base_pose[None], frames(lead_s), axis=0))
    for a, b, seconds in (
        (base_pose, open_pose, open_s),
        (open_pose, shut_pose, close_s),
        (shut_pose, open_pose, close_s),
        (open_pose, base_pose, return_s),
    ):
        n = frames(seconds)
        w = _smoothstep(np.arange(1, n + 1) / n)[:, None, None]
        segments.append(a[None] + w * (b - a)[None])
    if tail_s > 0:
        segments.append(np.repeat(base_pose[None], frames(tail_s), axis=0))
    return np.concatenate(segments, axis=0)
