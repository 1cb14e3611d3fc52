"""The clap: one per clap at any body size and frame rate, one per burst, and the detector alone."""

from __future__ import annotations

import pytest

from motion.clip import FloatArray
from motion.gestures import GestureRecogniser, GestureThresholds
from motion.gestures.detectors import ClapDetector
from motion.gestures.joints import HAND_LEFT, HAND_RIGHT, HEAD, HIP_CENTRE
from tests.motion.gestures.performer import (
    BODIES,
    FPS_CHOICES,
    I,
    animate,
    clap_motion,
    context,
    frame_of,
    lerp,
    names,
    place_arm,
    run,
    standing_pose,
)


@pytest.mark.parametrize("fps", FPS_CHOICES)
@pytest.mark.parametrize(("size", "distance", "lateral"), BODIES)
def test_one_clap(fps: float, size: float, distance: float, lateral: float) -> None:
    base = standing_pose(size, distance, lateral)
    events = run(clap_motion(base, fps, (1.0,)), fps)
    assert names(events) == ["clap"]
    assert abs(events[0].timestamp - 1.0) <= 0.15
    assert events[0].value is None and events[0].detail["distance_m"] < 0.2 * size
    # The closing began 0.12 s before the contact (the hands 1.4 S apart then 0.1 S).
    assert 0.0 < events[0].timestamp - events[0].detail["apart_timestamp"] <= 0.15


# --- debounce, refractory period ------------------------------------------------------------


@pytest.mark.parametrize("fps", FPS_CHOICES)
def test_a_burst_of_claps_is_one_clap(fps: float) -> None:
    events = run(clap_motion(standing_pose(), fps, (1.0, 1.5, 2.0, 2.5)), fps)
    assert names(events) == ["clap"]
    assert abs(events[0].timestamp - 1.0) <= 0.15


@pytest.mark.parametrize("fps", FPS_CHOICES)
def test_claps_further_apart_than_the_refractory_period_count(fps: float) -> None:
    events = run(clap_motion(standing_pose(), fps, (1.0, 3.0, 6.0)), fps)
    assert names(events) == ["clap"] * 3
    refractory = GestureThresholds().clap_refractory_s
    custom = run(
        clap_motion(standing_pose(), fps, (1.0, 3.0, 6.0)),
        fps,
        rec=GestureRecogniser(fps, clap_refractory_s=2.5),
    )
    assert refractory < 2.0 and names(custom) == ["clap", "clap"]  # 3.0 falls in 1.0 + 2.5


def test_hands_held_together_is_not_a_clap() -> None:
    """Hands brought together slowly (more than clap_max_approach_s) and kept there."""
    base = standing_pose()
    ax = frame_of(base)
    w = float(ax["width"])
    centre = base[I["ShoulderCenter"]] + ax["forward"] * 0.9 * w - ax["up"] * 0.6 * w

    def move(pose: FloatArray, t: float) -> None:
        for side, sign in (("Left", -1.0), ("Right", 1.0)):
            far = centre + sign * ax["right"] * 0.6 * w
            near = centre + sign * ax["right"] * 0.05 * w
            place_arm(pose, side, lerp(far, near, (t - 0.5) / 2.0))

    assert "clap" not in names(run(animate(base, 30.0, 4.0, move), 30.0))  # (it zooms)


# --- the detector alone -----------------------------------------------------------------------


def hands(t: float, gap: float, height: float = 0.0) -> dict[int, tuple[float, float, float]]:
    """Hands ``gap`` S apart at ``height`` (S = 1 m), between the hip centre and the head."""
    return {
        HAND_LEFT: (-0.5 * gap, height, -0.5),
        HAND_RIGHT: (0.5 * gap, height, -0.5),
        HIP_CENTRE: (0.0, -1.0, 0.0),
        HEAD: (0.0, 1.0, 0.0),
    }


def test_clap_detector_alone() -> None:
    """Apart, then met: a clap; held together, parted and met again within the refractory
    period: swallowed; after a reset, the next meeting counts at once."""
    clap = ClapDetector()
    gaps = [1.2, 0.6, 0.3, 0.3, 1.2, 0.3]
    events = [clap.update(context(i / 10, hands(i / 10, g), frame=i)) for i, g in enumerate(gaps)]
    assert [e is not None for e in events] == [False, False, True, False, False, False]
    first = events[2]
    assert first is not None and (first.name, first.frame, first.value) == ("clap", 2, None)
    assert first.detail == {"distance_m": pytest.approx(0.3), "apart_timestamp": 0.0}
    clap.reset()
    assert clap.update(context(0.6, hands(0.6, 1.2))) is None
    assert clap.update(context(0.7, hands(0.7, 0.3))) is not None


def test_clap_detector_needs_a_quick_approach_at_clap_height() -> None:
    clap = ClapDetector()
    assert clap.update(context(0.0, hands(0.0, 1.2))) is None
    assert clap.update(context(0.7, hands(0.7, 0.3))) is None  # apart 0.7 s before: too slow
    over_head = ClapDetector()
    assert over_head.update(context(0.0, hands(0.0, 1.2, height=1.1))) is None
    assert over_head.update(context(0.1, hands(0.1, 0.3, height=1.1))) is None
