"""The wave: its direction, at least three strokes, and the detector alone."""

from __future__ import annotations

import math

import pytest

from motion.gestures.context import FrameContext
from motion.gestures.detectors import WaveDetector
from motion.gestures.joints import HAND_LEFT, HAND_RIGHT, SHOULDER_RIGHT
from tests.motion.gestures.performer import (
    BODIES,
    FPS_CHOICES,
    context,
    names,
    run,
    standing_pose,
    wave_motion,
)


@pytest.mark.parametrize("fps", FPS_CHOICES)
@pytest.mark.parametrize(("size", "distance", "lateral"), BODIES)
@pytest.mark.parametrize("first", [1.0, -1.0])
def test_wave_once_with_direction(
    fps: float, size: float, distance: float, lateral: float, first: float
) -> None:
    events = run(wave_motion(standing_pose(size, distance, lateral), fps, first=first), fps)
    assert names(events) == ["wave"]
    assert events[0].value == first
    assert events[0].detail["strokes"] >= 3


def test_one_back_and_forth_is_not_a_wave() -> None:
    assert run(wave_motion(standing_pose(), 30.0, cycles=0.5), 30.0) == []


# --- the detector alone -----------------------------------------------------------------------


def swing(first: float, left_follows: bool = False) -> list[FrameContext]:
    """2 s of the right hand swinging ±0.5 S at 1.5 Hz beside the right shoulder (S = 1 m),
    ``first`` = +1 towards the right; the left hand still, or swinging the same way."""
    frames = []
    for i in range(60):
        t = i / 30
        x = first * 0.5 * math.sin(2 * math.pi * 1.5 * t)
        left_x = -1.5 + (x if left_follows else 0.0)
        joints = {
            SHOULDER_RIGHT: (0.0, 0.0, 0.0),
            HAND_RIGHT: (x, 0.3, -0.2),
            HAND_LEFT: (left_x, -1.0, 0.0),
        }
        frames.append(context(t, joints, frame=i))
    return frames


@pytest.mark.parametrize("first", [1.0, -1.0])
def test_wave_detector_alone(first: float) -> None:
    wave = WaveDetector()
    events = [e for e in (wave.update(ctx) for ctx in swing(first)) if e is not None]
    assert [(e.name, e.value) for e in events] == [("wave", first)]
    assert events[0].detail["strokes"] == 3  # one event per run, on its third stroke
    wave.reset()
    assert [e for e in (wave.update(ctx) for ctx in swing(first)) if e is not None] == events


def test_wave_detector_ignores_a_two_hand_wave() -> None:
    wave = WaveDetector()
    assert all(wave.update(ctx) is None for ctx in swing(1.0, left_follows=True))
