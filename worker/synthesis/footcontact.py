"""Foot-contact clean-up (thesis §4.4: "automatic foot strike cleanup") and the sliding measure.

Contact detection: an ankle is planted in frame t when it is within ``height_cm`` of its own
floor (its 5th-percentile height over the motion) (and, if ``speed_cm_s`` > 0, slower than
that); runs shorter than ``min_frames`` are ignored. During a run the ankle's ground
position is locked to its mean over the run, the lock is blended in and out over ``blend``
frames, and a two-bone IK (hip, knee) reaches the locked position; the foot keeps its world
orientation, so the toes follow.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from motion.clip import FloatArray
from worker.synthesis.representation import Motion, Structure

HARD_LOCK_S = (0.15, 0.3)
"""Contacts up to the first duration (s) are locked exactly by the IK, from the second on softly
(the smoothed displacement), linearly in between (see :func:`clean_foot_contacts`)."""


def world_transforms(motion: Motion, s: Structure) -> tuple[FloatArray, FloatArray]:
    """World rotations (T, J, 3, 3) and positions (T, J, 3) of the pelvis subtree, Y-up cm."""
    t = motion.n_frames
    n = len(s.joints)
    wr = np.tile(np.eye(3), (t, n, 1, 1))
    wp = np.zeros((t, n, 3))
    parents = s.parents
    wr[:, s.pelvis] = motion.root_rot
    wp[:, s.pelvis] = motion.root_pos
    for j in s.subtree[1:]:
        p = parents[j]
        wr[:, j] = wr[:, p] @ motion.local[:, j]
        wp[:, j] = wp[:, p] + wr[:, p] @ s.offsets_cm[j]
    return wr, wp


def contact_runs(
    points: FloatArray,
    fps: float,
    *,
    height_cm: float = 4.0,
    speed_cm_s: float = 0.0,
    min_frames: int = 2,
) -> list[tuple[int, int]]:
    """Planted runs ``[start, end)`` of one ankle trajectory (T, 3), Y up, cm."""
    height = points[:, 1]
    floor = float(np.percentile(height, 5))
    speed = np.zeros(points.shape[0])
    step = np.linalg.norm(np.diff(points[:, [0, 2]], axis=0), axis=1) * fps
    speed[1:] = step
    speed[0] = step[0] if step.size else 0.0
    planted = height < floor + height_cm
    if speed_cm_s > 0:
        planted &= speed < speed_cm_s
    runs: list[tuple[int, int]] = []
    t = 0
    while t < planted.size:
        if planted[t]:
            start = t
            while t < planted.size and planted[t]:
                t += 1
            if t - start >= min_frames:
                runs.append((start, t))
        else:
            t += 1
    return runs


def _min_rotation(a: FloatArray, b: FloatArray) -> FloatArray:
    """Per-row rotation matrices (n, 3, 3) taking directions ``a`` onto ``b``."""
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    v = np.cross(a, b)
    c = np.sum(a * b, axis=1)
    vx = np.zeros((a.shape[0], 3, 3))
    vx[:, 0, 1], vx[:, 0, 2] = -v[:, 2], v[:, 1]
    vx[:, 1, 0], vx[:, 1, 2] = v[:, 2], -v[:, 0]
    vx[:, 2, 0], vx[:, 2, 1] = -v[:, 1], v[:, 0]
    factor = 1.0 / np.maximum(1.0 + c, 1e-9)
    out: FloatArray = np.eye(3)[None] + vx + (vx @ vx) * factor[:, None, None]
    return out


def two_bone_ik(
    hip: FloatArray, knee: FloatArray, ankle: FloatArray, target: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """World-space corrections (n, 3, 3) of the thigh and of the shin that put the ankle on target.

    The knee stays in the plane of the hip, the old knee and the target; the reach is clamped.
    """
    a = np.linalg.norm(knee - hip, axis=1)
    b = np.linalg.norm(ankle - knee, axis=1)
    to_t = target - hip
    dist = np.linalg.norm(to_t, axis=1)
    d = np.clip(dist, np.abs(a - b) + 1e-3, a + b - 1e-3)
    u = to_t / np.maximum(dist, 1e-9)[:, None]
    w = (knee - hip) - np.sum((knee - hip) * u, axis=1, keepdims=True) * u
    w_norm = np.linalg.norm(w, axis=1, keepdims=True)
    w = np.where(w_norm > 1e-9, w / np.maximum(w_norm, 1e-12), 0.0)
    cos_alpha = np.clip((a * a + d * d - b * b) / (2 * a * d), -1.0, 1.0)
    sin_alpha = np.sqrt(1.0 - cos_alpha**2)
    new_knee = hip + a[:, None] * (cos_alpha[:, None] * u + sin_alpha[:, None] * w)
    new_ankle = hip + d[:, None] * u
    r1 = _min_rotation(knee - hip, new_knee - hip)
    shin = np.einsum("nab,nb->na", r1, ankle - knee)
    r2 = _min_rotation(shin, new_ankle - new_knee)
    return r1, r2


def contact_weights(points: FloatArray, *, height_cm: float = 4.0) -> FloatArray:
    """Soft contact weight in [0, 1] per frame and point: 1 on the floor, 0 from ``height_cm`` up.

    Parameters
    ----------
    points : ndarray of shape (T, n, 3)
        Foot points, Y-up cm; each point's floor is its 5th-percentile height.
    """
    floor = np.percentile(points[..., 1], 5, axis=0)
    rise = (points[..., 1] - floor[None]) / height_cm
    w: FloatArray = np.clip(1.0 - rise, 0.0, 1.0) ** 2
    return w


def anchor_root(
    motion: Motion,
    s: Structure,
    *,
    height_cm: float = 4.0,
    keep_pace_s: float = 0.0,
    smooth_frames: float = 0.0,
) -> Motion:
    """Move the root so that feet on the floor stay put (the legs are not changed).

    Each frame's horizontal root step is a blend, by the feet's soft contact weights, of the
    step that keeps the planted foot points (ankles and toes) fixed and the sampled step.

    Parameters
    ----------
    motion : Motion
    s : Structure
    height_cm : float
        Contact weights fall from 1 on the floor to 0 at this height.
    keep_pace_s : float
        If > 0, the anchored steps are then scaled by a slowly varying gain (the sampled root's
        speed over the anchored one, both Gaussian-smoothed with σ = ``keep_pace_s`` seconds):
        the pace stays the sampled root's, the within-stride modulation is the feet's.
    smooth_frames : float
        If > 0, the anchored steps are Gaussian-smoothed (σ in frames) before that: the switch
        between a foot's step and the sampled one is a kink of the root velocity (jerk).
    """
    cols = [int(j) for j in s.legs[:, 2:].ravel() if j >= 0]
    _, wp = world_transforms(motion, s)
    rel = wp[:, cols] - motion.root_pos[:, None, :]
    w = contact_weights(wp[:, cols], height_cm=height_cm)
    w_step = np.minimum(w[1:], w[:-1])
    foot_step = -(rel[1:] - rel[:-1])[..., [0, 2]]  # root step that keeps each point fixed
    model_step = np.diff(motion.root_pos[:, [0, 2]], axis=0)
    total = w_step.sum(axis=1, keepdims=True)
    scale = np.where(total > 1.0, 1.0 / np.maximum(total, 1e-12), 1.0)
    ws = w_step * scale
    step = (ws[..., None] * foot_step).sum(axis=1) + (
        1.0 - ws.sum(axis=1, keepdims=True)
    ) * model_step
    from scipy.ndimage import gaussian_filter1d

    if smooth_frames > 0 and step.shape[0] > 1:
        step = gaussian_filter1d(step, smooth_frames, axis=0, mode="nearest")
    if keep_pace_s > 0 and step.shape[0] > 1:
        sigma = keep_pace_s / s.frame_time
        sampled = gaussian_filter1d(np.linalg.norm(model_step, axis=1), sigma, mode="nearest")
        anchored = gaussian_filter1d(np.linalg.norm(step, axis=1), sigma, mode="nearest")
        step = step * (sampled / np.maximum(anchored, 1e-9))[:, None]
    pos = motion.root_pos.copy()
    pos[1:, [0, 2]] = pos[0, [0, 2]] + np.cumsum(step, axis=0)
    return Motion(local=motion.local, root_rot=motion.root_rot, root_pos=pos, frames=motion.frames)


def clean_foot_contacts(
    motion: Motion,
    s: Structure,
    *,
    blend: int = 3,
    ik: bool = False,
    keep_pace_s: float = 0.0,
    smooth_frames: float = 0.0,
    ik_smooth_frames: float = 0.0,
    hard_lock_s: tuple[float, float] = HARD_LOCK_S,
) -> Motion:
    """Anchor the root on planted feet, then optionally lock the ankles by IK.

    Parameters
    ----------
    motion : Motion
    s : Structure
    blend : int
        Frames over which an IK lock fades in and out.
    ik : bool
        Lock planted ankles with the two-bone IK (module docstring).
    keep_pace_s, smooth_frames : float
        Of :func:`anchor_root`.
    ik_smooth_frames : float
        If > 0, each ankle's IK displacement is Gaussian-smoothed (σ, frames), so that locks
        start and end without a kink of the ankle's path (jerk); inside a contact the exact lock
        and the smoothed one are mixed by the contact's *hardness*: 1 up to ``hard_lock_s[0]``
        seconds, 0 from ``hard_lock_s[1]`` on, linear between (short contacts — a run's — stay
        locked; the long ones of a walk, whose planted ankle drifts most, are locked softly).
    hard_lock_s : tuple of float

    Returns
    -------
    Motion
    """
    from scipy.ndimage import gaussian_filter1d

    motion = anchor_root(motion, s, keep_pace_s=keep_pace_s, smooth_frames=smooth_frames)
    if not ik:
        return motion
    fps = 1.0 / s.frame_time
    local = motion.local.copy()
    out = Motion(
        local=local, root_rot=motion.root_rot, root_pos=motion.root_pos, frames=motion.frames
    )
    for hip, knee, ankle, _toe in s.legs:
        if min(hip, knee, ankle) < 0:
            continue
        wr, wp = world_transforms(out, s)
        path = wp[:, ankle]
        offset = np.zeros((out.n_frames, 3))
        weight = np.zeros(out.n_frames)
        hardness = np.zeros(out.n_frames)
        lo_s, hi_s = hard_lock_s
        for start, end in contact_runs(path, fps):
            hardness[start:end] = np.clip((hi_s - (end - start) / fps) / (hi_s - lo_s), 0.0, 1.0)
            anchor = path[start:end, [0, 2]].mean(axis=0)
            offset[start:end, [0, 2]] = anchor - path[start:end, [0, 2]]
            weight[start:end] = 1.0
            for k in range(1, blend + 1):
                for t, edge in ((start - k, start), (end - 1 + k, end - 1)):
                    if 0 <= t < out.n_frames and weight[t] < 1.0 - k / (blend + 1):
                        fade = 1.0 - k / (blend + 1)
                        offset[t, [0, 2]] = fade * (anchor - path[edge, [0, 2]])
                        weight[t] = fade
        if ik_smooth_frames > 0:
            smooth = gaussian_filter1d(offset, ik_smooth_frames, axis=0, mode="nearest")
            inside = weight >= 1.0
            h = hardness[inside, None]
            smooth[inside] = h * offset[inside] + (1.0 - h) * smooth[inside]
            offset = smooth
            weight = np.where(np.linalg.norm(offset, axis=1) > 1e-6, 1.0, weight)
        frames = np.flatnonzero(weight > 0)
        if frames.size == 0:
            continue
        target = path[frames] + offset[frames]
        r1, r2 = two_bone_ik(wp[frames, hip], wp[frames, knee], wp[frames, ankle], target)
        hip_parent = s.parents[hip]
        new_hip_w = r1 @ wr[frames, hip]
        new_knee_w = r2 @ r1 @ wr[frames, knee]
        local[frames, hip] = np.swapaxes(wr[frames, hip_parent], 1, 2) @ new_hip_w
        local[frames, knee] = np.swapaxes(new_hip_w, 1, 2) @ new_knee_w
        local[frames, ankle] = np.swapaxes(new_knee_w, 1, 2) @ wr[frames, ankle]
    return out


def foot_slide(points: FloatArray, fps: float, *, height_cm: float = 3.0) -> tuple[float, int]:
    """Mean horizontal speed (cm/s) of foot points while they are near their floor.

    Parameters
    ----------
    points : ndarray of shape (T, n_points, 3)
        Foot points (ankles and toes), Y-up cm.
    fps : float
    height_cm : float
        A point is in contact when within this of its floor (its 2nd-percentile height).

    Returns
    -------
    mean_speed : float
    n_contacts : int
        Frames × points counted.
    """
    speeds: list[NDArray[np.float64]] = []
    for k in range(points.shape[1]):
        p = points[:, k]
        floor = float(np.percentile(p[:, 1], 2))
        v = np.linalg.norm(np.diff(p[:, [0, 2]], axis=0), axis=1) * fps
        low = (p[1:, 1] < floor + height_cm) & (p[:-1, 1] < floor + height_cm)
        speeds.append(v[low])
    allv = np.concatenate(speeds) if speeds else np.zeros(0)
    return (float(allv.mean()) if allv.size else 0.0), int(allv.size)
