"""The raised hand: held long enough, once, and the detector alone."""

from __future__ import annotations

import pytest

from motion.gestures.context import FrameContext
from motion.gestures.detectors import HandRaisedDetector
from motion.gestures.joints import HAND_RIGHT, HEAD
from tests.motion.gestures.performer import (
    BODIES,
    FPS_CHOICES,
    context,
    names,
    raise_motion,
    run,
    standing_pose,
)


@pytest.mark.parametrize("fps", FPS_CHOICES)
@pytest.mark.parametrize(("size", "distance", "lateral"), BODIES)
def test_hand_raised_once(fps: float, size: float, distance: float, lateral: float) -> None:
    events = run(raise_motion(standing_pose(size, distance, lateral), fps), fps)
    assert names(events) == ["hand_raised"]
    # Above the head from about t = 0.85 s; held 0.8 s.
    assert 1.5 <= events[0].timestamp <= 1.9


def test_hand_raised_briefly_is_not_held() -> None:
    assert run(raise_motion(standing_pose(), 30.0, hold=0.2), 30.0) == []


# --- the detector alone -----------------------------------------------------------------------


def right_hand(t: float, above: float, head: bool = True) -> FrameContext:
    """The right hand ``above`` S over the head (S = 1 m); ``head=False``: the head is lost."""
    joints = {HAND_RIGHT: (0.3, 1.0 + above, 0.0)}
    if head:
        joints[HEAD] = (0.0, 1.0, 0.0)
    return context(t, joints, dt=0.1)


def feed(detector: HandRaisedDetector, frames: list[FrameContext]) -> list[float]:
    events = [detector.update(ctx) for ctx in frames]
    return [e.timestamp for e in events if e is not None]


def test_hand_raised_detector_alone() -> None:
    """Held 0.8 s above the head: one event; it re-arms only once the hand is below the head."""
    raised = HandRaisedDetector()
    up = [right_hand(i / 10, 0.2) for i in range(15)]  # 0.0 … 1.4 s
    down = [right_hand(1.5, -0.1)]
    again = [right_hand(1.6 + i / 10, 0.2) for i in range(10)]  # 1.6 … 2.5 s
    assert feed(raised, up + down + again) == pytest.approx([0.8, 2.4])
    fresh = HandRaisedDetector()
    (event,) = [e for e in (fresh.update(ctx) for ctx in up) if e is not None]
    assert (event.name, event.value) == ("hand_raised", None)
    assert event.detail["height_m"] == pytest.approx(0.2)


def test_hand_raised_detector_forgets_after_a_tracking_gap() -> None:
    """The head lost for longer than max_gap_s (0.5 s) restarts the hold; not a shorter loss."""
    hold = [right_hand(i / 10, 0.2) for i in range(5)]  # 0.0 … 0.4 s
    long_gap = [right_hand(0.5 + i / 10, 0.2, head=False) for i in range(6)]  # 0.5 … 1.0 s
    after = [right_hand(1.1 + i / 10, 0.2) for i in range(5)]  # 1.1 … 1.5 s
    assert feed(HandRaisedDetector(), hold + long_gap + after) == []
    short_gap = long_gap[:3]
    assert feed(HandRaisedDetector(), hold + short_gap + after) == pytest.approx([1.1])
