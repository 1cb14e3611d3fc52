"""One detector per gesture, each fed a :class:`~motion.gestures.context.FrameContext` per frame."""

from motion.gestures.detectors.base import GestureDetector
from motion.gestures.detectors.clap import ClapDetector
from motion.gestures.detectors.hand_raised import HandRaisedDetector
from motion.gestures.detectors.rotate import RotateDetector
from motion.gestures.detectors.wave import WaveDetector
from motion.gestures.detectors.zoom import ZoomDetector

__all__ = [
    "ClapDetector",
    "GestureDetector",
    "HandRaisedDetector",
    "RotateDetector",
    "WaveDetector",
    "ZoomDetector",
]
