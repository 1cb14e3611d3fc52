"""The read → skeleton → normalise chain in one call, for every caller (CLI, indexer, service)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from motion.clip import BvhClip, PointMotion
from motion.errors import SkeletonMappingError
from motion.formats import Source, read_motion
from motion.formats.asf_amc import AsfSkeleton
from motion.kinematics import forward_kinematics
from motion.limits import DEFAULT_LIMITS, ReadLimits
from motion.mapping import CommonMotion, MappingTable, map_to_common
from motion.normalise import Mode, NormalisedMotion, normalise
from motion.retime import on_uniform_clock


def to_points(motion: BvhClip | PointMotion) -> PointMotion:
    """Joint positions of a reader's output (forward kinematics for a BVH clip)."""
    return forward_kinematics(motion) if isinstance(motion, BvhClip) else motion


def read_common(
    source: Source | Path,
    *,
    name: str | None = None,
    fmt: str | None = None,
    table: MappingTable | str | None = None,
    limits: ReadLimits = DEFAULT_LIMITS,
    skeleton: Source | AsfSkeleton | None = None,
    retime: bool = True,
) -> CommonMotion:
    """Read any supported file and map it onto the common skeleton.

    Rows with uneven timestamps (a Kinect that dropped frames) are first put on an even clock
    (:func:`motion.retime.on_uniform_clock`), unless ``retime`` is off.

    ``skeleton`` is the ASF file of an AMC motion (see :func:`motion.formats.read_motion`).
    """
    motion = read_motion(source, name=name, fmt=fmt, limits=limits, skeleton=skeleton)
    try:
        points = to_points(motion)
        return map_to_common(on_uniform_clock(points) if retime else points, table=table)
    except SkeletonMappingError as exc:
        label = name or (source.name if isinstance(source, Path) else None)
        if label is None:
            raise
        raise SkeletonMappingError(f"{label}: {exc.reason}", missing=exc.missing) from exc


def read_normalised(
    source: Source | Path,
    *,
    mode: Mode = "clip",
    name: str | None = None,
    fmt: str | None = None,
    table: MappingTable | str | None = None,
    units: str | None = None,
    limits: ReadLimits = DEFAULT_LIMITS,
    skeleton: Source | AsfSkeleton | None = None,
    level: bool | None = None,
    retime: bool = True,
) -> NormalisedMotion:
    """Read, map and normalise in one step (see :func:`motion.normalise.normalise`).

    ``level``: level a tilted camera (None: the default for the source, see ``normalise``);
    ``retime``: put uneven rows on an even clock (:func:`read_common`).
    """
    common = read_common(
        source, name=name, fmt=fmt, table=table, limits=limits, skeleton=skeleton, retime=retime
    )
    return normalise(common, mode=mode, units=units, level=level)


_WARM_UP_BVH = (
    b"HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n"
    b" CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    b" JOINT Spine\n {\n  OFFSET 0 10 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
    b"  End Site\n  {\n   OFFSET 0 5 0\n  }\n }\n}\n"
    b"MOTION\nFrames: 2\nFrame Time: 0.5\n0 90 0 1.5 2 3 4 5 6\n1 91 0 1.5 2 3 4 5 6\n"
)


def warm_up() -> None:
    """Compile the reader's frame kernel, forward kinematics' kernel and the retargeting
    kernel (cached on disk by numba): a cold compile takes seconds, which the first read would
    otherwise pay. The server runs this at start-up, off the event loop; tests with deadlines
    run it first."""
    from motion.formats.bvh import read_bvh
    from motion.normalise import retarget

    clip = read_bvh(_WARM_UP_BVH, name="warm-up.bvh")
    forward_kinematics(clip)
    retarget(np.zeros((2, 20, 3)))
