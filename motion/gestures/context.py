""":class:`FrameContext`, what every gesture detector is given of one frame."""

from __future__ import annotations

from dataclasses import dataclass

from motion.gestures.joints import Point
from motion.gestures.thresholds import GestureThresholds


@dataclass(frozen=True)
class FrameContext:
    """One usable frame in the body's own frame, as :class:`~motion.gestures.GestureRecogniser`
    hands it to each detector.

    Attributes
    ----------
    joints : tuple of (float, float, float) or None
        Indexed by Kinect v1 joint index (:mod:`motion.gestures.joints`), camera-space metres;
        None for a joint that is not usable in this frame (and for the joints no gesture reads).
    timestamp : float
        Seconds; never smaller than the previous frame's.
    dt : float
        Seconds since the previous frame (0 when the timestamp did not advance).
    frame : int
        Index of the frame since the recogniser was created or reset.
    scale : float
        The body scale S (smoothed shoulder width, metres), > 0.
    right : (float, float)
        Horizontal (x, z) unit vector from the left to the right shoulder.
    thresholds : GestureThresholds
    """

    joints: tuple[Point | None, ...]
    timestamp: float
    dt: float
    frame: int
    scale: float
    right: tuple[float, float]
    thresholds: GestureThresholds

    def lateral(self, point: Point, origin: Point) -> float:
        """How far ``point`` is from ``origin`` along *right* (towards the user's right), in S."""
        return (
            (point[0] - origin[0]) * self.right[0] + (point[2] - origin[2]) * self.right[1]
        ) / self.scale

    def height(self, point: Point, origin: Point) -> float:
        """How far ``point`` is above ``origin`` (camera +Y), in S."""
        return (point[1] - origin[1]) / self.scale

    def ahead(self, point: Point, origin: Point) -> float:
        """How far ``point`` is in front of ``origin`` along *forward* = up × right, in S."""
        # forward = up × right = (right_z, 0, -right_x) in (x, y, z)
        fx, fz = self.right[1], -self.right[0]
        return ((point[0] - origin[0]) * fx + (point[2] - origin[2]) * fz) / self.scale
