"""The stream's optional floor plane: in ``hello`` or in frames, it levels the captured query."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from motion.limits import DEFAULT_LIMITS
from motion.pipeline import to_points
from motion.sample_data import generate_clip
from service.search import motion_from_frames
from service.stream import StreamSession

TILT = Rotation.from_euler("x", 11.0, degrees=True).as_matrix()


def _records(n: int = 30) -> list[dict[str, object]]:
    """A generated walk as Kinect v1 frames seen by a camera tilted by 11°."""
    points = to_points(generate_clip("walk", np.random.default_rng(4)))
    from motion.mapping import map_to_common

    common = map_to_common(points)
    metres = common.positions[:n] @ TILT.T / 100.0
    return [
        {"timestamp": i / 30.0, "joints": metres[i].round(5).tolist()} for i in range(len(metres))
    ]


def _floor() -> list[float]:
    return [*(TILT @ np.array([0.0, 1.0, 0.0])).tolist(), 1.0]


def test_hello_floor_rides_on_the_search_request_and_levels_the_query() -> None:
    session = StreamSession(max_capture_frames=1000)
    replies, _ = session.handle({"type": "hello", "fps": 30, "floor": _floor()})
    assert replies[0]["floor"] == _floor()
    session.handle({"type": "capture", "action": "start"})
    for record in _records():
        session.handle({"type": "frame", **record})
    _, request = session.handle({"type": "capture", "action": "stop"})
    assert request is not None and request.floor == _floor()
    motion = motion_from_frames(
        request.records, fps=None, limits=DEFAULT_LIMITS, name="capture", floor=request.floor
    )
    levelling = motion.transform.levelling
    assert levelling.applied and levelling.source == "floor-plane"
    assert abs(levelling.tilt_deg - 11.0) < 1e-3


def test_frames_may_carry_the_floor_themselves() -> None:
    session = StreamSession(max_capture_frames=1000)
    session.handle({"type": "capture", "action": "start"})
    for record in _records():
        replies, _ = session.handle({"type": "frame", **record, "floor": _floor()})
        assert not [r for r in replies if r["type"] == "error"]
    _, request = session.handle({"type": "capture", "action": "stop"})
    assert request is not None and request.floor is None
    motion = motion_from_frames(request.records, fps=None, limits=DEFAULT_LIMITS, name="capture")
    assert motion.transform.levelling.source == "floor-plane"


def test_a_bad_hello_floor_is_an_error_and_a_stream_without_one_is_unchanged() -> None:
    session = StreamSession(max_capture_frames=1000)
    replies, _ = session.handle({"type": "hello", "floor": [0, 1]})
    assert replies[0]["type"] == "error" and "floor" in replies[0]["detail"]
    assert session.floor is None
    motion = motion_from_frames(_records(), fps=None, limits=DEFAULT_LIMITS, name="capture")
    assert not motion.transform.levelling.applied  # the default: estimates are not applied
