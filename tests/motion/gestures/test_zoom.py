"""The zoom: the hand-distance ratio once engaged, and the detector alone."""

from __future__ import annotations

import pytest

from motion.gestures.context import FrameContext
from motion.gestures.detectors import ZoomDetector
from motion.gestures.joints import HAND_LEFT, HAND_RIGHT, HEAD, SHOULDER_CENTRE, SPINE
from tests.motion.gestures.performer import (
    BODIES,
    FPS_CHOICES,
    context,
    names,
    run,
    standing_pose,
    zoom_motion,
)


@pytest.mark.parametrize("fps", FPS_CHOICES)
@pytest.mark.parametrize(("size", "distance", "lateral"), BODIES)
def test_zoom_reports_the_distance_ratio(
    fps: float, size: float, distance: float, lateral: float
) -> None:
    events = run(zoom_motion(standing_pose(size, distance, lateral), fps), fps)
    assert set(names(events)) == {"zoom"}
    assert all(e.timestamp >= 1.6 for e in events)  # engaged after 0.5 s held still
    spread = [e for e in events if e.timestamp < 3.2]
    ratios = [e.value for e in spread]
    assert ratios == sorted(ratios)  # spreading the hands only ever zooms in
    assert ratios[-1] == pytest.approx(2.0 / 0.8, rel=0.1)  # 0.8 → 2.0 shoulder widths
    assert 8 <= len(spread) <= 16  # one per 0.1 of ratio change, not one per frame
    width = size * 0.36
    assert spread[-1].detail["distance_m"] == pytest.approx(2.0 * width, rel=0.1)
    # Dropping the hands (they move away together) ends the zoom within one more event.
    assert len(events) - len(spread) <= 1


def test_zoom_in_and_out() -> None:
    events = run(zoom_motion(standing_pose(), 30.0, start=1.6, end=0.8), 30.0)
    assert set(names(events)) == {"zoom"}
    assert events[-1].value == pytest.approx(0.5, abs=0.06)


# --- the detector alone -----------------------------------------------------------------------


def hands_forward(t: float, gap: float, shift: float = 0.0) -> FrameContext:
    """Both hands 1 S in front of the shoulder centre, ``gap`` S apart around ``shift`` S to
    the right (S = 1 m)."""
    joints = {
        SHOULDER_CENTRE: (0.0, 0.0, 0.0),
        SPINE: (0.0, -0.5, 0.0),
        HEAD: (0.0, 0.5, 0.0),
        HAND_LEFT: (shift - 0.5 * gap, -0.2, -1.0),
        HAND_RIGHT: (shift + 0.5 * gap, -0.2, -1.0),
    }
    return context(t, joints)


def test_zoom_detector_alone() -> None:
    """Held still 0.8 S apart for 1 s, then spread to 1.6 S in 1 s: engaged after 0.5 s, then
    one event per 0.1 of ratio; brought within clap_close, it disengages."""
    zoom = ZoomDetector()
    held = [hands_forward(i / 30, 0.8) for i in range(30)]
    spread = [hands_forward(1.0 + i / 30, 0.8 + 0.8 * i / 30) for i in range(31)]
    assert all(zoom.update(ctx) is None for ctx in held)
    events = [e for e in (zoom.update(ctx) for ctx in spread) if e is not None]
    ratios = [e.value for e in events if e.value is not None]
    assert {e.name for e in events} == {"zoom"} and 8 <= len(ratios) == len(events) <= 10
    steps = [b - a for a, b in zip([1.0, *ratios], ratios, strict=False)]
    assert all(step >= 0.1 for step in steps)  # one event per 0.1 of ratio, spreading: zoom in
    assert ratios[-1] == pytest.approx(2.0, abs=0.05)
    assert events[-1].detail["distance_m"] == pytest.approx(1.6, abs=0.05)
    assert zoom.update(hands_forward(2.1, 0.3)) is None  # hands together: disengaged
    assert zoom.update(hands_forward(2.2, 1.6)) is None  # spread again, but not engaged


def test_zoom_detector_needs_the_hands_still_first() -> None:
    """A quick spread (each hand at 1.3 S/s) zooms after the hands were held still, not after
    they moved sideways together at 1.5 S/s (over zoom_still_speed): it was never engaged."""
    held = [hands_forward(i / 30, 0.8, shift=0.75) for i in range(30)]
    moving = [hands_forward(i / 30, 0.8, shift=-0.75 + 1.5 * i / 30) for i in range(30)]
    spread = [hands_forward(1.0 + i / 30, 0.8 + 0.8 * i / 9, shift=0.75) for i in range(1, 10)]
    for before, zooms in ((held, True), (moving, False)):
        zoom = ZoomDetector()
        events = [e for e in (zoom.update(ctx) for ctx in before + spread) if e is not None]
        assert bool(events) == zooms
