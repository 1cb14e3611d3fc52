"""Statistics of Kinect recordings, measured the same way on real and on simulated captures.

Every figure is taken over the joints that are present (finite, not all-zero, tracking > 0):

- ``tracking_fraction``: share of joint-frames tracked / inferred / not tracked, over the frames
  that are not all-zero; ``zero_frame_fraction``: share of frames where every joint is zero;
- ``inferred_fraction_per_joint`` and ``inferred_episode_frames`` (mean run length);
- ``jitter_cm``: the norm of the second difference ‖x_t − 2x_{t−1} + x_{t−2}‖ in cm, median over
  joint-frames (three consecutive present frames), at the recording's own frame rate;
- ``bone_length_std_cm``: the standard deviation over time of each bone's length, averaged over
  the 19 bones, median over recordings (``bone_length_cv``: the same relative to the mean length).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from motion import skeleton
from motion.clip import FloatArray
from worker.correction.frames import CHILD_IDX, CM_PER_M, PARENT_IDX, bone_lengths, missing_mask


@dataclass(frozen=True)
class Recording:
    """A Kinect recording on the common skeleton.

    Attributes
    ----------
    positions : ndarray of shape (n_frames, 20, 3)
        Camera space, metres.
    tracking : ndarray of shape (n_frames, 20) of int8
    fps : float
    name : str
    """

    positions: FloatArray
    tracking: NDArray[np.int8]
    fps: float
    name: str = ""


def second_difference_norms(positions_cm: FloatArray, present: NDArray[np.bool_]) -> FloatArray:
    """‖x_t − 2x_{t−1} + x_{t−2}‖ where the joint is present in all three frames, flat."""
    if positions_cm.shape[0] < 3:
        return np.zeros(0)
    acc = positions_cm[2:] - 2.0 * positions_cm[1:-1] + positions_cm[:-2]
    ok = present[2:] & present[1:-1] & present[:-2]
    return np.asarray(np.linalg.norm(acc, axis=-1)[ok], dtype=np.float64)


def bone_length_std(positions_cm: FloatArray, present: NDArray[np.bool_]) -> tuple[float, float]:
    """Mean over bones of the std over time of the bone length (cm), and of std/mean."""
    lengths = bone_lengths(positions_cm)
    ok = present[:, CHILD_IDX] & present[:, PARENT_IDX]
    stds, cvs = [], []
    for b in range(lengths.shape[1]):
        values = lengths[ok[:, b], b]
        if values.size >= 2:
            stds.append(float(values.std()))
            cvs.append(float(values.std() / max(values.mean(), 1e-9)))
    if not stds:
        return float("nan"), float("nan")
    return float(np.mean(stds)), float(np.mean(cvs))


def _episode_lengths(flags: NDArray[np.bool_]) -> list[int]:
    out: list[int] = []
    for j in range(flags.shape[1]):
        run = 0
        for value in flags[:, j]:
            if value:
                run += 1
            elif run:
                out.append(run)
                run = 0
        if run:
            out.append(run)
    return out


def measure(recordings: Iterable[Recording]) -> dict[str, Any]:
    """The statistics of the module docstring over a set of recordings (JSON-ready)."""
    counts = np.zeros(3)
    per_joint_inferred = np.zeros(skeleton.N_JOINTS)
    per_joint_frames = np.zeros(skeleton.N_JOINTS)
    n_frames = n_zero = n_rec = n_rec_zero = 0
    jitter: list[FloatArray] = []
    stds: list[float] = []
    cvs: list[float] = []
    episodes: list[int] = []
    fps: list[float] = []
    for rec in recordings:
        n_rec += 1
        fps.append(rec.fps)
        pos = np.asarray(rec.positions, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            zero = np.all(np.nan_to_num(pos) == 0.0, axis=(1, 2))
        n_frames += pos.shape[0]
        n_zero += int(zero.sum())
        n_rec_zero += int(zero.any())
        live = ~zero
        states = np.asarray(rec.tracking)[live]
        counts += np.bincount(np.clip(states, 0, 2).ravel(), minlength=3)[:3]
        per_joint_inferred += (states == 1).sum(axis=0)
        per_joint_frames += states.shape[0]
        episodes += _episode_lengths(states == 1)
        present = ~missing_mask(pos, rec.tracking)
        cm = np.nan_to_num(pos) * CM_PER_M
        jitter.append(second_difference_norms(cm, present))
        std, cv = bone_length_std(cm, present)
        if np.isfinite(std):
            stds.append(std)
            cvs.append(cv)
    total = max(counts.sum(), 1.0)
    all_jitter = np.concatenate(jitter) if jitter else np.zeros(0)
    return {
        "recordings": n_rec,
        "frames": n_frames,
        "fps_median": float(np.median(fps)) if fps else None,
        "tracking_fraction": {
            "tracked": round(float(counts[2] / total), 4),
            "inferred": round(float(counts[1] / total), 4),
            "not_tracked": round(float(counts[0] / total), 4),
        },
        "inferred_fraction_per_joint": {
            name: round(float(per_joint_inferred[j] / max(per_joint_frames[j], 1)), 4)
            for j, name in enumerate(skeleton.JOINTS)
        },
        "inferred_episode_frames": round(float(np.mean(episodes)), 2) if episodes else 0.0,
        "zero_frame_fraction": round(n_zero / max(n_frames, 1), 5),
        "recordings_with_zero_frames": round(n_rec_zero / max(n_rec, 1), 4),
        "jitter_cm": {
            "median": round(float(np.median(all_jitter)), 3) if all_jitter.size else None,
            "mean": round(float(np.mean(all_jitter)), 3) if all_jitter.size else None,
        },
        "bone_length_std_cm": round(float(np.median(stds)), 3) if stds else None,
        "bone_length_cv": round(float(np.median(cvs)), 4) if cvs else None,
    }
