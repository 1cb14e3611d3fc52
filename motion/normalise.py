"""Normalisation onto the common space (SPEC §0; thesis eq. 3.2–3.3 and §5.1).

Steps, in order: fill missing joints; convert to Y-up centimetres (units and up axis detected
unless given); mirror a left-handed source if asked; level a tilted Kinect camera
(:mod:`motion.levelling`, a small rotation after the up axis; see ``level``); retarget to the
canonical bone lengths walking from the root; remove the root translation and the rotation
about the vertical axis, either

- per **frame**: every pose root-centred and facing +Z (what posture correction needs), or
- per **clip**: the first frame's root position and facing removed from every frame; joints are
  given relative to the root, and the root's trajectory and velocity are kept, so turning and
  travel survive (what retrieval needs).

The applied transform is kept, so a result can be mapped back to the source's space.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numba
import numpy as np
from numpy.typing import NDArray

from motion import skeleton
from motion.clip import FloatArray
from motion.errors import NormalisationError
from motion.levelling import Levelling, estimate_levelling
from motion.limits import MAX_FPS, MIN_FPS
from motion.mapping import CommonMotion
from motion.units import CM_PER_UNIT, UpAxis, detect_units, detect_up_axis, unit_name

Mode = Literal["frame", "clip"]
MODES: tuple[Mode, ...] = ("frame", "clip")
_DEGENERATE = 1e-6
# Far beyond any capture volume in any unit (10⁹ mm is 1,000 km), and far below where squaring
# a coordinate overflows: larger values are a broken file, refused before they turn into ∞.
MAX_ABS_COORDINATE = 1e9
KINECT_TABLES = frozenset({"kinect_v1", "kinect_v2", "msr_action3d"})
"""Mapping tables of depth-sensor skeletons: the sources whose camera may be tilted."""
LEVEL_KINECT_BY_DEFAULT = False
"""Whether ``normalise(level=None)`` levels Kinect input (measured in ``docs/retrieval.md``)."""


@dataclass(frozen=True)
class NormalisationTransform:
    """What normalisation applied: ``world = R_up⁻¹ M L⁻¹ (Ry(yaw_t) p + origin_t) / scale``.

    Attributes
    ----------
    units : str
        The source's unit (``cm``, ``m``, ``mm``, ``in``, ``cmu``).
    scale : float
        Centimetres per source unit.
    up : UpAxis
    mirrored : bool
        Whether X was negated to make a left-handed source right-handed.
    yaw : ndarray of shape (n_frames,)
        Facing angle removed per frame (radians about +Y; constant in clip mode).
    origin : ndarray of shape (n_frames, 3)
        Root position removed per frame, in the levelled Y-up centimetres.
    levelling : Levelling
        The tilt found and whether its rotation L was applied (L is the identity otherwise).
    """

    units: str
    scale: float
    up: UpAxis
    mirrored: bool
    yaw: FloatArray
    origin: FloatArray
    levelling: Levelling = field(default_factory=Levelling)

    def to_source(self, positions: FloatArray) -> FloatArray:
        """Map normalised positions of shape (n_frames, n_points, 3) back to source space."""
        world = _rotate_yaw(positions, self.yaw) + self.origin[:, None, :]
        if self.levelling.applied:
            world = world @ self.levelling.rotation
        if self.mirrored:
            world = world * np.array([-1.0, 1.0, 1.0])
        return np.asarray(world @ self.up.rotation / self.scale, dtype=np.float64)


@dataclass
class NormalisedMotion:
    """A motion in the common space: cm, Y up, facing +Z, canonical bone lengths.

    Attributes
    ----------
    positions : ndarray of shape (n_frames, 20, 3)
        Joint positions relative to the root (the root is at the origin in every frame).
    root_trajectory : ndarray of shape (n_frames, 3)
        Root position in the clip's frame (clip mode); zeros in frame mode.
    fps : float
    mode : {"frame", "clip"}
    tracking : ndarray of shape (n_frames, 20) of int8
    filled : ndarray of shape (n_frames, 20) of bool
        Joints that were missing in the source and were interpolated.
    valid : ndarray of shape (n_frames,) of bool
        Frames in which the source had every joint.
    transform : NormalisationTransform
    """

    positions: FloatArray
    root_trajectory: FloatArray
    fps: float
    mode: Mode
    tracking: NDArray[np.int8]
    filled: NDArray[np.bool_]
    valid: NDArray[np.bool_]
    transform: NormalisationTransform

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def world_positions(self) -> FloatArray:
        """Joint positions including the root trajectory, shape (n_frames, 20, 3)."""
        return self.positions + self.root_trajectory[:, None, :]

    def root_velocity(self) -> FloatArray:
        """Root velocity in cm/s, shape (n_frames, 3) (the first frame repeats the second)."""
        if self.n_frames < 2:
            return np.zeros((self.n_frames, 3))
        vel = np.diff(self.root_trajectory, axis=0) * self.fps
        return np.concatenate([vel[:1], vel], axis=0)

    def frame_vectors(self, *, root_velocity: bool | None = None) -> FloatArray:
        """Per-frame feature vectors: the 60 joint coordinates, plus 3 of root velocity.

        Parameters
        ----------
        root_velocity : bool, optional
            Append the root velocity; by default only in clip mode.

        Returns
        -------
        ndarray of shape (n_frames, 60) or (n_frames, 63)
        """
        flat = self.positions.reshape(self.n_frames, -1)
        if root_velocity is None:
            root_velocity = self.mode == "clip"
        if root_velocity:
            flat = np.concatenate([flat, self.root_velocity()], axis=1)
        return flat


def _rotate_yaw(positions: FloatArray, yaw: FloatArray) -> FloatArray:
    """Rotate (F, J, 3) points about +Y by ``yaw[t]`` radians in frame t."""
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x, y, z = positions[..., 0], positions[..., 1], positions[..., 2]
    return np.stack([c * x + s * z, y, -s * x + c * z], axis=-1)


def _check_magnitude(positions: FloatArray) -> None:
    with np.errstate(invalid="ignore"):
        beyond = np.abs(positions) > MAX_ABS_COORDINATE
    if beyond.any():
        frame, joint, _axis = (int(i) for i in np.argwhere(beyond)[0])
        raise NormalisationError(
            f"{skeleton.JOINTS[joint]} in frame {frame + 1} lies beyond "
            f"±{MAX_ABS_COORDINATE:.0e} units of the origin: not a capture"
        )


def _fill_missing(positions: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Interpolate missing joints over time; all-zero frames (tracking loss) count as missing."""
    pos = positions.copy()
    lost = np.all(np.abs(pos) < 1e-12, axis=(1, 2))
    pos[lost] = np.nan
    if lost.all():
        raise NormalisationError(
            f"no usable frame: all {len(lost)} frames are empty (tracking lost throughout)"
        )
    missing = ~np.all(np.isfinite(pos), axis=2)
    if missing.all(axis=0).any():
        names = [skeleton.JOINTS[j] for j in np.flatnonzero(missing.all(axis=0))]
        raise NormalisationError(f"joints missing in every frame: {', '.join(names)}")
    frames = np.arange(pos.shape[0])
    for j in np.flatnonzero(missing.any(axis=0)):
        ok = ~missing[:, j]
        for axis in range(3):
            pos[~ok, j, axis] = np.interp(frames[~ok], frames[ok], pos[ok, j, axis])
    return pos, missing


def retarget(positions: FloatArray) -> FloatArray:
    """Keep each bone's direction, give it the canonical length, walking from the root.

    A bone of zero length (a source that has no point between two joints, such as a hand
    without fingers) continues its parent bone's direction, or takes the rest direction.

    Parameters
    ----------
    positions : ndarray of shape (n_frames, 20, 3), Y-up cm

    Returns
    -------
    ndarray of shape (n_frames, 20, 3)
    """
    order = np.array(skeleton.hierarchy_order(), dtype=np.int64)
    parents = np.array(skeleton.PARENTS, dtype=np.int64)
    rest = np.asarray(skeleton.REST_DIRECTIONS, dtype=np.float64)
    lengths = np.asarray(skeleton.BONE_LENGTHS_CM, dtype=np.float64)
    return _retarget_kernel(np.ascontiguousarray(positions), order, parents, rest, lengths)


@numba.njit(cache=True, nogil=True)
def _retarget_kernel(
    positions: FloatArray,
    order: NDArray[np.int64],
    parents: NDArray[np.int64],
    rest: FloatArray,
    lengths: FloatArray,
) -> FloatArray:
    """:func:`retarget` joint by joint (numpy's per-bone calls cost more than the arithmetic)."""
    n_frames = positions.shape[0]
    out = np.empty_like(positions)
    directions = np.zeros_like(positions)
    degenerate = np.zeros(n_frames, dtype=np.bool_)
    for j in order:
        p = parents[j]
        if p < 0:
            out[:, j] = positions[:, j]
            continue
        any_fallback = False
        for f in range(n_frames):
            bx = positions[f, j, 0] - positions[f, p, 0]
            by = positions[f, j, 1] - positions[f, p, 1]
            bz = positions[f, j, 2] - positions[f, p, 2]
            length = np.sqrt(bx * bx + by * by + bz * bz)
            degenerate[f] = length <= _DEGENERATE
            if degenerate[f]:
                any_fallback = any_fallback or (
                    directions[f, p, 0] != 0.0
                    or directions[f, p, 1] != 0.0
                    or directions[f, p, 2] != 0.0
                )
            else:
                directions[f, j, 0] = bx / length
                directions[f, j, 1] = by / length
                directions[f, j, 2] = bz / length
        # A degenerate bone continues its parent bone (when that one is a bone and points
        # somewhere in the degenerate frames), else takes the rest direction.
        use_parent = parents[p] >= 0 and any_fallback
        for f in range(n_frames):
            for a in range(3):
                if degenerate[f]:
                    directions[f, j, a] = directions[f, p, a] if use_parent else rest[j, a]
                out[f, j, a] = out[f, p, a] + directions[f, j, a] * lengths[j]
    return out


def facing_yaw(positions: FloatArray, *, width_weighted: bool = False) -> FloatArray:
    """Facing angle about +Y per frame, from the hip and shoulder lines.

    Parameters
    ----------
    positions : ndarray of shape (n_frames, 20, 3), Y up
    width_weighted : bool, default False
        Sum the two lines as they are, so the wider one (on Kinect skeletons the shoulders)
        counts more, instead of as unit vectors. Posture correction uses it: on its validation
        pairs the weighted facing measured 2.585 cm against 2.611 for unit lines.

    Returns
    -------
    ndarray of shape (n_frames,)
        ``atan2(f_x, f_z)`` of the forward direction f (0 when facing +Z).
    """
    i = skeleton.INDEX
    across = np.zeros((positions.shape[0], 2))
    for left, right in (("HipLeft", "HipRight"), ("ShoulderLeft", "ShoulderRight")):
        line = positions[:, i[left], ::2] - positions[:, i[right], ::2]  # (x, z)
        if width_weighted:
            across += line
            continue
        norm = np.sqrt(line[:, :1] ** 2 + line[:, 1:] ** 2)
        across += np.divide(line, norm, out=np.zeros_like(line), where=norm > _DEGENERATE)
    # forward = across × up (Y up) = (−across_z, 0, across_x)
    return np.asarray(np.arctan2(-across[:, 1], across[:, 0]), dtype=np.float64)


def _initial_facing(yaw: FloatArray, fps: float, window_s: float) -> float:
    count = max(1, min(yaw.size, round(window_s * fps) + 1))
    head = yaw[:count]
    return float(np.arctan2(np.sin(head).mean(), np.cos(head).mean()))


def is_kinect(motion: CommonMotion) -> bool:
    """Whether a motion comes from a depth sensor (its table, or a floor plane it carries)."""
    return motion.report.table in KINECT_TABLES or motion.floor is not None


def _levelling(
    motion: CommonMotion,
    y_up: FloatArray,
    missing: NDArray[np.bool_],
    up: UpAxis,
    mirrored: bool,
    level: bool | None,
    report_tilt: bool,
) -> Levelling:
    """The levelling estimate, and whether to apply it (``level``; None: the source's default).

    The estimate costs about as much as the rest of normalisation (15 ms of 26 ms on a short
    Bandai-Namco clip), so it is skipped when it could not be applied, unless ``report_tilt``.
    """
    kinect = is_kinect(motion)
    could_apply = level is True or (
        level is None and (motion.floor is not None or (LEVEL_KINECT_BY_DEFAULT and kinect))
    )
    if not (could_apply or report_tilt):
        why = (
            "levelling switched off"
            if level is False
            else ("off by default for Kinect input" if kinect else "not Kinect input (kept level)")
        )
        return Levelling(note=f"not estimated: {why}")
    normal = None
    if motion.floor is not None:
        normal = up.rotation @ np.asarray(motion.floor[:3], dtype=np.float64)
        if mirrored:
            normal = normal * np.array([-1.0, 1.0, 1.0])
    try:
        found = estimate_levelling(y_up, missing=missing, floor_normal=normal)
    except (ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:  # never fail a read
        found = Levelling(note=f"no usable floor: the estimate failed ({exc})")
    # The sensor's own floor plane is applied by default; an estimate only when measured to help.
    default = found.source == "floor-plane" or (LEVEL_KINECT_BY_DEFAULT and kinect)
    wanted = default if level is None else level
    if not found.applied:
        return found
    if not wanted:
        why = (
            "levelling switched off"
            if level is False
            else ("off by default for Kinect input" if kinect else "not Kinect input (kept level)")
        )
        return found.not_applied(f"not applied: {why}")
    return found


def normalise(
    motion: CommonMotion,
    *,
    mode: Mode = "clip",
    units: str | None = None,
    up_axis: UpAxis | None = None,
    mirror: bool = False,
    facing_window_s: float = 0.0,
    level: bool | None = None,
    report_tilt: bool = False,
) -> NormalisedMotion:
    """Bring a mapped motion into the common space.

    Parameters
    ----------
    motion : CommonMotion
        Positions of shape (n_frames, 20, 3) in source units and axes.
    mode : {"clip", "frame"}
        Remove translation and facing once per clip (first frame) or in every frame.
    units : str, optional
        Source unit; default: what the source declared, else detected from body size.
    up_axis : UpAxis, optional
        Source up axis; default: detected.
    facing_window_s : float
        Clip mode: estimate the first frame's facing as the circular mean over this many
        seconds from the start (0: the first frame alone), steadier on noisy Kinect starts.
    mirror : bool
        Negate X first, for a left-handed source (not detected: a body's own cues, such as
        where the feet point, proved unreliable on real takes).
    level : bool, optional
        Level a tilted camera (:func:`motion.levelling.estimate_levelling`: the sensor's floor
        plane, else the feet's support plane and the body axis). None: a floor plane the sensor
        sent is applied; an estimate only for Kinect input and only when
        :data:`LEVEL_KINECT_BY_DEFAULT`. True: any source; False: never. An
        estimate that is not confident enough is never applied. What was found is in
        ``transform.levelling``.
    report_tilt : bool
        Estimate the tilt even where it will not be applied (``mocap info``), so that
        ``transform.levelling`` reports it; otherwise it is estimated only where it may be.

    Raises
    ------
    NormalisationError
        No usable frame, an unknown unit or mode.
    """
    if mode not in MODES:
        raise NormalisationError(f"unknown normalisation mode {mode!r} (use 'frame' or 'clip')")
    if motion.n_frames == 0:
        raise NormalisationError("the motion has no frames")
    if not MIN_FPS <= motion.fps <= MAX_FPS:
        raise NormalisationError(
            f"frame rate {motion.fps:g} fps is outside {MIN_FPS:g}..{MAX_FPS:g} fps"
        )
    _check_magnitude(motion.positions)
    filled_pos, missing = _fill_missing(motion.positions)
    up = up_axis or detect_up_axis(filled_pos)
    y_up = filled_pos @ up.rotation.T
    unit = unit_name(units or motion.units or detect_units(y_up))
    scale = CM_PER_UNIT[unit]
    y_up = y_up * scale
    mirrored = mirror
    if mirrored:
        y_up = y_up * np.array([-1.0, 1.0, 1.0])
    levelling = _levelling(motion, y_up, missing, up, mirrored, level, report_tilt)
    if levelling.applied:
        y_up = y_up @ levelling.rotation.T
    body = retarget(y_up)
    root = body[:, skeleton.ROOT].copy()
    yaw = facing_yaw(body)
    if mode == "clip":
        yaw = np.full_like(yaw, _initial_facing(yaw, motion.fps, facing_window_s))
    relative = _rotate_yaw(body - root[:, None, :], -yaw)
    trajectory = np.zeros_like(root)
    if mode == "clip":
        trajectory = _rotate_yaw((root - root[0])[:, None, :], -yaw)[:, 0]
    # world = Ry(yaw_t)·relative_t + root_t in both modes, so the origin is the root itself.
    origin = root
    transform = NormalisationTransform(
        units=unit,
        scale=scale,
        up=up,
        mirrored=mirrored,
        yaw=yaw,
        origin=origin,
        levelling=levelling,
    )
    return NormalisedMotion(
        positions=relative,
        root_trajectory=trajectory,
        fps=motion.fps,
        mode=mode,
        tracking=motion.tracking,
        filled=missing,
        valid=np.asarray(~missing.any(axis=1), dtype=np.bool_),
        transform=transform,
    )
