"""Gesture recognition on a live Kinect skeleton stream (SPEC §1.8, thesis §3.5).

:class:`GestureRecogniser` consumes one frame at a time (20 Kinect v1 joints, or 25 Kinect v2
joints, in metres in Kinect camera space) and returns the :class:`GestureEvent` objects that the
frame completes. It keeps a few numbers of state per gesture, works in pure Python floats on the
handful of joints it needs, and costs about 10 µs per frame (2-core machine, CPython 3.11).

Body frame and scale
--------------------
Every threshold is relative to the body, not to the camera:

- **S**, the body scale, is the shoulder width (ShoulderLeft–ShoulderRight distance), smoothed
  with an exponential moving average (time constant ``scale_tau_s`` = 1 s). Distances below are
  given in units of S (S ≈ 0.3–0.45 m for adults); nothing is recognised before S is known.
- **right** is the horizontal unit vector from ShoulderLeft to ShoulderRight, **up** is camera
  +Y and **forward** is up × right (towards the sensor for a user who faces it). Because these
  come from the skeleton's own labels, the rules hold whether or not the stream is mirrored.
- Time is taken from the frame timestamps (seconds), never from frame counts, so the rules are
  the same at 15 and 30 frames/s; ``fps`` is only the fallback step when a timestamp is missing.

Invalid input never raises: a joint is ignored when its tracking state is 0, when a coordinate
is NaN or infinite, or when it is exactly (0, 0, 0) (what the SDK reports for a lost joint). A
frame without usable joints produces no event but still counts as a frame. When the joints a
gesture needs are missing for more than ``max_gap_s`` (0.5 s), that gesture's state is reset.

The rules (defaults of :class:`GestureThresholds`)
--------------------------------------------------
``clap`` — the hands meet after being apart. The hands are *apart* when their distance
    d ≥ ``clap_apart`` (1.0 S) and *meet* when d ≤ ``clap_close`` (0.45 S); a meeting counts
    when the hands were apart at most ``clap_max_approach_s`` (0.6 s) earlier and their
    midpoint is between ``clap_min_height`` (-0.25 S, i.e. a little below) above the hip centre
    and ``clap_max_height`` (0) above the head joint: hands meeting over the head (a two-hand
    wave) or at the floor are not claps. The hands must part to beyond (close + apart) / 2
    before another meeting counts. Debounce: after a clap, meetings are swallowed for a
    refractory period ``clap_refractory_s`` (1.0 s) that restarts at every swallowed meeting,
    so a burst of claps of any length is one event; the next event needs 1 s without a
    meeting. Why 1 s: people clap at 2–5 Hz (0.2–0.5 s between claps), so a double or triple
    clap fits in the window with margin, while a query captured between two claps lasts more
    than a second (and 1 s is short enough that "clap, act, clap" is not slowed down). The
    event comes on the frame of the meeting (no added latency). Value: None;
    ``detail["distance_m"]``: the hand distance at the meeting; ``detail["apart_timestamp"]``:
    the last frame time the hands were still apart (where the clap's closing began; a capture
    stopped by the clap can be cut there).
``hand_raised`` — the right hand above the head joint by ``raise_margin`` (0.15 S) for
    ``raise_hold_s`` (0.8 s) gives one event; it re-arms once the hand is below the head
    joint. Value: None; ``detail["height_m"]``: how far above the head.
``wave`` — the right hand swings left and right. Its lateral offset from the right shoulder
    (along *right*, in S) is followed by a zig-zag detector whose strokes are monotone moves of
    at least ``wave_amplitude`` (0.3 S). ``wave_strokes`` (3) strokes in a row make one event
    per run, when each turning point comes within ``wave_max_stroke_s`` (0.7 s) of the
    previous and, for every completed stroke: its vertical range is at most ``wave_max_rise``
    (0.6) times its lateral size (a wave, not a circle or a throw; no run starts while the hand
    is still rising or falling), the left hand moved less than ``wave_other_hand`` (0.5) times
    as far (not a clap, boxing or a two-hand wave), and the hands stayed more than
    ``clap_apart`` apart. The hand must stay no lower than ``wave_min_height`` (0.8 S) below
    the right shoulder; the run ends when it drops or stops. Value: the direction of the run's
    first stroke, +1 towards the user's right (next page), -1 towards the user's left
    (previous page); ``detail["strokes"]``.
``zoom`` — both hands held forward (each at least ``zoom_forward`` (0.6 S) in front of the
    shoulder centre, between the spine joint and ``zoom_max_height`` (1.0 S) above the head)
    and still (each slower than ``zoom_still_speed``, 1.0 S/s) for ``zoom_engage_s`` (0.5 s)
    engage the zoom at the current hand distance d0. While engaged, an event is sent each time
    d/d0 has moved by ``zoom_step`` (0.1) since the last one. Leaving the zone for more than
    ``zoom_leave_s`` (0.2 s), moving both hands together by more than ``zoom_drift`` (0.4 S)
    (lowering them) or bringing them within ``clap_close`` disengages. Value: the ratio d/d0
    (> 1: hands spread, zoom in); ``detail["distance_m"]``: the hand distance.
``rotate`` — the right hand circles in the frontal plane (the *right*–*up* plane). The hand's
    position relative to the right shoulder is taken about a moving centre (an exponential
    average of the hand's own path, time constant ``rotate_centre_tau_s``, 0.6 s); angle steps
    are summed while the hand is at least ``rotate_min_radius`` (0.25 S) from that centre
    (steps over ``rotate_max_step_deg``, 90°, are dropped as ambiguous). Each time the sum
    reaches ``rotate_step_deg`` (360°, one full turn: arcs such as a throw or a golf swing
    turn less) an event is sent; the sum is cleared when the direction reverses or the hand
    stalls (no step faster than ``rotate_min_speed_deg_s``, 60°/s, for ``rotate_stall_s``,
    0.5 s). Value: the signed angle turned since the previous event, in degrees, positive
    counter-clockwise as the user sees it (right → up → left).

Measured on the 567 MSR Action3D recordings (15 fps, ``tests/motion/test_gestures.py``, data
tier): a clap in 29 of the 30 "hand clap" recordings and in 14 of the 537 others (8 of them golf
swings, whose hands meet on the club); a wave in 36 of the 54 "high/horizontal arm wave"
recordings (many are a single back-and-forth, fewer than 3 strokes) and in 6 of the 513 others.

:func:`synthesise_clap` builds a clap (hands to the front of the chest and back) from any pose,
to bracket a recording for a capture-by-clap query; :func:`kinect_frames` brings a read
recording (Kinect JSON lines, MSR Action3D) to camera-space metres in Kinect joint order.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any, Literal, SupportsFloat, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from motion.clip import FloatArray, PointMotion
from motion.skeleton import INDEX, N_JOINTS

GestureName = Literal["clap", "hand_raised", "wave", "zoom", "rotate"]
GESTURES: tuple[GestureName, ...] = ("clap", "hand_raised", "wave", "zoom", "rotate")

_HC, _SPINE, _SC, _HEAD = INDEX["HipCenter"], INDEX["Spine"], INDEX["ShoulderCenter"], INDEX["Head"]
_SL, _HL = INDEX["ShoulderLeft"], INDEX["HandLeft"]
_SR, _HR = INDEX["ShoulderRight"], INDEX["HandRight"]
_USED: tuple[int, ...] = (_HC, _SPINE, _SC, _HEAD, _SL, _HL, _SR, _HR)
_V2_SPINE_SHOULDER = 20
"""Kinect v2's SpineShoulder, the counterpart of v1's ShoulderCenter (v2's joint 2 is the neck);
every other joint used here has the same index in both SDKs."""

Point = tuple[float, float, float]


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


_SIGNED = frozenset({"clap_min_height", "clap_max_height"})
"""Thresholds that are heights relative to a joint and may be zero or negative."""


@dataclass(frozen=True)
class GestureThresholds:
    """The recogniser's parameters; distances in units of the body scale S (shoulder width).

    See the module docstring for what each one does. All times are in seconds.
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


def _dist(a: Point, b: Point) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


class GestureRecogniser:
    """Recognise the thesis's gestures in a stream of Kinect skeleton frames.

    Parameters
    ----------
    fps : float
        Nominal frame rate, used only to advance time when a frame has no usable timestamp.
    **thresholds : float
        Overrides of :class:`GestureThresholds` fields (unknown names raise ``TypeError``).

    Examples
    --------
    >>> rec = GestureRecogniser(fps=30.0, clap_refractory_s=1.5)
    >>> rec.update(np.zeros((20, 3)), None, 0.0)  # a lost frame: no event, no exception
    []
    """

    def __init__(self, fps: float = 30.0, **thresholds: float) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        self.fps = float(fps)
        self.thresholds = replace(GestureThresholds(), **cast(dict[str, Any], thresholds))
        self.reset()

    def reset(self) -> None:
        """Forget everything (body scale, gesture states, frame count)."""
        self._frame = 0
        self._t: float | None = None
        self._scale: float | None = None
        self._right: tuple[float, float] | None = None  # horizontal (x, z) unit vector
        self._prev_hands: tuple[Point | None, Point | None, float] = (None, None, 0.0)
        # clap
        self._clap_apart_t = -math.inf
        self._clap_contact = False
        self._clap_quiet_until = -math.inf
        self._clap_seen_t = -math.inf
        # hand raised
        self._raise_since: float | None = None
        self._raise_fired = False
        self._raise_seen_t = -math.inf
        # wave
        self._wave_reset(None)
        self._wave_seen_t = -math.inf
        # zoom
        self._zoom_still_since: float | None = None
        self._zoom_out_since: float | None = None
        self._zoom_d0: float | None = None
        self._zoom_mid: Point | None = None
        self._zoom_last = 1.0
        self._zoom_seen_t = -math.inf
        # rotate
        self._rot_centre: tuple[float, float] | None = None
        self._rot_prev: tuple[float, float] | None = None
        self._rot_sum = 0.0
        self._rot_moving_t = -math.inf
        self._rot_seen_t = -math.inf

    @property
    def frame_count(self) -> int:
        """Frames consumed since the last reset."""
        return self._frame

    @property
    def body_scale(self) -> float | None:
        """The current body scale S (smoothed shoulder width, metres), None before it is known."""
        return self._scale

    # --- input ----------------------------------------------------------------------------

    def _clock(self, timestamp: SupportsFloat | None) -> tuple[float, float]:
        step = 1.0 / self.fps
        try:
            t = float(timestamp) if timestamp is not None else math.nan
        except (TypeError, ValueError):
            t = math.nan
        if not math.isfinite(t):
            t = 0.0 if self._t is None else self._t + step
        if self._t is None:
            return t, step
        t = max(t, self._t)  # time never runs backwards
        return t, t - self._t

    def _joints(self, positions: ArrayLike, tracking: ArrayLike | None) -> list[Point | None]:
        arr = positions if isinstance(positions, np.ndarray) else np.asarray(positions, float)
        if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] not in (N_JOINTS, 25):
            raise ValueError(f"positions must have shape (20, 3) or (25, 3), got {arr.shape}")
        n = arr.shape[0]
        states: list[Any]
        if tracking is None:
            states = [2] * n
        else:
            states = tracking if isinstance(tracking, list) else np.ravel(tracking).tolist()
            if len(states) != n:
                raise ValueError(f"tracking must have {n} states, got {len(states)}")
        rows = arr.tolist()
        out: list[Point | None] = [None] * N_JOINTS
        for j in _USED:
            src = _V2_SPINE_SHOULDER if (n == 25 and j == _SC) else j
            x, y, z = rows[src]
            state = states[src]
            try:
                ok = state > 0 and math.isfinite(x + y + z) and (x != 0.0 or y != 0.0 or z != 0.0)
            except TypeError:
                ok = False
            if ok:
                out[j] = (float(x), float(y), float(z))
        return out

    # --- main entry -----------------------------------------------------------------------

    def update(
        self,
        positions: ArrayLike,
        tracking: ArrayLike | None = None,
        timestamp: SupportsFloat | None = None,
    ) -> list[GestureEvent]:
        """Consume one frame; return the gestures it completes (usually none).

        Parameters
        ----------
        positions : array-like of shape (20, 3) or (25, 3)
            Joint positions in metres, Kinect camera space, Kinect v1 (or v2) joint order.
        tracking : array-like of shape (20,) or (25,), optional
            Tracking states 0 (not tracked), 1 (inferred), 2 (tracked); None means all 2.
        timestamp : float, optional
            Seconds (any real number, numpy scalars included); a missing or non-finite one
            advances time by 1 / fps, and time never runs backwards (an earlier timestamp
            counts as no time passing).

        Returns
        -------
        list of GestureEvent

        Raises
        ------
        ValueError
            Only for a wrongly shaped ``positions`` or ``tracking`` (a programming error);
            NaN, untracked or all-zero joints are ignored.
        """
        frame = self._frame
        self._frame += 1
        t, dt = self._clock(timestamp)
        self._t = t
        p = self._joints(positions, tracking)
        if not self._update_body(p, dt):
            return []
        assert self._scale is not None
        events: list[GestureEvent] = []
        S = self._scale
        self._clap(p, t, frame, S, events)
        self._hand_raised(p, t, frame, S, events)
        self._wave(p, t, frame, S, events)
        self._zoom(p, t, dt, frame, S, events)
        self._rotate(p, t, dt, frame, S, events)
        self._prev_hands = (p[_HL], p[_HR], t)
        return events

    def _update_body(self, p: list[Point | None], dt: float) -> bool:
        sl, sr = p[_SL], p[_SR]
        if sl is not None and sr is not None:
            width = _dist(sl, sr)
            rx, rz = sr[0] - sl[0], sr[2] - sl[2]
            horizontal = math.hypot(rx, rz)
            if 0.1 < width < 1.0 and horizontal > 0.05:
                if self._scale is None:
                    self._scale = width
                else:
                    alpha = 1.0 - math.exp(-dt / self.thresholds.scale_tau_s)
                    self._scale += alpha * (width - self._scale)
                self._right = (rx / horizontal, rz / horizontal)
        return self._scale is not None and self._right is not None

    # --- clap -----------------------------------------------------------------------------

    def _clap(
        self, p: list[Point | None], t: float, frame: int, S: float, events: list[GestureEvent]
    ) -> None:
        th = self.thresholds
        hl, hr = p[_HL], p[_HR]
        if hl is None or hr is None:
            if t - self._clap_seen_t > th.max_gap_s:
                self._clap_apart_t = -math.inf
                self._clap_contact = False
            return
        self._clap_seen_t = t
        d_m = _dist(hl, hr)
        d = d_m / S
        if d >= th.clap_apart:
            self._clap_apart_t = t
        if d > 0.5 * (th.clap_close + th.clap_apart):
            self._clap_contact = False
            return
        if d > th.clap_close or self._clap_contact:
            return
        self._clap_contact = True
        if t - self._clap_apart_t > th.clap_max_approach_s:
            return
        mid_y = 0.5 * (hl[1] + hr[1])
        hc, head = p[_HC], p[_HEAD]
        if hc is not None and mid_y < hc[1] + th.clap_min_height * S:
            return
        if head is not None and mid_y > head[1] + th.clap_max_height * S:
            return
        quiet = t < self._clap_quiet_until
        self._clap_quiet_until = t + th.clap_refractory_s
        if not quiet:
            detail = {"distance_m": d_m, "apart_timestamp": self._clap_apart_t}
            events.append(GestureEvent("clap", t, frame, None, detail))

    # --- hand raised ----------------------------------------------------------------------

    def _hand_raised(
        self, p: list[Point | None], t: float, frame: int, S: float, events: list[GestureEvent]
    ) -> None:
        th = self.thresholds
        hr, head = p[_HR], p[_HEAD]
        if hr is None or head is None:
            if t - self._raise_seen_t > th.max_gap_s:
                self._raise_since, self._raise_fired = None, False
            return
        self._raise_seen_t = t
        above = hr[1] - head[1]
        if above < 0.0:
            self._raise_since, self._raise_fired = None, False
        elif above >= th.raise_margin * S:
            if self._raise_since is None:
                self._raise_since = t
            if not self._raise_fired and t - self._raise_since >= th.raise_hold_s:
                self._raise_fired = True
                events.append(GestureEvent("hand_raised", t, frame, None, {"height_m": above}))

    # --- wave -----------------------------------------------------------------------------

    def _wave_reset(self, x: float | None, y: float = 0.0, t: float = 0.0) -> None:
        self._wave_dir = 0
        self._wave_lo = self._wave_hi = x
        self._wave_lo_t = self._wave_hi_t = t
        self._wave_ext = self._wave_pivot = x if x is not None else 0.0
        self._wave_ext_t = t
        self._wave_ylo = self._wave_yhi = y
        self._wave_left: Point | None = None
        self._wave_left_move = 0.0
        self._wave_strokes = 0
        self._wave_first = 0
        self._wave_fired = False

    def _wave(
        self, p: list[Point | None], t: float, frame: int, S: float, events: list[GestureEvent]
    ) -> None:
        th = self.thresholds
        hr, sr = p[_HR], p[_SR]
        if hr is None or sr is None or self._right is None:
            if t - self._wave_seen_t > th.max_gap_s:
                self._wave_reset(None)
            return
        self._wave_seen_t = t
        hl = p[_HL]
        y = (hr[1] - sr[1]) / S
        x = ((hr[0] - sr[0]) * self._right[0] + (hr[2] - sr[2]) * self._right[1]) / S
        near = hl is not None and _dist(hl, hr) < th.clap_apart * S  # a clap, not a wave
        if y < -th.wave_min_height or near or self._wave_lo is None or self._wave_hi is None:
            self._wave_reset(x if y >= -th.wave_min_height and not near else None, y, t)
            self._wave_left = hl
            return
        self._wave_ylo = min(self._wave_ylo, y)
        self._wave_yhi = max(self._wave_yhi, y)
        if hl is not None:
            if self._wave_left is None:
                self._wave_left = hl
            self._wave_left_move = max(self._wave_left_move, _dist(hl, self._wave_left))
        amp = th.wave_amplitude
        if self._wave_dir == 0:
            if x > self._wave_hi:
                self._wave_hi, self._wave_hi_t = x, t
            if x < self._wave_lo:
                self._wave_lo, self._wave_lo_t = x, t
            spread = self._wave_hi - self._wave_lo
            if self._wave_yhi - self._wave_ylo > th.wave_max_rise * max(spread, amp):
                self._wave_reset(x, y, t)  # the hand is rising or falling: no run starts yet
                self._wave_left = hl
                return
            if spread < amp:
                if t - max(self._wave_hi_t, self._wave_lo_t) > th.wave_max_stroke_s:
                    self._wave_reset(x, y, t)
                return
            self._wave_dir = 1 if self._wave_hi_t >= self._wave_lo_t else -1
            self._wave_ext = self._wave_hi if self._wave_dir > 0 else self._wave_lo
            self._wave_pivot = self._wave_lo if self._wave_dir > 0 else self._wave_hi
            self._wave_ext_t = t
            self._wave_strokes, self._wave_first = 1, self._wave_dir
        elif (x - self._wave_ext) * self._wave_dir > 0:
            self._wave_ext, self._wave_ext_t = x, t
        elif (self._wave_ext - x) * self._wave_dir >= amp:
            # The stroke pivot → ext is complete; a new one (already ≥ amp) has begun.
            self._wave_stroke(abs(self._wave_ext - self._wave_pivot), y, hl, S)
            self._wave_pivot = self._wave_ext
            self._wave_ext, self._wave_ext_t = x, t
        elif t - self._wave_ext_t > th.wave_max_stroke_s:
            self._wave_reset(x, y, t)
            self._wave_left = hl
            return
        if not self._wave_fired and self._wave_strokes >= th.wave_strokes:
            self._wave_fired = True
            events.append(
                GestureEvent(
                    "wave", t, frame, float(self._wave_first), {"strokes": self._wave_strokes}
                )
            )

    def _wave_stroke(self, size: float, y: float, hl: Point | None, S: float) -> None:
        """Judge the stroke of lateral ``size`` (in S) just completed, and count the new one.

        A completed stroke that is too vertical, or during which the left hand moved as much,
        breaks the run: the new stroke starts a run of its own.
        """
        th = self.thresholds
        too_vertical = self._wave_yhi - self._wave_ylo > th.wave_max_rise * size
        both_hands = self._wave_left_move > th.wave_other_hand * size * S
        self._wave_left, self._wave_left_move = hl, 0.0
        self._wave_dir = -self._wave_dir
        if too_vertical or both_hands:  # a circle, a throw / a clap, boxing, a two-hand wave
            self._wave_strokes, self._wave_first, self._wave_fired = 1, self._wave_dir, False
        else:
            self._wave_strokes += 1
        self._wave_ylo = self._wave_yhi = y

    # --- zoom -----------------------------------------------------------------------------

    def _zoom(
        self,
        p: list[Point | None],
        t: float,
        dt: float,
        frame: int,
        S: float,
        events: list[GestureEvent],
    ) -> None:
        th = self.thresholds
        hl, hr, sc, spine, head = p[_HL], p[_HR], p[_SC], p[_SPINE], p[_HEAD]
        if hl is None or hr is None or sc is None or spine is None or self._right is None:
            if t - self._zoom_seen_t > th.max_gap_s:
                self._zoom_still_since, self._zoom_d0, self._zoom_out_since = None, None, None
            return
        self._zoom_seen_t = t
        # forward = up × right = (right_z, 0, -right_x) in (x, y, z)
        fx, fz = self._right[1], -self._right[0]
        top = (head[1] if head is not None else sc[1] + 0.6 * S) + th.zoom_max_height * S
        in_zone = True
        for h in (hl, hr):
            ahead = ((h[0] - sc[0]) * fx + (h[2] - sc[2]) * fz) / S
            if ahead < th.zoom_forward or not spine[1] <= h[1] <= top:
                in_zone = False
        d_m = _dist(hl, hr)
        d = d_m / S
        if self._zoom_d0 is not None:  # engaged
            if d <= th.clap_close:
                self._zoom_d0, self._zoom_still_since = None, None
                return
            if not in_zone:
                if self._zoom_out_since is None:
                    self._zoom_out_since = t
                if t - self._zoom_out_since > th.zoom_leave_s:
                    self._zoom_d0, self._zoom_still_since = None, None
                return
            self._zoom_out_since = None
            mid = (0.5 * (hl[0] + hr[0]), 0.5 * (hl[1] + hr[1]), 0.5 * (hl[2] + hr[2]))
            if self._zoom_mid is not None and _dist(mid, self._zoom_mid) > th.zoom_drift * S:
                self._zoom_d0, self._zoom_still_since = None, None  # hands moved away together
                return
            ratio = d_m / self._zoom_d0
            if abs(ratio - self._zoom_last) >= th.zoom_step:
                self._zoom_last = ratio
                events.append(GestureEvent("zoom", t, frame, ratio, {"distance_m": d_m}))
            return
        pl, pr, pt = self._prev_hands
        still = False
        if in_zone and d > th.clap_close and pl is not None and pr is not None and t > pt:
            limit = th.zoom_still_speed * S * (t - pt)
            still = _dist(hl, pl) <= limit and _dist(hr, pr) <= limit
        if not still:
            self._zoom_still_since = None
            return
        if self._zoom_still_since is None:
            self._zoom_still_since = pt
        if t - self._zoom_still_since >= th.zoom_engage_s:
            self._zoom_d0, self._zoom_last, self._zoom_out_since = d_m, 1.0, None
            self._zoom_mid = (0.5 * (hl[0] + hr[0]), 0.5 * (hl[1] + hr[1]), 0.5 * (hl[2] + hr[2]))

    # --- rotate ---------------------------------------------------------------------------

    def _rotate(
        self,
        p: list[Point | None],
        t: float,
        dt: float,
        frame: int,
        S: float,
        events: list[GestureEvent],
    ) -> None:
        th = self.thresholds
        hr, sr = p[_HR], p[_SR]
        if hr is None or sr is None or self._right is None:
            if t - self._rot_seen_t > th.max_gap_s:
                self._rot_centre, self._rot_prev, self._rot_sum = None, None, 0.0
            return
        self._rot_seen_t = t
        u = ((hr[0] - sr[0]) * self._right[0] + (hr[2] - sr[2]) * self._right[1]) / S
        v = (hr[1] - sr[1]) / S
        if self._rot_centre is None:
            self._rot_centre, self._rot_prev, self._rot_moving_t = (u, v), None, t
            return
        alpha = 1.0 - math.exp(-dt / th.rotate_centre_tau_s)
        cu, cv = self._rot_centre
        cu, cv = cu + alpha * (u - cu), cv + alpha * (v - cv)
        self._rot_centre = (cu, cv)
        # Angle measured from +right towards +up: counter-clockwise for the user.
        qu, qv = u - cu, v - cv
        q = (qu, qv) if math.hypot(qu, qv) >= th.rotate_min_radius else None
        prev, self._rot_prev = self._rot_prev, q
        if q is not None and prev is not None:
            step = math.degrees(
                math.atan2(prev[0] * q[1] - prev[1] * q[0], prev[0] * q[0] + prev[1] * q[1])
            )
            if abs(step) <= th.rotate_max_step_deg:
                if step * self._rot_sum < 0:
                    self._rot_sum = 0.0  # reversed: start over
                if dt > 0 and abs(step) / dt >= th.rotate_min_speed_deg_s:
                    self._rot_moving_t = t
                self._rot_sum += step
        if t - self._rot_moving_t > th.rotate_stall_s:
            self._rot_sum = 0.0
        if abs(self._rot_sum) >= th.rotate_step_deg:
            angle, self._rot_sum = self._rot_sum, 0.0
            events.append(GestureEvent("rotate", t, frame, angle))


# --- helpers for recordings -------------------------------------------------------------------


def kinect_frames(motion: PointMotion) -> tuple[FloatArray, NDArray[np.int8], FloatArray]:
    """A read recording as Kinect camera-space frames, ready for :class:`GestureRecogniser`.

    Kinect JSON lines (``kinect_v1``/``kinect_v2``) are already in camera-space metres and are
    returned as they are (20 or 25 joints). MSR Action3D's Real3D skeletons are also camera-space
    metres (y up, z the distance from the sensor, the subject's right on +x, as Kinect's own
    skeletons; checked on the data: the head is highest, the feet are lowest at z ≈ 2.5–3 m and
    the right hand moves in the one-arm actions), but in MSR's own joint order: they are
    reordered to the Kinect v1 order with the ``msr_action3d`` mapping table.

    Parameters
    ----------
    motion : PointMotion
        From :func:`motion.formats.kinect_jsonl.read_kinect_jsonl` or
        :func:`motion.formats.msr_action3d.read_msr_action3d`.

    Returns
    -------
    positions : ndarray of shape (n_frames, 20 or 25, 3)
        Metres, camera space.
    tracking : ndarray of shape (n_frames, 20 or 25) of int8
    timestamps : ndarray of shape (n_frames,)
        Seconds from the first frame (``meta["timestamps"]`` when the file has them, else
        frame index / fps).

    Raises
    ------
    ValueError
        For another skeleton or unit.
    """
    from motion.mapping import map_to_common

    if motion.skeleton in ("kinect_v1", "kinect_v2"):
        positions = np.asarray(motion.positions, dtype=np.float64)
        tracking = (
            np.full(positions.shape[:2], 2, dtype=np.int8)
            if motion.tracking is None
            else np.asarray(motion.tracking, dtype=np.int8)
        )
    elif motion.skeleton == "msr_action3d":
        common = map_to_common(motion, table="msr_action3d")
        positions, tracking = common.positions, np.asarray(common.tracking, dtype=np.int8)
    else:
        raise ValueError(f"not a Kinect or MSR Action3D recording (skeleton {motion.skeleton!r})")
    if motion.units not in (None, "m"):
        raise ValueError(f"expected metres, the recording is in {motion.units!r}")
    stamps = motion.meta.get("timestamps")
    if isinstance(stamps, np.ndarray) and stamps.shape == (positions.shape[0],):
        timestamps = np.asarray(stamps, dtype=np.float64) - (
            float(stamps[0]) if stamps.size else 0.0
        )
    else:
        timestamps = np.arange(positions.shape[0], dtype=np.float64) / motion.fps
    return positions, tracking, timestamps


def _smoothstep(s: FloatArray) -> FloatArray:
    s = np.clip(s, 0.0, 1.0)
    return np.asarray(s * s * (3.0 - 2.0 * s), dtype=np.float64)


def synthesise_clap(
    base_positions: ArrayLike,
    fps: float,
    *,
    lead_s: float = 0.0,
    tail_s: float = 0.0,
    open_s: float = 0.3,
    close_s: float = 0.15,
    return_s: float = 0.3,
) -> FloatArray:
    """Frames of one clap performed from a pose: the pose held, then hands open in front of the
    chest, meet, open and go back.

    Only the arms move (hands, wrists, elbows); the body stays as in ``base_positions``. The
    clap is sized by the pose's own shoulder width, so :class:`GestureRecogniser` sees one
    clap whatever the pose or the frame rate.

    Parameters
    ----------
    base_positions : array-like of shape (20, 3) or (25, 3)
        A pose in Kinect camera-space metres (Kinect v1 or v2 order); its shoulders must be
        finite and apart.
    fps : float
    lead_s, tail_s : float
        Seconds the base pose is held before and after the clap (make them longer than the
        recogniser's refractory period, 1 s, to keep the clap apart from claps of the
        recording it brackets).
    open_s, close_s, return_s : float
        Seconds to open the hands, to bring them together (and apart again), and to return.

    Returns
    -------
    ndarray of shape (n_frames, 20 or 25, 3)
    """
    base = np.array(base_positions, dtype=np.float64)
    if base.ndim != 2 or base.shape[1] != 3 or base.shape[0] not in (N_JOINTS, 25):
        raise ValueError(f"base_positions must have shape (20, 3) or (25, 3), got {base.shape}")
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    sc_index = _V2_SPINE_SHOULDER if base.shape[0] == 25 else _SC
    sl, sr, sc = base[_SL], base[_SR], base[sc_index]
    across = sr - sl
    across[1] = 0.0
    width = float(np.linalg.norm(across))
    if not (np.all(np.isfinite(base[[_SL, _SR, sc_index]])) and width > 0.05):
        raise ValueError("base_positions needs finite shoulders that are apart")
    right = across / width
    up = np.array([0.0, 1.0, 0.0])
    forward = np.cross(up, right)
    centre = sc + forward * (1.0 * width) - up * (0.5 * width)
    arms = (
        (INDEX["ElbowLeft"], INDEX["WristLeft"], _HL, -1.0, sl),
        (INDEX["ElbowRight"], INDEX["WristRight"], _HR, 1.0, sr),
    )

    def pose(gap: float) -> FloatArray:
        """The arms with the hands ``gap`` × shoulder width apart around ``centre``."""
        out = base.copy()
        for elbow, wrist, hand, side, shoulder in arms:
            h = centre + side * right * (0.5 * gap * width)
            out[hand] = h
            out[elbow] = 0.5 * (shoulder + h) - up * (0.35 * width)
            out[wrist] = h + 0.25 * (out[elbow] - h)
        return out

    def frames(seconds: float) -> int:
        return max(1, round(seconds * fps))

    base_pose = base
    open_pose, shut_pose = pose(1.4), pose(0.15)
    segments: list[FloatArray] = []
    if lead_s > 0:
        segments.append(np.repeat(base_pose[None], frames(lead_s), axis=0))
    for a, b, seconds in (
        (base_pose, open_pose, open_s),
        (open_pose, shut_pose, close_s),
        (shut_pose, open_pose, close_s),
        (open_pose, base_pose, return_s),
    ):
        n = frames(seconds)
        w = _smoothstep(np.arange(1, n + 1) / n)[:, None, None]
        segments.append(a[None] + w * (b - a)[None])
    if tail_s > 0:
        segments.append(np.repeat(base_pose[None], frames(tail_s), axis=0))
    return np.concatenate(segments, axis=0)
