"""In-memory motions as readers produce them, before any mapping or normalisation.

Two shapes exist: a :class:`BvhClip` (a joint hierarchy with per-frame channel values, as in
BVH) and a :class:`PointMotion` (named 3-D points per frame, as in TRC, Kinect and the output of
forward kinematics).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
ALL_CHANNELS = POSITION_CHANNELS + ROTATION_CHANNELS

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class BvhJoint:
    """One joint of a BVH hierarchy.

    Attributes
    ----------
    name : str
    parent : int
        Index of the parent joint, -1 for the root.
    offset : ndarray of shape (3,)
        Translation from the parent in the parent's frame (replaced by position channels).
    channels : tuple of str
        Channel names in file order, a subset of ``ALL_CHANNELS`` without repeats.
    end_site : ndarray of shape (3,) or None
        Offset of the joint's End Site, if it has one.
    """

    name: str
    parent: int
    offset: FloatArray
    channels: tuple[str, ...]
    end_site: FloatArray | None = None

    @property
    def rotation_order(self) -> str:
        """The joint's rotation axes in file order, e.g. ``"ZXY"`` (may be shorter than 3)."""
        return "".join(c[0] for c in self.channels if c in ROTATION_CHANNELS)


@dataclass
class BvhClip:
    """A BVH motion: hierarchy plus one row of channel values per frame.

    Attributes
    ----------
    joints : list of BvhJoint
        In file (depth-first) order; a parent always precedes its children.
    values : ndarray of shape (n_frames, n_channels)
        Channel values in file order; rotations in degrees.
    frame_time : float
        Seconds per frame (> 0).
    """

    joints: list[BvhJoint]
    values: FloatArray
    frame_time: float

    @property
    def n_frames(self) -> int:
        return int(self.values.shape[0])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    def channel_slices(self) -> list[slice]:
        """The columns of ``values`` that belong to each joint."""
        out: list[slice] = []
        start = 0
        for joint in self.joints:
            out.append(slice(start, start + len(joint.channels)))
            start += len(joint.channels)
        return out


@dataclass
class PointMotion:
    """Named 3-D points per frame, in the source's own units and axes.

    Attributes
    ----------
    names : list of str
        One name per point (joint or marker).
    positions : ndarray of shape (n_frames, n_points, 3)
    fps : float
    tracking : ndarray of shape (n_frames, n_points) of int8, optional
        Kinect tracking state: 0 not tracked, 1 inferred, 2 tracked.
    parents : list of int, optional
        Hierarchy of the points when they come from a skeleton (-1 for roots).
    skeleton : str, optional
        Name of the mapping table the source is known to use (e.g. ``"kinect_v1"``).
    units : str, optional
        Units stated by the source, if any (``"m"``, ``"mm"``, ``"cm"``...).
    """

    names: list[str]
    positions: FloatArray
    fps: float
    tracking: NDArray[np.int8] | None = None
    parents: list[int] | None = None
    skeleton: str | None = None
    units: str | None = None
    meta: dict[str, object] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])
