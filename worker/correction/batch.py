"""Whole-recording correction for the CLI and the ``correction`` job kind (worker.jobs.tasks).

:func:`correct_recording` reads any recording the service reads (Kinect JSON lines, MSR
Action3D, TRC, BVH), corrects it frame by frame with a fresh :class:`PostureCorrector` (so the
result is identical to streaming the same frames), and writes Kinect JSON lines and BVH.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from motion.clip import FloatArray, PointMotion
from motion.skeleton import JOINTS
from worker.correction.corrector import CorrectedSequence
from worker.correction.frames import CM_PER_M
from worker.correction.model import CorrectionModel

_TO_METRES = {"m": 1.0, "cm": 0.01, "mm": 0.001}


@dataclass(frozen=True)
class KinectInput:
    """A recording on the common skeleton in camera-space metres."""

    positions: FloatArray
    tracking: NDArray[np.int8]
    timestamps: FloatArray
    fps: float
    name: str


def read_kinect_input(path: Path) -> KinectInput:
    """Read a recording and map it onto the 20 common joints (metres, with timestamps).

    Raises
    ------
    MotionError
        Unreadable or unmappable input (a :class:`~motion.errors.MotionFormatError` carries the
        file and line).
    """
    from motion.formats import read_motion
    from motion.mapping import map_to_common
    from motion.pipeline import to_points

    motion = read_motion(path)
    points = to_points(motion)
    common = map_to_common(points)
    scale = _TO_METRES.get(common.units or "m", 1.0)
    timestamps = np.arange(common.n_frames) / common.fps
    if isinstance(motion, PointMotion) and motion.meta.get("timestamps") is not None:
        given = np.asarray(motion.meta["timestamps"], dtype=np.float64)
        if given.shape == (common.n_frames,):
            timestamps = given
    return KinectInput(
        positions=np.asarray(common.positions, dtype=np.float64) * scale,
        tracking=np.asarray(common.tracking, dtype=np.int8),
        timestamps=timestamps,
        fps=float(common.fps),
        name=Path(path).name,
    )


@dataclass(frozen=True)
class CorrectionResult:
    """What :func:`correct_recording` wrote and a summary of the correction."""

    jsonl: Path
    bvh: Path
    frames: int
    summary: dict[str, Any]

    def as_dict(self) -> dict[str, Any]:
        return {
            "jsonl": str(self.jsonl),
            "bvh": str(self.bvh),
            "frames": self.frames,
            **self.summary,
        }


def correct_input(
    data: KinectInput,
    model: CorrectionModel,
    progress: Callable[[int, int], None] | None = None,
) -> CorrectedSequence:
    """Correct a read recording with a fresh corrector."""
    return model.corrector().correct_sequence(
        data.positions, data.tracking, data.timestamps, progress=progress
    )


def write_jsonl(result: CorrectedSequence, fps: float, path: Path) -> Path:
    """The corrected recording as Kinect JSON lines (reconstructed joints are "inferred")."""
    from motion.formats.kinect_jsonl import write_kinect_jsonl

    motion = PointMotion(
        names=list(JOINTS),
        positions=result.positions,
        fps=fps,
        tracking=result.tracking(),
        skeleton="kinect_v1",
        units="m",
        meta={"timestamps": result.timestamps},
    )
    return write_kinect_jsonl(motion, path)


def write_bvh_file(result: CorrectedSequence, fps: float, path: Path) -> Path:
    """The corrected recording as BVH on the common skeleton (camera space is Y up, in cm)."""
    from motion.bvh_export import positions_to_bvh
    from motion.formats.bvh import write_bvh

    write_bvh(positions_to_bvh(result.positions * CM_PER_M, fps=fps), path)
    return path


def correct_recording(
    *,
    recording: Path,
    model: Path,
    out_dir: Path,
    progress: Callable[[int, int], None] | None = None,
) -> CorrectionResult:
    """Correct a whole recording; write ``NAME.corrected.jsonl`` and ``NAME.corrected.bvh``.

    Parameters
    ----------
    recording : Path
        Any readable recording (Kinect JSON lines, MSR Action3D, ...).
    model : Path
        A model bundle from ``mocap correction train``.
    out_dir : Path
        Created if needed.
    progress : callable (frames_done, frames_total), optional

    Raises
    ------
    MotionError
        Bad input (file and line) or a bad model (:class:`CorrectionModelError`).
    """
    loaded = CorrectionModel.load(model)
    data = read_kinect_input(Path(recording))
    result = correct_input(data, loaded, progress)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = Path(recording).name.split(".")[0]
    jsonl = write_jsonl(result, data.fps, out_dir / f"{stem}.corrected.jsonl")
    bvh = write_bvh_file(result, data.fps, out_dir / f"{stem}.corrected.bvh")
    return CorrectionResult(
        jsonl=jsonl, bvh=bvh, frames=data.positions.shape[0], summary=result.summary()
    )
