"""The recogniser's parameters, :class:`GestureThresholds`, with their defaults."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

_SIGNED = frozenset({"clap_min_height", "clap_max_height"})
"""Thresholds that are heights relative to a joint and may be zero or negative."""


@dataclass(frozen=True)
class GestureThresholds:
    """The recogniser's parameters; distances in units of the body scale S (shoulder width).

    ``scale_tau_s`` and ``max_gap_s`` are described in :class:`~motion.gestures.GestureRecogniser`,
    the others (named by gesture) in the detector classes of :mod:`motion.gestures.detectors`.
    All times are in seconds.
    """

    scale_tau_s: float = 1.0
    max_gap_s: float = 0.5
    clap_apart: float = 1.0
    clap_close: float = 0.45
    clap_max_approach_s: float = 0.6
    clap_min_height: float = -0.25
    clap_max_height: float = 0.0
    clap_refractory_s: float = 1.0
    raise_margin: float = 0.15
    raise_hold_s: float = 0.8
    wave_amplitude: float = 0.3
    wave_max_rise: float = 0.6
    wave_strokes: int = 3
    wave_max_stroke_s: float = 0.7
    wave_min_height: float = 0.8
    wave_other_hand: float = 0.5
    zoom_forward: float = 0.6
    zoom_max_height: float = 1.0
    zoom_still_speed: float = 1.0
    zoom_engage_s: float = 0.5
    zoom_step: float = 0.1
    zoom_leave_s: float = 0.2
    zoom_drift: float = 0.4
    rotate_centre_tau_s: float = 0.6
    rotate_min_radius: float = 0.25
    rotate_step_deg: float = 360.0
    rotate_stall_s: float = 0.5
    rotate_min_speed_deg_s: float = 60.0
    rotate_max_step_deg: float = 90.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"threshold {f.name} must be a finite number, got {value!r}")
            if value <= 0 and f.name not in _SIGNED:
                raise ValueError(f"threshold {f.name} must be positive, got {value!r}")
        if self.clap_close >= self.clap_apart:
            raise ValueError("clap_close must be smaller than clap_apart")
