""":class:`WaveDetector`: the right hand swings left and right."""

from __future__ import annotations

from motion.gestures.context import FrameContext
from motion.gestures.detectors.base import GestureDetector
from motion.gestures.events import GestureEvent
from motion.gestures.joints import HAND_LEFT, HAND_RIGHT, SHOULDER_RIGHT, Point, dist
from motion.gestures.thresholds import GestureThresholds


class WaveDetector(GestureDetector):
    """``wave`` — the right hand swings left and right.

    The hand's lateral offset from the right shoulder (along *right*, in S) is followed by a
    zig-zag detector whose strokes are monotone moves of at least ``wave_amplitude`` (0.3 S).
    ``wave_strokes`` (3) strokes in a row make one event per run, when each turning point comes
    within ``wave_max_stroke_s`` (0.7 s) of the previous and, for every completed stroke: its
    vertical range is at most ``wave_max_rise`` (0.6) times its lateral size (a wave, not a
    circle or a throw; no run starts while the hand is still rising or falling), the left hand
    moved less than ``wave_other_hand`` (0.5) times as far (not a clap, boxing or a two-hand
    wave), and the hands stayed more than ``clap_apart`` apart. The hand must stay no lower
    than ``wave_min_height`` (0.8 S) below the right shoulder; the run ends when it drops or
    stops.

    Value: the direction of the run's first stroke, +1 towards the user's right (next page),
    -1 towards the user's left (previous page); ``detail["strokes"]``.
    """

    def _forget(self) -> None:
        self._restart(None)

    def _restart(self, x: float | None, y: float = 0.0, t: float = 0.0) -> None:
        """Drop the run; a new one starts from lateral offset ``x`` (None: from the next frame)
        and height ``y`` at time ``t``."""
        self._dir = 0  # the current stroke's direction, 0 before the first stroke
        self._lo = self._hi = x  # the lateral range seen before the first stroke
        self._lo_t = self._hi_t = t
        self._ext = self._pivot = x if x is not None else 0.0  # the stroke's end and start
        self._ext_t = t
        self._ylo = self._yhi = y  # the current stroke's vertical range
        self._left: Point | None = None  # the left hand where the current stroke began
        self._left_move = 0.0
        self._strokes = 0
        self._first = 0
        self._fired = False

    def update(self, ctx: FrameContext) -> GestureEvent | None:
        """Consume one frame; return the wave it completes, if any."""
        found = self._track(ctx, HAND_RIGHT, SHOULDER_RIGHT)
        if found is None:
            return None
        hr, sr = found
        th, t, hl = ctx.thresholds, ctx.timestamp, ctx.joints[HAND_LEFT]
        x, y = ctx.lateral(hr, sr), ctx.height(hr, sr)
        low = y < -th.wave_min_height
        near = hl is not None and dist(hl, hr) < th.clap_apart * ctx.scale  # a clap, not a wave
        if low or near or self._lo is None or self._hi is None:
            self._restart(None if low or near else x, y, t)
            self._left = hl
            return None
        self._follow(y, hl)
        if self._dir == 0:
            going = self._first_stroke(self._lo, self._hi, x, y, hl, ctx)
        else:
            going = self._next_stroke(x, y, hl, ctx)
        if not going or self._fired or self._strokes < th.wave_strokes:
            return None
        self._fired = True
        return GestureEvent("wave", t, ctx.frame, float(self._first), {"strokes": self._strokes})

    def _follow(self, y: float, hl: Point | None) -> None:
        """Extend the current stroke's vertical range and the left hand's travel."""
        self._ylo = min(self._ylo, y)
        self._yhi = max(self._yhi, y)
        if hl is not None:
            if self._left is None:
                self._left = hl
            self._left_move = max(self._left_move, dist(hl, self._left))

    def _first_stroke(
        self, lo: float, hi: float, x: float, y: float, hl: Point | None, ctx: FrameContext
    ) -> bool:
        """Before any stroke: widen the lateral range [lo, hi]; the first stroke is complete
        when the range spans ``wave_amplitude``. Return False when the run was dropped or has
        no stroke yet."""
        th, t = ctx.thresholds, ctx.timestamp
        amp = th.wave_amplitude
        if x > hi:
            hi, self._hi_t = x, t
        if x < lo:
            lo, self._lo_t = x, t
        self._lo, self._hi = lo, hi
        spread = hi - lo
        if self._yhi - self._ylo > th.wave_max_rise * max(spread, amp):
            self._restart(x, y, t)  # the hand is rising or falling: no run starts yet
            self._left = hl
            return False
        if spread < amp:
            if t - max(self._hi_t, self._lo_t) > th.wave_max_stroke_s:
                self._restart(x, y, t)
            return False
        # The stroke ends at the extreme reached last.
        self._dir = 1 if self._hi_t >= self._lo_t else -1
        self._ext = hi if self._dir > 0 else lo
        self._pivot = lo if self._dir > 0 else hi
        self._ext_t = t
        self._strokes, self._first = 1, self._dir
        return True

    def _next_stroke(self, x: float, y: float, hl: Point | None, ctx: FrameContext) -> bool:
        """During a run: follow the current stroke, or turn into a new one. Return False when
        the run was dropped (the hand stopped)."""
        th, t = ctx.thresholds, ctx.timestamp
        if (x - self._ext) * self._dir > 0:
            self._ext, self._ext_t = x, t
        elif (self._ext - x) * self._dir >= th.wave_amplitude:
            # The stroke pivot → ext is complete; a new one (already ≥ amp) has begun.
            self._stroke(abs(self._ext - self._pivot), y, hl, ctx.scale, th)
            self._pivot = self._ext
            self._ext, self._ext_t = x, t
        elif t - self._ext_t > th.wave_max_stroke_s:
            self._restart(x, y, t)
            self._left = hl
            return False
        return True

    def _stroke(
        self, size: float, y: float, hl: Point | None, S: float, th: GestureThresholds
    ) -> None:
        """Judge the stroke of lateral ``size`` (in S) just completed, and count the new one.

        A completed stroke that is too vertical, or during which the left hand moved as much,
        breaks the run: the new stroke starts a run of its own.
        """
        too_vertical = self._yhi - self._ylo > th.wave_max_rise * size
        both_hands = self._left_move > th.wave_other_hand * size * S
        self._left, self._left_move = hl, 0.0
        self._dir = -self._dir
        if too_vertical or both_hands:  # a circle, a throw / a clap, boxing, a two-hand wave
            self._strokes, self._first, self._fired = 1, self._dir, False
        else:
            self._strokes += 1
        self._ylo = self._yhi = y
