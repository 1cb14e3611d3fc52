"""Gesture recognition on a live Kinect skeleton stream (SPEC §1.8, thesis §3.5)."""

from motion.gestures.events import GESTURES, GestureEvent, GestureName
from motion.gestures.recogniser import GestureRecogniser
from motion.gestures.synthetic import kinect_frames, synthesise_clap
from motion.gestures.thresholds import GestureThresholds

__all__ = [
    "GESTURES",
    "GestureEvent",
    "GestureName",
    "GestureRecogniser",
    "GestureThresholds",
    "kinect_frames",
    "synthesise_clap",
]
