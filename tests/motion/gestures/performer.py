"""The synthetic performer shared by the gesture tests, and ways to feed it to the recogniser.

The performer is the canonical skeleton of ``motion.skeleton`` standing with the arms down,
facing the sensor in Kinect camera space (metres, y up, z away from the sensor, the performer's
right on +x); the hands are then animated by small keyframe functions. :func:`context` builds
a detector's :class:`~motion.gestures.context.FrameContext` from hand-placed joints, to feed one
detector alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

from motion import skeleton
from motion.clip import FloatArray
from motion.gestures import GestureEvent, GestureRecogniser, GestureThresholds
from motion.gestures.context import FrameContext
from motion.gestures.joints import Point

I = skeleton.INDEX  # noqa: E741
FPS_CHOICES = (15.0, 30.0)
ARM = ("Shoulder", "Elbow", "Wrist", "Hand")

BODIES = [(1.0, 2.5, 0.0), (0.8, 1.8, 0.3), (1.2, 3.5, -0.4)]


# --- a synthetic performer ----------------------------------------------------------------------


def standing_pose(size: float = 1.0, distance: float = 2.5, lateral: float = 0.0) -> FloatArray:
    """The canonical skeleton with the arms hanging, facing the sensor, in camera metres."""
    pose = np.zeros((skeleton.N_JOINTS, 3))
    for j in skeleton.hierarchy_order():
        parent = skeleton.PARENTS[j]
        if parent < 0:
            continue
        direction = skeleton.REST_DIRECTIONS[j]
        name = skeleton.JOINTS[j]
        if name[:-4] in ARM[1:] or name[:-5] in ARM[1:]:  # elbows, wrists, hands hang down
            direction = np.array([0.0, -1.0, 0.0])
        pose[j] = pose[parent] + direction * skeleton.BONE_LENGTHS_CM[j]
    # Common space (left on +X, facing +Z) → camera space facing the sensor (right on +x).
    camera = pose * np.array([-1.0, 1.0, -1.0]) * (size / 100.0)
    camera[:, 1] += 0.2  # hip centre about 20 cm above the sensor's height
    return camera + np.array([lateral, 0.0, distance])


def frame_of(pose: FloatArray) -> dict[str, FloatArray]:
    """Body axes of a pose: right, up, forward unit vectors and the shoulder width."""
    right = pose[I["ShoulderRight"]] - pose[I["ShoulderLeft"]]
    width = float(np.linalg.norm(right))
    right = right / width
    up = np.array([0.0, 1.0, 0.0])
    return {"right": right, "up": up, "forward": np.cross(up, right), "width": np.array(width)}


def place_arm(pose: FloatArray, side: str, hand: FloatArray) -> None:
    """Put a hand at ``hand`` and bend the arm plausibly (elbow below the shoulder-hand line)."""
    shoulder = pose[I["Shoulder" + side]]
    elbow = 0.5 * (shoulder + hand) - np.array([0.0, 0.08, 0.0])
    pose[I["Elbow" + side]] = elbow
    pose[I["Wrist" + side]] = hand + 0.25 * (elbow - hand)
    pose[I["Hand" + side]] = hand


Animator = Callable[[FloatArray, float], None]
"""Changes a copy of the base pose in place for time t (seconds)."""


def animate(base: FloatArray, fps: float, duration: float, move: Animator) -> FloatArray:
    n = round(duration * fps)
    frames = np.repeat(base[None], n, axis=0)
    for i in range(n):
        move(frames[i], i / fps)
    return frames


def smooth(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def lerp(a: FloatArray, b: FloatArray, s: float) -> FloatArray:
    return np.asarray(a + smooth(s) * (b - a), dtype=np.float64)


def clap_motion(base: FloatArray, fps: float, times: tuple[float, ...]) -> FloatArray:
    """Claps whose contacts happen at ``times``: hands open in front, meet, open, rest."""
    ax = frame_of(base)
    w = float(ax["width"])
    centre = base[I["ShoulderCenter"]] + ax["forward"] * 0.9 * w - ax["up"] * 0.6 * w
    rest = {s: base[I["Hand" + s]].copy() for s in ("Left", "Right")}
    sign = {"Left": -1.0, "Right": 1.0}

    def move(pose: FloatArray, t: float) -> None:
        near = min(times, key=lambda c: abs(t - c))
        u = t - near
        for side in ("Left", "Right"):
            opened = centre + sign[side] * ax["right"] * 0.7 * w
            shut = centre + sign[side] * ax["right"] * 0.05 * w
            if abs(u) <= 0.12:  # closing / opening, 0.12 s each way
                hand = lerp(shut, opened, abs(u) / 0.12)
            elif abs(u) <= 0.45:
                hand = lerp(opened, rest[side], (abs(u) - 0.12) / 0.33)
            else:
                hand = rest[side]
            place_arm(pose, side, hand)

    return animate(base, fps, max(times) + 1.5, move)


def raise_motion(base: FloatArray, fps: float, hold: float = 1.5) -> FloatArray:
    ax = frame_of(base)
    w = float(ax["width"])
    top = base[I["ShoulderRight"]] + ax["up"] * 1.4 * w + ax["right"] * 0.2 * w
    rest = base[I["HandRight"]].copy()

    def move(pose: FloatArray, t: float) -> None:
        if t < 0.5:
            hand = rest
        elif t < 1.0:
            hand = lerp(rest, top, (t - 0.5) / 0.5)
        elif t < 1.0 + hold:
            hand = top
        else:
            hand = lerp(top, rest, (t - 1.0 - hold) / 0.5)
        place_arm(pose, "Right", hand)

    return animate(base, fps, 2.5 + hold, move)


def wave_motion(
    base: FloatArray, fps: float, cycles: float = 3.0, hz: float = 1.5, first: float = 1.0
) -> FloatArray:
    """The right hand up at head height, swinging ±0.5 S sideways; ``first`` = +1 starts to the
    performer's right."""
    ax = frame_of(base)
    w = float(ax["width"])
    centre = base[I["ShoulderRight"]] + ax["up"] * 0.5 * w + ax["right"] * 0.3 * w
    rest = base[I["HandRight"]].copy()
    wave_end = 0.8 + cycles / hz

    def move(pose: FloatArray, t: float) -> None:
        if t < 0.8:
            hand = lerp(rest, centre, t / 0.6)
        elif t < wave_end:
            phase = 2 * math.pi * hz * (t - 0.8)
            hand = centre + ax["right"] * (first * 0.5 * w * math.sin(phase))
        else:
            hand = lerp(centre, rest, (t - wave_end) / 0.6)
        place_arm(pose, "Right", hand)

    return animate(base, fps, wave_end + 1.5, move)


def zoom_motion(base: FloatArray, fps: float, start: float = 0.8, end: float = 2.0) -> FloatArray:
    """Both hands forward at chest height, held still, then spread from ``start`` to ``end``
    shoulder widths apart."""
    ax = frame_of(base)
    w = float(ax["width"])
    centre = base[I["ShoulderCenter"]] + ax["forward"] * 1.2 * w - ax["up"] * 0.3 * w
    rest = {s: base[I["Hand" + s]].copy() for s in ("Left", "Right")}
    sign = {"Left": -1.0, "Right": 1.0}

    def move(pose: FloatArray, t: float) -> None:
        for side in ("Left", "Right"):
            first = centre + sign[side] * ax["right"] * 0.5 * start * w
            last = centre + sign[side] * ax["right"] * 0.5 * end * w
            if t < 0.6:
                hand = lerp(rest[side], first, t / 0.6)
            elif t < 1.6:
                hand = first
            elif t < 2.6:
                hand = lerp(first, last, t - 1.6)
            elif t < 3.2:
                hand = last
            else:
                hand = lerp(last, rest[side], (t - 3.2) / 0.6)
            place_arm(pose, side, hand)

    return animate(base, fps, 4.3, move)


def rotate_motion(
    base: FloatArray, fps: float, turns: float = 2.0, hz: float = 1.0, direction: float = 1.0
) -> FloatArray:
    """The right arm circles in the frontal plane (``direction`` +1: right → up → left as the
    performer sees it)."""
    ax = frame_of(base)
    w = float(ax["width"])
    centre = base[I["ShoulderRight"]] + ax["right"] * 0.6 * w
    radius = 0.8 * w
    rest = base[I["HandRight"]].copy()
    start = centre - ax["up"] * radius
    end_t = 0.8 + turns / hz

    def move(pose: FloatArray, t: float) -> None:
        if t < 0.8:
            hand = lerp(rest, start, t / 0.6)
        elif t < end_t:
            angle = -math.pi / 2 + direction * 2 * math.pi * hz * (t - 0.8)
            hand = centre + radius * (math.cos(angle) * ax["right"] + math.sin(angle) * ax["up"])
        else:
            hand = lerp(start, rest, (t - end_t) / 0.6)
        place_arm(pose, "Right", hand)

    return animate(base, fps, end_t + 1.5, move)


def run(
    frames: FloatArray,
    fps: float,
    tracking: np.ndarray | None = None,
    rec: GestureRecogniser | None = None,
    t0: float = 0.0,
) -> list[GestureEvent]:
    rec = rec or GestureRecogniser(fps=fps)
    events: list[GestureEvent] = []
    for i, pose in enumerate(frames):
        state = None if tracking is None else tracking[i]
        events += rec.update(pose, state, t0 + i / fps)
    return events


def run_with(
    rec: GestureRecogniser, frames: FloatArray, stamps: list[np.float32]
) -> list[GestureEvent]:
    return [e for pose, t in zip(frames, stamps, strict=True) for e in rec.update(pose, None, t)]


def names(events: list[GestureEvent]) -> list[str]:
    return [e.name for e in events]


# --- one detector alone -----------------------------------------------------------------------


def context(
    t: float,
    joints: Mapping[int, Point],
    *,
    dt: float = 1 / 30,
    frame: int = 0,
    scale: float = 1.0,
    right: tuple[float, float] = (1.0, 0.0),
) -> FrameContext:
    """A frame as a detector sees it: the given joints (the others missing), a body of scale
    ``scale`` whose right is ``right`` (default +x, so forward is -z, towards the sensor), the
    default thresholds."""
    points: list[Point | None] = [None] * skeleton.N_JOINTS
    for j, p in joints.items():
        points[j] = p
    return FrameContext(tuple(points), t, dt, frame, scale, right, GestureThresholds())
