""":class:`GestureDetector`, the base of the per-gesture detectors."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

from motion.gestures.context import FrameContext
from motion.gestures.events import GestureEvent
from motion.gestures.joints import Point


class GestureDetector(ABC):
    """One gesture's rule and the few numbers of state it keeps between frames.

    A detector is fed one :class:`~motion.gestures.context.FrameContext` per usable frame (one
    where the body scale is known) and returns the event that frame completes, if any. When
    the joints its gesture needs are missing for more than ``max_gap_s``, it forgets the
    gesture in progress (:meth:`_forget`).
    """

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Forget everything, as a new detector."""
        self._seen_t = -math.inf
        self._forget()

    @abstractmethod
    def update(self, ctx: FrameContext) -> GestureEvent | None:
        """Consume one frame; return the event it completes, if any."""

    @abstractmethod
    def _forget(self) -> None:
        """Drop the gesture in progress (on reset, and after a tracking gap)."""

    def _track(self, ctx: FrameContext, *joints: int) -> tuple[Point, ...] | None:
        """The gesture's joints in this frame, or ``None`` (and the gap rule) if one is missing."""
        points = [ctx.joints[j] for j in joints]
        if any(p is None for p in points):
            self._missing(ctx)
            return None
        self._seen(ctx)
        return tuple(p for p in points if p is not None)

    def _missing(self, ctx: FrameContext) -> None:
        """The gesture's joints are missing in this frame: forget it once the gap is too long."""
        if ctx.timestamp - self._seen_t > ctx.thresholds.max_gap_s:
            self._forget()

    def _seen(self, ctx: FrameContext) -> None:
        """The gesture's joints are present in this frame."""
        self._seen_t = ctx.timestamp
