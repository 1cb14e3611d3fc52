""":class:`ZoomDetector`: both hands held forward, then spread or brought together."""

from __future__ import annotations

from motion.gestures.context import FrameContext
from motion.gestures.detectors.base import GestureDetector
from motion.gestures.events import GestureEvent
from motion.gestures.joints import (
    HAND_LEFT,
    HAND_RIGHT,
    HEAD,
    SHOULDER_CENTRE,
    SPINE,
    Point,
    dist,
    midpoint,
)


class ZoomDetector(GestureDetector):
    """``zoom`` — both hands held forward and still, then spread or brought together.

    Both hands held forward (each at least ``zoom_forward`` (0.6 S) in front of the shoulder
    centre, between the spine joint and ``zoom_max_height`` (1.0 S) above the head) and still
    (each slower than ``zoom_still_speed``, 1.0 S/s) for ``zoom_engage_s`` (0.5 s) engage the
    zoom at the current hand distance d0. While engaged, an event is sent each time d/d0 has
    moved by ``zoom_step`` (0.1) since the last one. Leaving the zone for more than
    ``zoom_leave_s`` (0.2 s), moving both hands together by more than ``zoom_drift`` (0.4 S)
    (lowering them) or bringing them within ``clap_close`` disengages.

    Value: the ratio d/d0 (> 1: hands spread, zoom in); ``detail["distance_m"]``: the hand
    distance.
    """

    def reset(self) -> None:
        """Forget everything, the previous frame's hands included."""
        super().reset()
        self._mid: Point | None = None  # the hands' midpoint when the zoom engaged
        self._last = 1.0  # the ratio last sent
        self._prev_hands: tuple[Point | None, Point | None, float] = (None, None, 0.0)

    def _forget(self) -> None:
        self._still_since: float | None = None
        self._out_since: float | None = None
        self._d0: float | None = None  # the hand distance (m) the zoom engaged at; None: idle

    def update(self, ctx: FrameContext) -> GestureEvent | None:
        """Consume one frame; return the zoom step it completes, if any."""
        event = self._step(ctx)
        self._prev_hands = (ctx.joints[HAND_LEFT], ctx.joints[HAND_RIGHT], ctx.timestamp)
        return event

    def _step(self, ctx: FrameContext) -> GestureEvent | None:
        found = self._track(ctx, HAND_LEFT, HAND_RIGHT, SHOULDER_CENTRE, SPINE)
        if found is None:
            return None
        hl, hr, sc, spine = found
        in_zone = self._in_zone((hl, hr), sc, spine, ctx.joints[HEAD], ctx)
        if self._d0 is not None:
            return self._engaged(self._d0, hl, hr, in_zone, ctx)
        self._engage(hl, hr, in_zone, ctx)
        return None

    @staticmethod
    def _in_zone(
        hands: tuple[Point, Point], sc: Point, spine: Point, head: Point | None, ctx: FrameContext
    ) -> bool:
        """Whether both hands are forward of the shoulder centre, between spine and head."""
        th, S = ctx.thresholds, ctx.scale
        top = (head[1] if head is not None else sc[1] + 0.6 * S) + th.zoom_max_height * S
        return not any(
            ctx.ahead(h, sc) < th.zoom_forward or not spine[1] <= h[1] <= top for h in hands
        )

    def _engaged(
        self, d0: float, hl: Point, hr: Point, in_zone: bool, ctx: FrameContext
    ) -> GestureEvent | None:
        """While engaged: disengage, or report the ratio when it moved by ``zoom_step``."""
        th, t, S = ctx.thresholds, ctx.timestamp, ctx.scale
        d_m = dist(hl, hr)
        if d_m / S <= th.clap_close:
            self._disengage()
            return None
        if not in_zone:
            if self._out_since is None:
                self._out_since = t
            if t - self._out_since > th.zoom_leave_s:
                self._disengage()
            return None
        self._out_since = None
        if self._mid is not None and dist(midpoint(hl, hr), self._mid) > th.zoom_drift * S:
            self._disengage()  # the hands moved away together
            return None
        ratio = d_m / d0
        if abs(ratio - self._last) >= th.zoom_step:
            self._last = ratio
            return GestureEvent("zoom", t, ctx.frame, ratio, {"distance_m": d_m})
        return None

    def _engage(self, hl: Point, hr: Point, in_zone: bool, ctx: FrameContext) -> None:
        """While idle: engage once the hands have been held still in the zone long enough."""
        if not (in_zone and self._still(hl, hr, ctx)):
            self._still_since = None
            return
        t = ctx.timestamp
        if self._still_since is None:
            self._still_since = self._prev_hands[2]
        if t - self._still_since >= ctx.thresholds.zoom_engage_s:
            self._d0, self._last, self._out_since = dist(hl, hr), 1.0, None
            self._mid = midpoint(hl, hr)

    def _still(self, hl: Point, hr: Point, ctx: FrameContext) -> bool:
        """Whether both hands, apart, moved slower than ``zoom_still_speed`` since the
        previous frame."""
        th, t, S = ctx.thresholds, ctx.timestamp, ctx.scale
        pl, pr, pt = self._prev_hands
        if not (dist(hl, hr) / S > th.clap_close and pl is not None and pr is not None and t > pt):
            return False
        limit = th.zoom_still_speed * S * (t - pt)
        return dist(hl, pl) <= limit and dist(hr, pr) <= limit

    def _disengage(self) -> None:
        self._d0, self._still_since = None, None
