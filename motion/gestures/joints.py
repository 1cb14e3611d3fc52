"""The joints the gestures read (Kinect v1 indices), points as float triples, and distances."""

from __future__ import annotations

import math

from motion.skeleton import INDEX

HIP_CENTRE = INDEX["HipCenter"]
SPINE = INDEX["Spine"]
SHOULDER_CENTRE = INDEX["ShoulderCenter"]
HEAD = INDEX["Head"]
SHOULDER_LEFT = INDEX["ShoulderLeft"]
HAND_LEFT = INDEX["HandLeft"]
SHOULDER_RIGHT = INDEX["ShoulderRight"]
HAND_RIGHT = INDEX["HandRight"]
USED: tuple[int, ...] = (
    HIP_CENTRE,
    SPINE,
    SHOULDER_CENTRE,
    HEAD,
    SHOULDER_LEFT,
    HAND_LEFT,
    SHOULDER_RIGHT,
    HAND_RIGHT,
)
"""Every joint a gesture rule reads; the others are never looked at."""
V2_SPINE_SHOULDER = 20
"""Kinect v2's SpineShoulder, the counterpart of v1's ShoulderCenter (v2's joint 2 is the neck);
every other joint used here has the same index in both SDKs."""

Point = tuple[float, float, float]


def dist(a: Point, b: Point) -> float:
    """Euclidean distance between two points."""
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


def midpoint(a: Point, b: Point) -> Point:
    """The point halfway between two points."""
    return (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2]))
