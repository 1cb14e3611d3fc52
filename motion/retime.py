"""Irregularly timed skeleton rows onto a uniform clock (read → **retime** → skeleton → …).

A Kinect skips frames under load: UTKinect-Action3D rows are 1/15, 2/15 or 3/15 s apart
within one recording, and the reader's frame rate is the median step. Treated as uniform, such
a recording runs up to 45 % too short or too long, and its root speed is off by as much. Where
a motion's ``meta["timestamps"]`` are uneven, :func:`on_uniform_clock` interpolates its rows
onto an even clock at the recording's fast rate (the 10th percentile of its steps), so that
durations, velocities and time warping see real time. Evenly timed motions pass through.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from motion.clip import FloatArray, PointMotion
from motion.limits import MAX_FPS, MIN_FPS

UNEVEN = 0.25
"""Steps deviating from the median by more than this fraction of it make a clock uneven."""
MAX_GROWTH = 4
"""A retimed motion has at most this many times the rows (plus 30): beyond, the gaps are not
dropped frames but a broken clock, and the rows are left as they are."""


def even_rate(timestamps: FloatArray) -> float | None:
    """The rate to retime onto, or None when the timestamps are already even (or unusable).

    Parameters
    ----------
    timestamps : ndarray of shape (n_frames,)
        Seconds, non-decreasing.

    Returns
    -------
    float or None
        ``1 / p10`` of the positive steps, within the readers' frame-rate bounds.
    """
    t = np.asarray(timestamps, dtype=np.float64)
    if t.ndim != 1 or t.size < 3 or not np.isfinite(t).all():
        return None
    steps = np.diff(t)
    positive = steps[steps > 0]
    if positive.size < 2 or (steps < 0).any():
        return None
    median = float(np.median(positive))
    if np.abs(steps - median).max() <= UNEVEN * median:
        return None
    rate = 1.0 / float(np.percentile(positive, 10))
    return float(np.clip(rate, MIN_FPS, MAX_FPS))


def on_uniform_clock(motion: PointMotion) -> PointMotion:
    """The motion on an even clock, if its ``meta["timestamps"]`` are uneven; else itself.

    Positions are interpolated linearly between the two rows around each instant (a point
    missing, NaN, in either stays missing); a tracking state is the lower of the two. Repeated
    timestamps keep their last row. ``meta["timestamps"]`` becomes the new clock and
    ``meta["retimed"]`` records the rows and rates before and after.

    Parameters
    ----------
    motion : PointMotion

    Returns
    -------
    PointMotion
        With ``fps`` the new rate and ``n_frames`` the new row count.
    """
    stamps = motion.meta.get("timestamps")
    if stamps is None or motion.n_frames < 3:
        return motion
    t = np.asarray(stamps, dtype=np.float64)
    if t.shape != (motion.n_frames,):
        return motion
    rate = even_rate(t)
    if rate is None:
        return motion
    keep = np.append(np.diff(t) > 0, True)  # the last of equal timestamps
    t, positions = t[keep], motion.positions[keep]
    tracking = motion.tracking[keep] if motion.tracking is not None else None
    count = round(float(t[-1] - t[0]) * rate) + 1
    if count > MAX_GROWTH * motion.n_frames + 30:
        return motion
    clock = t[0] + np.arange(count) / rate
    hi = np.clip(np.searchsorted(t, clock, side="right"), 1, t.size - 1)
    lo = hi - 1
    w = np.clip((clock - t[lo]) / (t[hi] - t[lo]), 0.0, 1.0)
    exact = w < 1e-9
    w_ = w[:, None, None]
    moved = np.where(
        exact[:, None, None], positions[lo], positions[lo] * (1.0 - w_) + positions[hi] * w_
    )
    new_tracking = None
    if tracking is not None:
        new_tracking = np.where(
            exact[:, None], tracking[lo], np.minimum(tracking[lo], tracking[hi])
        ).astype(np.int8)
    meta = {
        **motion.meta,
        "timestamps": clock,
        "retimed": {
            "rows": motion.n_frames,
            "fps": motion.fps,
            "new_rows": count,
            "new_fps": rate,
        },
    }
    return dataclasses.replace(motion, positions=moved, fps=rate, tracking=new_tracking, meta=meta)
