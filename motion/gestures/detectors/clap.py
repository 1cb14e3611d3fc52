""":class:`ClapDetector`: the hands meet after being apart."""

from __future__ import annotations

import math

from motion.gestures.context import FrameContext
from motion.gestures.detectors.base import GestureDetector
from motion.gestures.events import GestureEvent
from motion.gestures.joints import HAND_LEFT, HAND_RIGHT, HEAD, HIP_CENTRE, Point, dist
from motion.gestures.thresholds import GestureThresholds


class ClapDetector(GestureDetector):
    """``clap`` — the hands meet after being apart.

    The hands are *apart* when their distance d ≥ ``clap_apart`` (1.0 S) and *meet* when
    d ≤ ``clap_close`` (0.45 S); a meeting counts when the hands were apart at most
    ``clap_max_approach_s`` (0.6 s) earlier and their midpoint is between ``clap_min_height``
    (-0.25 S, i.e. a little below) above the hip centre and ``clap_max_height`` (0) above the
    head joint: hands meeting over the head (a two-hand wave) or at the floor are not claps.
    The hands must part to beyond (close + apart) / 2 before another meeting counts.

    Debounce: after a clap, meetings are swallowed for a refractory period
    ``clap_refractory_s`` (1.0 s) that restarts at every swallowed meeting, so a burst of claps
    of any length is one event; the next event needs 1 s without a meeting. Why 1 s: people
    clap at 2–5 Hz (0.2–0.5 s between claps), so a double or triple clap fits in the window
    with margin, while a query captured between two claps lasts more than a second (and 1 s is
    short enough that "clap, act, clap" is not slowed down).

    The event comes on the frame of the meeting (no added latency). Value: None;
    ``detail["distance_m"]``: the hand distance at the meeting; ``detail["apart_timestamp"]``:
    the last frame time the hands were still apart (where the clap's closing began; a capture
    stopped by the clap can be cut there).
    """

    def reset(self) -> None:
        """Forget everything, the refractory period included."""
        super().reset()
        self._quiet_until = -math.inf

    def _forget(self) -> None:
        self._apart_t = -math.inf
        self._contact = False

    def update(self, ctx: FrameContext) -> GestureEvent | None:
        """Consume one frame; return the clap it completes, if any."""
        found = self._track(ctx, HAND_LEFT, HAND_RIGHT)
        if found is None:
            return None
        hl, hr = found
        th, t = ctx.thresholds, ctx.timestamp
        d_m = dist(hl, hr)
        if not self._meeting(d_m / ctx.scale, t, th) or not self._at_clap_height(hl, hr, ctx):
            return None
        quiet = t < self._quiet_until
        self._quiet_until = t + th.clap_refractory_s
        if quiet:
            return None
        detail = {"distance_m": d_m, "apart_timestamp": self._apart_t}
        return GestureEvent("clap", t, ctx.frame, None, detail)

    def _meeting(self, d: float, t: float, th: GestureThresholds) -> bool:
        """Whether the hands, ``d`` S apart, meet now, soon enough after being apart."""
        if d >= th.clap_apart:
            self._apart_t = t
        if d > 0.5 * (th.clap_close + th.clap_apart):
            self._contact = False
            return False
        if d > th.clap_close or self._contact:
            return False
        self._contact = True
        return t - self._apart_t <= th.clap_max_approach_s

    @staticmethod
    def _at_clap_height(hl: Point, hr: Point, ctx: FrameContext) -> bool:
        """Whether the hands' midpoint is between the hip centre and the head (when seen)."""
        th, S = ctx.thresholds, ctx.scale
        mid_y = 0.5 * (hl[1] + hr[1])
        hc, head = ctx.joints[HIP_CENTRE], ctx.joints[HEAD]
        if hc is not None and mid_y < hc[1] + th.clap_min_height * S:
            return False
        return head is None or not mid_y > head[1] + th.clap_max_height * S
