""":class:`HandRaisedDetector`: the right hand held above the head."""

from __future__ import annotations

from motion.gestures.context import FrameContext
from motion.gestures.detectors.base import GestureDetector
from motion.gestures.events import GestureEvent
from motion.gestures.joints import HAND_RIGHT, HEAD


class HandRaisedDetector(GestureDetector):
    """``hand_raised`` — the right hand held above the head.

    The right hand above the head joint by ``raise_margin`` (0.15 S) for ``raise_hold_s``
    (0.8 s) gives one event; it re-arms once the hand is below the head joint. Value: None;
    ``detail["height_m"]``: how far above the head.
    """

    def _forget(self) -> None:
        self._since: float | None = None
        self._fired = False

    def update(self, ctx: FrameContext) -> GestureEvent | None:
        """Consume one frame; return the raised hand it completes, if any."""
        found = self._track(ctx, HAND_RIGHT, HEAD)
        if found is None:
            return None
        hr, head = found
        th, t = ctx.thresholds, ctx.timestamp
        above = hr[1] - head[1]
        if above < 0.0:
            self._forget()
        elif above >= th.raise_margin * ctx.scale:
            if self._since is None:
                self._since = t
            if not self._fired and t - self._since >= th.raise_hold_s:
                self._fired = True
                return GestureEvent("hand_raised", t, ctx.frame, None, {"height_m": above})
        return None
