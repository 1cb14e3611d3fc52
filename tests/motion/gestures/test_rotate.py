"""The rotation: one event per full turn in one direction, and the detector alone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from motion.clip import FloatArray
from motion.gestures.context import FrameContext
from motion.gestures.detectors import RotateDetector
from motion.gestures.joints import HAND_RIGHT, SHOULDER_RIGHT
from tests.motion.gestures.performer import (
    BODIES,
    FPS_CHOICES,
    I,
    animate,
    context,
    frame_of,
    names,
    place_arm,
    rotate_motion,
    run,
    standing_pose,
)


@pytest.mark.parametrize("fps", FPS_CHOICES)
@pytest.mark.parametrize(("size", "distance", "lateral"), BODIES)
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_rotate_counts_turns(
    fps: float, size: float, distance: float, lateral: float, direction: float
) -> None:
    events = run(
        rotate_motion(standing_pose(size, distance, lateral), fps, turns=2.6, direction=direction),
        fps,
    )
    assert names(events) == ["rotate", "rotate"]  # one per full turn
    for e in events:
        assert e.value is not None and np.sign(e.value) == direction
        assert 360.0 <= abs(e.value) < 400.0


def test_rotate_back_and_forth_does_not_add_up() -> None:
    """0.9 turn forward, 0.5 back, three times over (1.7 turns net, at one turn per second):
    no full turn in one direction, so no event, since each reversal clears the sum."""
    fps = 30.0
    base = standing_pose()
    ax = frame_of(base)
    w = float(ax["width"])
    centre = base[I["ShoulderRight"]] + ax["right"] * 0.6 * w
    turns_at = [0.0, 0.9, 0.4, 1.3, 0.8, 1.7]  # at 0, 0.9, 1.4, 2.3, 2.8, 3.7 s
    times = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(turns_at)))])

    def move(pose: FloatArray, t: float) -> None:
        angle = -math.pi / 2 + 2 * math.pi * float(np.interp(t, times, turns_at))
        hand = centre + 0.8 * w * (math.cos(angle) * ax["right"] + math.sin(angle) * ax["up"])
        place_arm(pose, "Right", hand)

    assert run(animate(base, fps, 4.0, move), fps) == []


# --- the detector alone -----------------------------------------------------------------------


def circle(turns: float, direction: float, hz: float = 1.0) -> list[FrameContext]:
    """The right hand circling 0.8 S around a point 0.6 S right of the shoulder (S = 1 m),
    from the bottom, ``direction`` +1 counter-clockwise as the user sees it."""
    frames = []
    for i in range(round(30 * turns / hz) + 1):
        t = i / 30
        angle = -math.pi / 2 + direction * 2 * math.pi * hz * t
        hand = (0.6 + 0.8 * math.cos(angle), 0.8 * math.sin(angle), -0.2)
        frames.append(context(t, {SHOULDER_RIGHT: (0.0, 0.0, 0.0), HAND_RIGHT: hand}, frame=i))
    return frames


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_rotate_detector_alone(direction: float) -> None:
    rotate = RotateDetector()
    events = [e for e in (rotate.update(ctx) for ctx in circle(2.6, direction)) if e is not None]
    assert [e.name for e in events] == ["rotate", "rotate"]
    for e in events:
        assert e.value is not None and np.sign(e.value) == direction
        assert 360.0 <= abs(e.value) < 400.0


def test_rotate_detector_a_slow_circle_stalls() -> None:
    """At 0.1 turn/s (36°/s, under rotate_min_speed_deg_s) the sum keeps being cleared."""
    rotate = RotateDetector()
    assert all(rotate.update(ctx) is None for ctx in circle(1.5, 1.0, hz=0.1))
