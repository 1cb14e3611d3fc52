"""Per-frame feature vectors for retrieval, from normalised motions (SPEC §1: R^60 per frame)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from motion import skeleton
from motion.normalise import NormalisedMotion, facing_yaw
from motion.reliability import joint_weights

FloatArray = NDArray[np.float64]
VelocityFrame = Literal["clip", "heading", "travel"]
LEG_JOINTS: tuple[int, ...] = tuple(
    i
    for i, name in enumerate(skeleton.JOINTS)
    if name.startswith(("Hip", "Knee", "Ankle", "Foot")) and i != skeleton.ROOT
)
"""The legs' joints whose stance ``stance_centring`` centres (HipCenter, the root, is 0)."""
LEG_COLUMNS = np.array([3 * j + k for j in LEG_JOINTS for k in range(3)], dtype=np.int64)
VELOCITY_FRAMES: tuple[str, ...] = ("clip", "heading", "travel")


@dataclass(frozen=True)
class FrameFeatures:
    """How a normalised motion becomes one vector per frame.

    The default is the root velocity the way it ranks across sensors (issue 13): its ground
    speed and vertical speed only, smoothed over a quarter of a second, and saturating, so that
    a walk towards the camera and a walk across it, a slow walk and a brisk one, give nearly the
    same feature. (A Kinect v1 fits every skeleton as if it faced the camera, so a diagonal walk
    seems to step sideways: relative to the body's heading its direction is not to be trusted.)
    ``FrameFeatures(**LEGACY_VELOCITY)`` is the linear velocity of the clip's frame that bundles
    written before these parameters existed use. The joint velocities and the centred stance
    are off here (the STPM features and the DTW baseline's are without them) and on in the
    retrieval default of :class:`indexer.sequences.SequenceEncoder`.

    Attributes
    ----------
    root_velocity : bool
        Append the root's velocity (3 dims, clip-mode motions only) to the 60 joint coordinates.
    velocity_seconds : float
        Without a cap, the velocity (cm/s) is multiplied by this many seconds, so that it weighs
        like a displacement in cm next to the joint positions.
    velocity_frame : {"clip", "heading", "travel"}
        ``"clip"``: the velocity in the clip's frame (facing +Z at its start). ``"heading"``:
        in the body's own heading frame at each frame (forward is +Z, from the hip and shoulder
        lines, smoothed like the velocity), so the direction of travel relative to the body
        counts, not where the camera stands. ``"travel"``: the ground speed as +Z and the
        vertical velocity, whatever the direction.
    velocity_smooth_s : float
        Gaussian smoothing (σ, seconds) of the root path and of the heading before the velocity
        is taken; 0 for none. Kinect roots jitter by centimetres from frame to frame.
    velocity_cap_cm : float or None
        Saturate the magnitude: the feature is ``v̂ · cap · tanh(|v| / saturation)`` (cm), so a
        third of the speed still weighs most of what a full walk does, and no speed outweighs
        the limbs. None: linear (``v · velocity_seconds``).
    velocity_saturation_cm_s : float
        The speed scale of the saturation (cm/s).
    joint_velocity_s : float
        Also append every joint's velocity relative to the root (60 dims, cm/s, smoothed like
        the root's) times this many seconds; 0 leaves them out.
    joint_velocity_cap_cm : float or None
        Saturate each joint's velocity feature like the root's: ``û · cap · tanh(|u| / cap)``
        for the linear feature u (cm), so that a Kinect joint's jump of a frame weighs at most
        ``cap`` cm and slow movements keep their linear feature. None: linear.
    stance_centring : float
        Subtract this fraction (0 to 1) of the legs' mean posture over the clip from the legs'
        coordinates (hips, knees, ankles, feet; root-relative): how wide a subject stands, and
        where a Kinect puts legs it half sees, belong to the subject and the room, not to the
        action; the legs' movement about their stance stays. 0 keeps the positions as they are.
    """

    root_velocity: bool = True
    velocity_seconds: float = 0.1
    velocity_frame: VelocityFrame = "travel"
    velocity_smooth_s: float = 0.25
    velocity_cap_cm: float | None = 80.0
    velocity_saturation_cm_s: float = 30.0
    joint_velocity_s: float = 0.0
    joint_velocity_cap_cm: float | None = None
    stance_centring: float = 0.0

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> FrameFeatures:
        """The features of an estimator whose parameters (``get_params()``) include these
        fields; its other parameters are ignored."""
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in params.items() if k in names})

    def validate(self) -> None:
        """Raise ``ValueError`` naming a parameter that has no meaning."""
        if self.velocity_frame not in VELOCITY_FRAMES:
            raise ValueError(
                f"velocity_frame {self.velocity_frame!r}: use one of {', '.join(VELOCITY_FRAMES)}"
            )
        if self.velocity_cap_cm is not None and not self.velocity_cap_cm > 0:
            raise ValueError(f"velocity_cap_cm {self.velocity_cap_cm!r}: positive, or null")
        if self.joint_velocity_cap_cm is not None and not self.joint_velocity_cap_cm > 0:
            raise ValueError(
                f"joint_velocity_cap_cm {self.joint_velocity_cap_cm!r}: positive, or null"
            )
        for name in ("velocity_seconds", "velocity_smooth_s", "joint_velocity_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} {getattr(self, name)!r}: at least 0")
        if not 0.0 <= self.stance_centring <= 1.0:
            raise ValueError(f"stance_centring {self.stance_centring!r}: from 0 to 1")
        if not self.velocity_saturation_cm_s > 0:
            raise ValueError(f"velocity_saturation_cm_s {self.velocity_saturation_cm_s!r}: > 0")

    @property
    def n_features(self) -> int:
        return (63 if self.root_velocity else 60) + (60 if self.joint_velocity_s > 0 else 0)

    def __call__(self, motion: NormalisedMotion) -> FloatArray:
        """Feature vectors of shape (n_frames, n_features)."""
        parts = [self.positions(motion)]
        if self.root_velocity:
            parts.append(self.velocity(motion))
        if self.joint_velocity_s > 0:
            parts.append(self.joint_velocities(motion))
        return np.ascontiguousarray(np.concatenate(parts, axis=1), dtype=np.float64)

    def positions(self, motion: NormalisedMotion) -> FloatArray:
        """The root-relative joint coordinates, the legs' stance centred, shape (n_frames, 60)."""
        flat = motion.positions.reshape(motion.n_frames, -1)
        if self.stance_centring <= 0.0 or motion.n_frames == 0:
            return flat
        out: FloatArray = np.array(flat, dtype=np.float64)
        out[:, LEG_COLUMNS] -= self.stance_centring * out[:, LEG_COLUMNS].mean(axis=0)
        return out

    def joint_velocities(self, motion: NormalisedMotion) -> FloatArray:
        """Root-relative joint velocities times ``joint_velocity_s``, shape (n_frames, 60)."""
        flat = motion.positions.reshape(motion.n_frames, -1)
        if motion.n_frames < 2:
            return np.zeros_like(flat)
        smooth = _smooth(flat, motion, self.velocity_smooth_s)
        vel = np.diff(smooth, axis=0) * (motion.fps * self.joint_velocity_s)
        out: FloatArray = np.concatenate([vel[:1], vel], axis=0)
        cap = self.joint_velocity_cap_cm
        if cap is None:
            return out
        per_joint = out.reshape(out.shape[0], -1, 3)
        size = np.linalg.norm(per_joint, axis=2, keepdims=True)
        gain = np.divide(cap * np.tanh(size / cap), size, out=np.ones_like(size), where=size > 1e-9)
        capped: FloatArray = (per_joint * gain).reshape(out.shape)
        return capped

    def velocity(self, motion: NormalisedMotion) -> FloatArray:
        """The root-velocity features of shape (n_frames, 3), in cm (the root's own weight)."""
        velocity = _root_velocity(motion, self.velocity_smooth_s)
        if self.velocity_frame == "heading" and motion.n_frames > 1:
            heading = _smooth(
                np.unwrap(facing_yaw(motion.positions)), motion, self.velocity_smooth_s
            )
            velocity = _rotate_about_y(velocity, -heading)
        elif self.velocity_frame == "travel":
            ground = np.hypot(velocity[:, 0], velocity[:, 2])
            velocity = np.stack([np.zeros_like(ground), velocity[:, 1], ground], axis=1)
        if self.velocity_cap_cm is None:
            scaled: FloatArray = velocity * self.velocity_seconds
            return scaled
        speed = np.linalg.norm(velocity, axis=1, keepdims=True)
        gain = np.divide(
            self.velocity_cap_cm * np.tanh(speed / self.velocity_saturation_cm_s),
            speed,
            out=np.zeros_like(speed),
            where=speed > 1e-9,
        )
        out: FloatArray = velocity * gain
        return out

    def weights(self, motion: NormalisedMotion) -> FloatArray:
        """Reliability of every feature (:func:`motion.reliability.joint_weights`).

        A joint's three coordinates share its weight; the root velocity takes the root's.

        Returns
        -------
        ndarray of shape (n_frames, n_features), values in [0, 1]
        """
        joints = joint_weights(motion.tracking, motion.filled)
        per_coordinate = np.repeat(joints, 3, axis=1)
        parts = [per_coordinate]
        if self.root_velocity:
            parts.append(np.repeat(joints[:, skeleton.ROOT : skeleton.ROOT + 1], 3, axis=1))
        if self.joint_velocity_s > 0:
            parts.append(per_coordinate)
        return np.ascontiguousarray(np.concatenate(parts, axis=1))


def _smooth(values: FloatArray, motion: NormalisedMotion, sigma_s: float) -> FloatArray:
    """Gaussian smoothing along frames (σ in seconds; the ends reflected)."""
    sigma = sigma_s * motion.fps
    if sigma < 0.3 or values.shape[0] < 2:
        return values
    from scipy.ndimage import gaussian_filter1d

    out: FloatArray = gaussian_filter1d(values, sigma, axis=0, mode="nearest")
    return out


def _root_velocity(motion: NormalisedMotion, smooth_s: float) -> FloatArray:
    """Root velocity in cm/s of the smoothed root path, shape (n_frames, 3)."""
    if motion.n_frames < 2:
        return np.zeros((motion.n_frames, 3))
    path = _smooth(motion.root_trajectory, motion, smooth_s)
    vel = np.diff(path, axis=0) * motion.fps
    return np.concatenate([vel[:1], vel], axis=0)


def _rotate_about_y(vectors: FloatArray, angle: FloatArray) -> FloatArray:
    """Rotate (n, 3) vectors about +Y by ``angle[t]`` radians (as ``normalise`` turns yaw)."""
    c, s = np.cos(angle), np.sin(angle)
    x, y, z = vectors[:, 0], vectors[:, 1], vectors[:, 2]
    return np.stack([c * x + s * z, y, -s * x + c * z], axis=1)


LEGACY_VELOCITY: dict[str, object] = {
    "velocity_frame": "clip",
    "velocity_smooth_s": 0.0,
    "velocity_cap_cm": None,
    "velocity_saturation_cm_s": 30.0,
}
"""The root-velocity parameters of encoders saved before they existed (linear, clip frame)."""
BASELINE_FEATURES = FrameFeatures(**LEGACY_VELOCITY)  # type: ignore[arg-type]
"""The frame vectors of the DTW baseline in ``mocap eval``: joint positions and the linear
root velocity of the clip's frame, fixed, so that the baseline does not move with the default
features (issue 13's figures were measured against it)."""
