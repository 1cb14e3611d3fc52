""":class:`RotateDetector`: the right hand circles in the frontal plane."""

from __future__ import annotations

import math

from motion.gestures.context import FrameContext
from motion.gestures.detectors.base import GestureDetector
from motion.gestures.events import GestureEvent
from motion.gestures.joints import HAND_RIGHT, SHOULDER_RIGHT


class RotateDetector(GestureDetector):
    """``rotate`` — the right hand circles in the frontal plane (the *right*–*up* plane).

    The hand's position relative to the right shoulder is taken about a moving centre (an
    exponential average of the hand's own path, time constant ``rotate_centre_tau_s``, 0.6 s);
    angle steps are summed while the hand is at least ``rotate_min_radius`` (0.25 S) from that
    centre (steps over ``rotate_max_step_deg``, 90°, are dropped as ambiguous). Each time the
    sum reaches ``rotate_step_deg`` (360°, one full turn: arcs such as a throw or a golf swing
    turn less) an event is sent; the sum is cleared when the direction reverses or the hand
    stalls (no step faster than ``rotate_min_speed_deg_s``, 60°/s, for ``rotate_stall_s``,
    0.5 s).

    Value: the signed angle turned since the previous event, in degrees, positive
    counter-clockwise as the user sees it (right → up → left).
    """

    def reset(self) -> None:
        """Forget everything."""
        super().reset()
        self._moving_t = -math.inf  # the last time the hand turned fast enough

    def _forget(self) -> None:
        self._centre: tuple[float, float] | None = None
        self._prev: tuple[float, float] | None = None  # the hand about the centre, last frame
        self._sum = 0.0

    def update(self, ctx: FrameContext) -> GestureEvent | None:
        """Consume one frame; return the full turn it completes, if any."""
        found = self._track(ctx, HAND_RIGHT, SHOULDER_RIGHT)
        if found is None:
            return None
        hr, sr = found
        th, t = ctx.thresholds, ctx.timestamp
        u, v = ctx.lateral(hr, sr), ctx.height(hr, sr)
        if self._centre is None:
            self._centre, self._prev, self._moving_t = (u, v), None, t
            return None
        q = self._about_centre(self._centre, u, v, ctx)
        prev, self._prev = self._prev, q
        if q is not None and prev is not None:
            self._turn(prev, q, ctx)
        if t - self._moving_t > th.rotate_stall_s:
            self._sum = 0.0
        if abs(self._sum) >= th.rotate_step_deg:
            angle, self._sum = self._sum, 0.0
            return GestureEvent("rotate", t, ctx.frame, angle)
        return None

    def _about_centre(
        self, centre: tuple[float, float], u: float, v: float, ctx: FrameContext
    ) -> tuple[float, float] | None:
        """Move the ``centre`` towards the hand at (u, v); return the hand about the new centre,
        or None when it is too close to it to give a reliable angle."""
        th = ctx.thresholds
        alpha = 1.0 - math.exp(-ctx.dt / th.rotate_centre_tau_s)
        cu, cv = centre
        cu, cv = cu + alpha * (u - cu), cv + alpha * (v - cv)
        self._centre = (cu, cv)
        qu, qv = u - cu, v - cv
        return (qu, qv) if math.hypot(qu, qv) >= th.rotate_min_radius else None

    def _turn(self, prev: tuple[float, float], q: tuple[float, float], ctx: FrameContext) -> None:
        """Add the angle step from ``prev`` to ``q`` (both about the centre) to the sum."""
        th, dt = ctx.thresholds, ctx.dt
        # Angle measured from +right towards +up: counter-clockwise for the user.
        step = math.degrees(
            math.atan2(prev[0] * q[1] - prev[1] * q[0], prev[0] * q[0] + prev[1] * q[1])
        )
        if abs(step) <= th.rotate_max_step_deg:  # larger steps are ambiguous: dropped
            if step * self._sum < 0:
                self._sum = 0.0  # reversed: start over
            if dt > 0 and abs(step) / dt >= th.rotate_min_speed_deg_s:
                self._moving_t = ctx.timestamp
            self._sum += step
