"""The gesture names and :class:`GestureEvent`, what the recogniser reports."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

GestureName = Literal["clap", "hand_raised", "wave", "zoom", "rotate"]
GESTURES: tuple[GestureName, ...] = ("clap", "hand_raised", "wave", "zoom", "rotate")


@dataclass(frozen=True)
class GestureEvent:
    """One recognised gesture.

    Attributes
    ----------
    name : {"clap", "hand_raised", "wave", "zoom", "rotate"}
    timestamp : float
        Timestamp (seconds) of the frame that completed the gesture.
    frame : int
        Index of that frame since the recogniser was created or reset (every call counts).
    value : float or None
        zoom: hand-distance ratio d/d0; rotate: signed degrees turned; wave: +1 or -1 (page
        direction); None for clap and hand_raised.
    detail : mapping of str to float
        Extra numbers (``distance_m`` for clap and zoom, ``strokes`` for wave...). Not part of
        equality or the hash.
    """

    name: GestureName
    timestamp: float
    frame: int
    value: float | None = None
    detail: Mapping[str, float] = field(default_factory=dict, compare=False, hash=False)

    def to_message(self) -> dict[str, Any]:
        """The websocket message: ``{"type": "gesture", "name", "timestamp", "frame", "value",
        "detail"}`` (plain JSON types)."""
        return {
            "type": "gesture",
            "name": self.name,
            "timestamp": self.timestamp,
            "frame": self.frame,
            "value": self.value,
            "detail": dict(self.detail),
        }
