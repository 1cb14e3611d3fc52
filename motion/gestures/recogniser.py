""":class:`GestureRecogniser`: the live gesture recogniser (SPEC §1.8, thesis §3.5)."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, SupportsFloat, cast

import numpy as np
from numpy.typing import ArrayLike

from motion.gestures.context import FrameContext
from motion.gestures.detectors import (
    ClapDetector,
    GestureDetector,
    HandRaisedDetector,
    RotateDetector,
    WaveDetector,
    ZoomDetector,
)
from motion.gestures.events import GestureEvent
from motion.gestures.joints import (
    SHOULDER_CENTRE,
    SHOULDER_LEFT,
    SHOULDER_RIGHT,
    USED,
    V2_SPINE_SHOULDER,
    Point,
    dist,
)
from motion.gestures.thresholds import GestureThresholds
from motion.skeleton import N_JOINTS


class GestureRecogniser:
    """Recognise the thesis's gestures in a stream of Kinect skeleton frames.

    The recogniser consumes one frame at a time (20 Kinect v1 joints, or 25 Kinect v2 joints,
    in metres in Kinect camera space) and returns the :class:`~motion.gestures.GestureEvent`
    objects that the frame completes. It keeps the clock and the body frame; each gesture is
    one detector (:mod:`motion.gestures.detectors`) with a few numbers of state. It works in
    pure Python floats on the handful of joints it needs, and costs about 10 µs per frame
    (2-core machine, CPython 3.11).

    Parameters
    ----------
    fps : float
        Nominal frame rate, used only to advance time when a frame has no usable timestamp.
    **thresholds : float
        Overrides of :class:`~motion.gestures.GestureThresholds` fields (unknown names raise
        ``TypeError``).

    See Also
    --------
    motion.gestures.detectors.ClapDetector, motion.gestures.detectors.HandRaisedDetector,
    motion.gestures.detectors.WaveDetector, motion.gestures.detectors.ZoomDetector,
    motion.gestures.detectors.RotateDetector : the rules, with their thresholds' defaults.

    Notes
    -----
    Every threshold is relative to the body, not to the camera:

    - **S**, the body scale, is the shoulder width (ShoulderLeft–ShoulderRight distance),
      smoothed with an exponential moving average (time constant ``scale_tau_s`` = 1 s).
      Distances are given in units of S (S ≈ 0.3–0.45 m for adults); nothing is recognised
      before S is known.
    - **right** is the horizontal unit vector from ShoulderLeft to ShoulderRight, **up** is
      camera +Y and **forward** is up × right (towards the sensor for a user who faces it).
      Because these come from the skeleton's own labels, the rules hold whether or not the
      stream is mirrored.
    - Time is taken from the frame timestamps (seconds), never from frame counts, so the rules
      are the same at 15 and 30 frames/s; ``fps`` is only the fallback step when a timestamp is
      missing.

    Invalid input never raises: a joint is ignored when its tracking state is 0, when a
    coordinate is NaN or infinite, or when it is exactly (0, 0, 0) (what the SDK reports for a
    lost joint). A frame without usable joints produces no event but still counts as a frame.
    When the joints a gesture needs are missing for more than ``max_gap_s`` (0.5 s), that
    gesture's state is reset.

    Measured on the 567 MSR Action3D recordings (15 fps, ``tests/motion/gestures/``, data
    tier): a clap in 29 of the 30 "hand clap" recordings and in 14 of the 537 others (8 of them
    golf swings, whose hands meet on the club); a wave in 36 of the 54 "high/horizontal arm
    wave" recordings (many are a single back-and-forth, fewer than 3 strokes) and in 6 of the
    513 others.

    Examples
    --------
    >>> rec = GestureRecogniser(fps=30.0, clap_refractory_s=1.5)
    >>> rec.update(np.zeros((20, 3)), None, 0.0)  # a lost frame: no event, no exception
    []
    """

    def __init__(self, fps: float = 30.0, **thresholds: float) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        self.fps = float(fps)
        self.thresholds = replace(GestureThresholds(), **cast(dict[str, Any], thresholds))
        # In the order their events are returned within a frame.
        self._detectors: tuple[GestureDetector, ...] = (
            ClapDetector(),
            HandRaisedDetector(),
            WaveDetector(),
            ZoomDetector(),
            RotateDetector(),
        )
        self.reset()

    def reset(self) -> None:
        """Forget everything (body scale, gesture states, frame count)."""
        self._frame = 0
        self._t: float | None = None
        self._scale: float | None = None
        self._right: tuple[float, float] | None = None  # horizontal (x, z) unit vector
        for detector in self._detectors:
            detector.reset()

    @property
    def frame_count(self) -> int:
        """Frames consumed since the last reset."""
        return self._frame

    @property
    def body_scale(self) -> float | None:
        """The current body scale S (smoothed shoulder width, metres), None before it is known."""
        return self._scale

    def update(
        self,
        positions: ArrayLike,
        tracking: ArrayLike | None = None,
        timestamp: SupportsFloat | None = None,
    ) -> list[GestureEvent]:
        """Consume one frame; return the gestures it completes (usually none).

        Parameters
        ----------
        positions : array-like of shape (20, 3) or (25, 3)
            Joint positions in metres, Kinect camera space, Kinect v1 (or v2) joint order.
        tracking : array-like of shape (20,) or (25,), optional
            Tracking states 0 (not tracked), 1 (inferred), 2 (tracked); None means all 2.
        timestamp : float, optional
            Seconds (any real number, numpy scalars included); a missing or non-finite one
            advances time by 1 / fps, and time never runs backwards (an earlier timestamp
            counts as no time passing).

        Returns
        -------
        list of GestureEvent
            In the order clap, hand_raised, wave, zoom, rotate (at most one of each).

        Raises
        ------
        ValueError
            Only for a wrongly shaped ``positions`` or ``tracking`` (a programming error);
            NaN, untracked or all-zero joints are ignored.
        """
        frame = self._frame
        self._frame += 1
        t, dt = self._clock(timestamp)
        self._t = t
        joints = self._joints(positions, tracking)
        body = self._update_body(joints, dt)
        if body is None:
            return []
        scale, right = body
        ctx = FrameContext(tuple(joints), t, dt, frame, scale, right, self.thresholds)
        events = (detector.update(ctx) for detector in self._detectors)
        return [event for event in events if event is not None]

    def _clock(self, timestamp: SupportsFloat | None) -> tuple[float, float]:
        """The frame's time and the step since the previous frame (seconds)."""
        step = 1.0 / self.fps
        try:
            t = float(timestamp) if timestamp is not None else math.nan
        except (TypeError, ValueError):
            t = math.nan
        if not math.isfinite(t):
            t = 0.0 if self._t is None else self._t + step
        if self._t is None:
            return t, step
        t = max(t, self._t)  # time never runs backwards
        return t, t - self._t

    def _joints(self, positions: ArrayLike, tracking: ArrayLike | None) -> list[Point | None]:
        """The usable joints of a frame, in Kinect v1 order (None for unusable or unread ones)."""
        arr = positions if isinstance(positions, np.ndarray) else np.asarray(positions, float)
        if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] not in (N_JOINTS, 25):
            raise ValueError(f"positions must have shape (20, 3) or (25, 3), got {arr.shape}")
        n = arr.shape[0]
        states: list[Any]
        if tracking is None:
            states = [2] * n
        else:
            states = tracking if isinstance(tracking, list) else np.ravel(tracking).tolist()
            if len(states) != n:
                raise ValueError(f"tracking must have {n} states, got {len(states)}")
        rows = arr.tolist()
        out: list[Point | None] = [None] * N_JOINTS
        for j in USED:
            src = V2_SPINE_SHOULDER if (n == 25 and j == SHOULDER_CENTRE) else j
            x, y, z = rows[src]
            state = states[src]
            try:
                ok = state > 0 and math.isfinite(x + y + z) and (x != 0.0 or y != 0.0 or z != 0.0)
            except TypeError:
                ok = False
            if ok:
                out[j] = (float(x), float(y), float(z))
        return out

    def _update_body(
        self, joints: list[Point | None], dt: float
    ) -> tuple[float, tuple[float, float]] | None:
        """Follow the body scale and the *right* vector; both, or None while either is unknown."""
        sl, sr = joints[SHOULDER_LEFT], joints[SHOULDER_RIGHT]
        if sl is not None and sr is not None:
            width = dist(sl, sr)
            rx, rz = sr[0] - sl[0], sr[2] - sl[2]
            horizontal = math.hypot(rx, rz)
            if 0.1 < width < 1.0 and horizontal > 0.05:
                if self._scale is None:
                    self._scale = width
                else:
                    alpha = 1.0 - math.exp(-dt / self.thresholds.scale_tau_s)
                    self._scale += alpha * (width - self._scale)
                self._right = (rx / horizontal, rz / horizontal)
        if self._scale is None or self._right is None:
            return None
        return self._scale, self._right
