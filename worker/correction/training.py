"""Training pairs (simulated or from files) and fitting of the correction model.

A *pair* is a Kinect recording and its ground truth with the same frames, both camera-space
metres on the 20 common joints (:class:`~worker.correction.simulator.SimulatedRecording`).
Pairs come from :func:`simulate_pairs` (clean clips through the simulator) or from
:func:`load_pairs` (a folder of ``NAME.kinect.jsonl`` + ``NAME.truth.jsonl``).

Training: the GP learns, per joint, the residual between the retargeted truth and the gap-filled,
normalised Kinect frame, both in the Kinect frame's body frame (:func:`pair_features`). The
length units of the energy's temporal and reliability terms are then chosen by the mean
corrected error on validation pairs (clips held out from the training clips): with the mixture
data term (issue 14; ``data_term="mixture"``) u_R is the sensor's measured noise and only u_T
is chosen, from ``MIXTURE_TEMPORAL_UNITS``; with the thesis's quadratic one (the default) from
``TEMPORAL_UNITS`` × ``RELIABILITY_UNITS``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocap_common.progress import progress_bar
from motion.clip import FloatArray
from motion.errors import MotionError, MotionFormatError
from worker.correction.corrector import CorrectorSettings, EnergyWeights, fill_missing
from worker.correction.errors import (
    PairFrameCountError,
    PairJointCountError,
    PairsError,
    PairValueError,
)
from worker.correction.frames import (
    CM_PER_M,
    features,
    missing_mask,
    prior_states,
    retarget,
    rotate_yaw,
    sensor_direction,
    to_body,
)
from worker.correction.gp import SparseGPPrior
from worker.correction.model import CorrectionModel
from worker.correction.reliability import ReliabilityConfig
from worker.correction.simulator import (
    Camera,
    SimulatedRecording,
    SimulatorConfig,
    clean_positions,
    simulate,
)

TEMPORAL_UNITS: tuple[float, ...] = (4.0, 8.0, 16.0)
RELIABILITY_UNITS: tuple[float, ...] = (1.0, 2.0, 4.0)
"""The grids of the thesis's quadratic data term (``data_term="quadratic"``, issue 7)."""
SENSOR_NOISE_CM = 0.4
"""Kinect v1's noise per axis (cm): the still-joint residual std measured on all 567 MSR
Action3D recordings, 0.348 / 0.356 / 0.397 (x / y / z; docs/correction.md). The mixture data
term's unit; not chosen by validation."""
MIXTURE_TEMPORAL_UNITS: tuple[float, ...] = (1.0, 2.0, 4.0)
"""Candidate E_T units beside the mixture data term (its unit is 10–40× smaller than the
quadratic grid's, so E_T's grid moves down with it)."""
LENGTH_NOISE_CM = float(2.0 * np.sqrt(2.0) * SENSOR_NOISE_CM)
"""Absolute floor of the kinematic cue's tolerance: two sd of a bone length measured between
two joints that each carry the sensor's noise (≈ 1.13 cm)."""
KINECT_SUFFIX = ".kinect.jsonl"
TRUTH_SUFFIX = ".truth.jsonl"


def simulate_pairs(
    clips: Sequence[Path],
    cameras: Sequence[Camera],
    *,
    config: SimulatorConfig | None = None,
    seed: int = 0,
    progress: bool = False,
) -> list[SimulatedRecording]:
    """Every clip through every camera; seeds differ per (clip, camera) and are reproducible."""
    out: list[SimulatedRecording] = []
    for i, clip in enumerate(progress_bar(clips, "simulating Kinect captures", enabled=progress)):
        clean, fps = clean_positions(clip)
        for k, camera in enumerate(cameras):
            out.append(
                simulate(
                    clean,
                    fps=fps,
                    camera=camera,
                    config=config,
                    seed=seed + 1000 * i + k,
                    name=f"{Path(clip).stem}@{camera.label()}",
                )
            )
    return out


def _read_jsonl(path: Path) -> tuple[FloatArray, NDArray[np.int8], FloatArray, float]:
    """One pair file; a reader error about joints or values becomes the pair error's type."""
    from motion.formats.kinect_jsonl import read_kinect_jsonl

    try:
        motion = read_kinect_jsonl(path)
    except PairsError:
        raise
    except MotionFormatError as exc:
        # The reader names file and line; keep them, and type the two faults pairs care about.
        kind: type[PairsError] | None = None
        if "NaN" in exc.reason or "infinite" in exc.reason or "Infinity" in exc.reason:
            kind = PairValueError
        elif " joints" in exc.reason:
            kind = PairJointCountError
        if kind is None:
            raise
        raise kind(exc.reason, file=exc.file or path, line=exc.line) from exc
    if motion.skeleton != "kinect_v1":
        raise PairJointCountError(
            f"{motion.positions.shape[1]} joints ({motion.skeleton}); pairs must use the "
            "20-joint kinect_v1 skeleton",
            file=path,
            line=1,
        )
    stamps = np.asarray(motion.meta["timestamps"], dtype=np.float64)
    assert motion.tracking is not None
    return motion.positions, motion.tracking, stamps, motion.fps


def check_pair(
    pair: SimulatedRecording,
    *,
    kinect_file: str | Path | None = None,
    truth_file: str | Path | None = None,
) -> None:
    """Refuse a pair that cannot be trained on or scored, naming the file at fault.

    Parameters
    ----------
    pair : SimulatedRecording
        ``kinect`` and ``truth`` of shape (n_frames, 20, 3), ``tracking`` (n_frames, 20).
    kinect_file, truth_file : str or Path, optional
        Names used in the message (default: the pair's name).

    Raises
    ------
    PairJointCountError
        Either array not on 20 joints of 3 coordinates, or ``tracking`` of another shape.
    PairFrameCountError
        The two recordings (or the tracking states) have different frame counts.
    PairValueError
        An infinite coordinate in the Kinect recording; a NaN, infinite or all-zero joint in
        the ground truth. (A NaN Kinect joint is a missing joint, which the corrector handles;
        files cannot hold NaN.)
    """
    k_name = kinect_file if kinect_file is not None else f"{pair.name or '<pair>'} (kinect)"
    t_name = truth_file if truth_file is not None else f"{pair.name or '<pair>'} (truth)"
    kinect, truth = np.asarray(pair.kinect), np.asarray(pair.truth)
    for array, name in ((kinect, k_name), (truth, t_name)):
        if array.ndim != 3 or array.shape[1:] != (20, 3):
            raise PairJointCountError(
                f"positions of shape {array.shape}, expected (n_frames, 20, 3)", file=name
            )
    if truth.shape[0] != kinect.shape[0]:
        raise PairFrameCountError(
            f"{truth.shape[0]} frames, but {Path(str(k_name)).name} has {kinect.shape[0]}",
            file=t_name,
        )
    if np.asarray(pair.tracking).shape != kinect.shape[:2]:
        raise PairFrameCountError(
            f"tracking of shape {np.asarray(pair.tracking).shape}, expected {kinect.shape[:2]}",
            file=k_name,
        )
    if np.isinf(kinect).any():
        frame = int(np.flatnonzero(np.isinf(kinect).any(axis=(1, 2)))[0])
        raise PairValueError(f"infinite coordinate in frame {frame + 1}", file=k_name)
    bad = ~np.isfinite(truth).all(axis=-1) | np.all(truth == 0.0, axis=-1)
    if bad.any():
        t, j = (int(v) for v in np.argwhere(bad)[0])
        raise PairValueError(
            f"ground truth has {int(bad.sum())} NaN, infinite or all-zero joint-frame(s), "
            f"first joint {j} in frame {t + 1}",
            file=t_name,
        )


def load_pairs(folder: Path) -> list[SimulatedRecording]:
    """Read ``NAME.kinect.jsonl`` + ``NAME.truth.jsonl`` pairs from a folder.

    Raises
    ------
    PairsError
        No pairs, a Kinect file without its truth (or the reverse).
    PairFrameCountError
        The two files of a pair have different frame counts.
    PairJointCountError
        A file not on the 20 Kinect v1 joints (a frame with another count, a Kinect v2 file).
    PairValueError
        NaN or infinite coordinates; ground truth with a joint not tracked or at (0, 0, 0).
    MotionFormatError
        Any other malformed file (with file and line).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise PairsError("not a folder of pairs", file=folder)
    kinect = {p.name[: -len(KINECT_SUFFIX)]: p for p in folder.glob(f"*{KINECT_SUFFIX}")}
    truth = {p.name[: -len(TRUTH_SUFFIX)]: p for p in folder.glob(f"*{TRUTH_SUFFIX}")}
    for name in sorted(set(kinect) ^ set(truth)):
        lonely = kinect.get(name) or truth[name]
        other = TRUTH_SUFFIX if name in kinect else KINECT_SUFFIX
        raise PairsError(f"no matching {name}{other} beside it", file=lonely)
    if not kinect:
        raise PairsError(f"no {KINECT_SUFFIX} / {TRUTH_SUFFIX} pairs found", file=folder)
    out: list[SimulatedRecording] = []
    for name in sorted(kinect):
        pos, states, stamps, fps = _read_jsonl(kinect[name])
        gt, gt_states, _, _ = _read_jsonl(truth[name])
        pair = SimulatedRecording(
            kinect=pos,
            tracking=states,
            truth=gt,
            occluded=np.zeros(states.shape, dtype=bool),
            timestamps=stamps,
            fps=fps,
            name=name,
        )
        check_pair(pair, kinect_file=kinect[name], truth_file=truth[name])
        if (gt_states != 2).any():
            t, j = (int(v) for v in np.argwhere(gt_states != 2)[0])
            raise PairValueError(
                f"ground truth joint {j} is not tracked (state {int(gt_states[t, j])}) "
                f"in frame {t + 1}",
                file=truth[name],
            )
        out.append(pair)
    return out


def lost_frames(
    kinect: FloatArray, tracking: NDArray[np.integer], min_present: int
) -> NDArray[np.bool_]:
    """Frames with fewer than ``min_present`` usable joints, shape (n_frames,)."""
    missing = missing_mask(kinect, tracking)
    return np.asarray((~missing).sum(axis=1) < min_present, dtype=np.bool_)


def pair_features(
    pair: SimulatedRecording, min_present: int = CorrectorSettings().min_present
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """GP training inputs and targets of one pair.

    Missing joints are filled causally from the previous filled frame (as the corrector fills
    from its previous output); lost frames are left out.

    Returns
    -------
    X : ndarray of shape (n_kept, 20, 22)
    Y : ndarray of shape (n_kept, 20, 3)
        ``truth − kinect`` in the Kinect frame's body frame, cm.
    kept : ndarray of shape (n_frames,) of bool
    """
    cm = np.nan_to_num(pair.kinect) * CM_PER_M
    missing = missing_mask(pair.kinect, pair.tracking)
    kept = ~lost_frames(pair.kinect, pair.tracking, min_present)
    filled = np.zeros_like(cm)
    previous: FloatArray | None = None
    for t in np.flatnonzero(kept):
        filled[t] = fill_missing(cm[t], missing[t], previous)
        previous = filled[t]
    body, yaw, root = to_body(filled[kept])
    x_n = retarget(body)
    truth = rotate_yaw(pair.truth[kept] * CM_PER_M - root[:, None, :], -yaw)
    y = truth - body
    states = prior_states(pair.tracking, missing)[kept]
    return features(x_n, states, sensor_direction(yaw, root)), np.asarray(y), np.asarray(kept)


def correction_error(
    predicted: FloatArray, truth: FloatArray, mask: NDArray[np.bool_]
) -> tuple[float, FloatArray]:
    """Thesis eq. 5.7–5.9: per-joint mean Euclidean distance (cm) over ``mask``, and its mean.

    Returns
    -------
    error : float
        Mean over joints of the per-joint errors.
    per_joint : ndarray of shape (20,)
    """
    dist = np.linalg.norm(predicted - truth, axis=-1) * CM_PER_M
    counts = mask.sum(axis=0)
    per_joint = np.where(
        counts > 0, np.where(mask, dist, 0.0).sum(axis=0) / np.maximum(counts, 1), np.nan
    )
    return float(np.nanmean(per_joint)), np.asarray(per_joint)


def scored_mask(pair: SimulatedRecording) -> NDArray[np.bool_]:
    """Joint-frames every method is scored on: those the raw Kinect input has a position for."""
    return np.asarray(~missing_mask(pair.kinect, pair.tracking), dtype=np.bool_)


def validate(
    model: CorrectionModel, pairs: Iterable[SimulatedRecording], weights: EnergyWeights
) -> float:
    """Mean corrected error (cm) over the scored joint-frames of all pairs."""
    corrector = model.corrector(weights)
    preds, truths, masks = [], [], []
    for pair in pairs:
        out = corrector.correct_sequence(pair.kinect, pair.tracking, pair.timestamps)
        preds.append(out.positions)
        truths.append(pair.truth)
        masks.append(scored_mask(pair))
    error, _ = correction_error(
        np.concatenate(preds), np.concatenate(truths), np.concatenate(masks)
    )
    return error


def train_model(
    pairs: Sequence[SimulatedRecording],
    *,
    validation: Sequence[SimulatedRecording] = (),
    n_inducing: int = 128,
    n_hyper: int = 600,
    weights: EnergyWeights | None = None,
    temporal_units: Sequence[float] | None = None,
    reliability_units: Sequence[float] | None = None,
    data_term: str = "quadratic",
    seed: int = 0,
    progress: bool = False,
    info: dict[str, Any] | None = None,
    log: Callable[[str], None] | None = None,
) -> CorrectionModel:
    """Fit the GP prior on ``pairs`` and choose the energy's length units on ``validation``.

    Parameters
    ----------
    pairs : sequence of SimulatedRecording
    validation : sequence of SimulatedRecording
        Held-out pairs; without them the units of ``weights`` are kept.
    n_inducing, n_hyper : int
        See :class:`~worker.correction.gp.SparseGPPrior`.
    weights : EnergyWeights, optional
    temporal_units, reliability_units : sequence of float, optional
        Candidate values of ``temporal_unit_cm`` and ``reliability_unit_cm`` (every pair tried).
        Defaults: for ``data_term="mixture"`` :data:`MIXTURE_TEMPORAL_UNITS` × the sensor's
        noise :data:`SENSOR_NOISE_CM` alone; for ``"quadratic"`` :data:`TEMPORAL_UNITS` ×
        :data:`RELIABILITY_UNITS`.
    data_term : {"mixture", "quadratic"}
        E_R's form (:class:`~worker.correction.corrector.EnergyWeights`). With ``"mixture"``
        the kinematic cue also gets the absolute tolerance floor :data:`LENGTH_NOISE_CM`.
    info : dict, optional
        Extra provenance stored in the model (sources, split).

    Raises
    ------
    MotionError
        Too few training pairs.
    """
    if not pairs:
        raise MotionError("no training pairs")
    xs, ys = [], []
    for pair in progress_bar(pairs, "building training pairs", enabled=progress):
        x, y, _ = pair_features(pair)
        xs.append(x)
        ys.append(y)
    X, Y = np.concatenate(xs), np.concatenate(ys)
    if X.shape[0] < 2 * n_inducing:
        raise MotionError(
            f"{X.shape[0]} usable training frames; at least {2 * n_inducing} are needed"
        )
    prior = SparseGPPrior(
        n_inducing=n_inducing, n_hyper=n_hyper, random_state=seed, progress=progress
    ).fit(X, Y)
    mixture = data_term == "mixture"
    if temporal_units is None:
        temporal_units = MIXTURE_TEMPORAL_UNITS if mixture else TEMPORAL_UNITS
    base = replace(weights or EnergyWeights(), data_term=data_term)
    if reliability_units is None:
        reliability_units = (SENSOR_NOISE_CM,) if mixture else RELIABILITY_UNITS
        if mixture:
            # The data term's unit is the sensor's noise, with or without validation pairs.
            base = replace(base, reliability_unit_cm=SENSOR_NOISE_CM)
    reliability = ReliabilityConfig(length_noise_cm=float(LENGTH_NOISE_CM) if mixture else 0.0)
    model = CorrectionModel(prior, base, reliability)
    scores: dict[str, float] = {}
    if validation:
        grid = [(ut, ur) for ut in temporal_units for ur in reliability_units]
        for ut, ur in progress_bar(grid, "choosing the energy units", enabled=progress):
            key = f"T{ut:g}_R{ur:g}"
            trial = replace(base, temporal_unit_cm=ut, reliability_unit_cm=ur)
            scores[key] = round(validate(model, validation, trial), 4)
            if log is not None:
                log(f"units {key} cm: validation error {scores[key]} cm")
        best = min(grid, key=lambda g: scores[f"T{g[0]:g}_R{g[1]:g}"])
        model.weights = replace(base, temporal_unit_cm=best[0], reliability_unit_cm=best[1])
    model.training = {
        **(info or {}),
        "pairs": len(pairs),
        "frames": int(X.shape[0]),
        "n_inducing": n_inducing,
        "n_hyper": n_hyper,
        "validation_pairs": len(validation),
        "validation_error_cm_by_units": scores,
        "weights": model.weights.as_dict(),
        "reliability": {"length_noise_cm": round(reliability.length_noise_cm, 4)},
    }
    return model
