"""``mocap eval synthesis``: variation (eq. 4.5), class kept, smoothness, foot sliding, novelty.

Distances are the retrieval baseline's length-normalised DTW (:mod:`indexer.dtw`, squared step
cost) on the common 20-joint skeleton, per-clip normalised with root velocity (63 values a frame),
resampled to 15 fps. Jerk is the mean norm of the third finite difference of every joint's world
position (cm/s³) on the clip's own skeleton. Foot sliding is :func:`footcontact.foot_slide` on the
ankles and toes.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from indexer.dtw import dtw_distances, dtw_matrix, motion_sequence
from mocap_common.threads import one_blas_thread
from motion.clip import BvhClip, FloatArray
from motion.errors import MotionError
from motion.formats.bvh import read_bvh, write_bvh
from motion.kinematics import forward_kinematics, global_transforms
from motion.mapping import map_to_common
from motion.normalise import normalise
from motion.pipeline import read_normalised
from worker.synthesis.baselines import perlin_variant
from worker.synthesis.bench import timing_targets
from worker.synthesis.errors import SynthesisError
from worker.synthesis.footcontact import foot_slide
from worker.synthesis.model import MotionSynthesisModel
from worker.synthesis.representation import Structure

DTW_FPS = 15.0
Progress = Callable[[str, float], None]


def dtw_sequence(clip: BvhClip) -> FloatArray:
    """The DTW input of a BVH clip (common skeleton, per-clip normalisation, 15 fps)."""
    motion = normalise(map_to_common(forward_kinematics(clip)), mode="clip")
    return motion_sequence(motion, target_fps=DTW_FPS)


def mean_pairwise(seqs: list[FloatArray]) -> float:
    """Eq. 4.5: the mean DTW distance over all pairs."""
    d = dtw_matrix(seqs)
    rows, cols = np.triu_indices(len(seqs), k=1)
    return float(d[rows, cols].mean())


def jerk(clip: BvhClip, cm_per_unit: float) -> float:
    """Mean norm of the third derivative of the joint positions, cm/s³."""
    _, wp = global_transforms(clip)
    p = wp * cm_per_unit
    d3 = np.diff(p, n=3, axis=0) * clip.fps**3
    return float(np.linalg.norm(d3, axis=-1).mean())


def foot_points(clip: BvhClip, s: Structure) -> FloatArray:
    """Ankle and toe world positions (T, n, 3), Y-up cm."""
    _, wp = global_transforms(clip)
    cols = [int(j) for j in s.legs[:, 2:].ravel() if j >= 0]
    out: FloatArray = wp[:, cols] @ s.up.T * s.cm_per_unit
    return out


def slide(clip: BvhClip, s: Structure) -> float:
    return foot_slide(foot_points(clip, s), clip.fps)[0]


def _library(library: Path, labels: Path, column: str) -> tuple[list[Path], list[str]]:
    """Files under ``library`` listed in ``labels`` and their class."""
    root = library.resolve()
    paths, classes = [], []
    try:
        with labels.open(newline="", encoding="utf-8-sig") as f:
            reader = csv.DictReader(f)
            if reader.fieldnames is None or "file" not in reader.fieldnames:
                raise SynthesisError("the labels CSV has no 'file' column", file=labels)
            if column not in reader.fieldnames:
                raise SynthesisError(
                    f"no column {column!r}; the columns are {', '.join(reader.fieldnames)}",
                    file=labels,
                )
            for row in reader:
                for base in (labels.parent, library):
                    path = (base / row["file"]).resolve()
                    if path.is_file():
                        break
                else:
                    continue
                if path.is_relative_to(root):
                    paths.append(path)
                    classes.append(row[column].strip())
    except OSError as exc:
        raise SynthesisError(f"cannot read the labels ({exc})", file=labels) from exc
    if not paths:
        raise SynthesisError(f"no labelled file of {labels} lies under {library}", file=labels)
    return paths, classes


def _pca_figure(train: FloatArray, variants: list[FloatArray], path: Path, fps: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from sklearn.decomposition import PCA

    pca = PCA(n_components=1).fit(train[:, :60])
    fig, ax = plt.subplots(figsize=(8, 3.5))
    for v in variants:
        ax.plot(np.arange(len(v)) / fps, pca.transform(v[:, :60])[:, 0], color="0.6", lw=0.8)
    ax.plot(np.arange(len(train)) / fps, pca.transform(train[:, :60])[:, 0], color="red", lw=2)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("first PCA dimension")
    ax.set_title(f"{len(variants)} variants (grey) and a training clip (red)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _pca_amplitude_ratio(train: list[FloatArray], synth: list[FloatArray]) -> float:
    """Std of the first PCA dimension (fitted on all training frames) after the first second,
    variants over training: below 1, the variants move less than the takes (a damped gait)."""
    from sklearn.decomposition import PCA

    skip = round(DTW_FPS)
    pca = PCA(n_components=1).fit(np.concatenate([t[:, :60] for t in train]))

    def spread(seqs: list[FloatArray]) -> float:
        return float(np.mean([pca.transform(q[skip:, :60])[:, 0].std() for q in seqs]))

    return spread(synth) / spread(train)


def run_synthesis_eval(
    clips: list[Path],
    **kwargs: Any,
) -> dict[str, Any]:
    """Train on ``clips``, synthesise ``variants`` and score them against the baselines.

    Keyword arguments are those of :func:`_run_synthesis_eval`. Runs with one BLAS thread (the
    matrices are small; several threads oversubscribe a shared 2-core machine).

    Returns
    -------
    dict
        The keys of the issue (``variation``, ``variation_training``, ``variation_perlin``,
        ``jerk_ratio``, ``jerk_ratio_perlin``, ``foot_slide_cm_per_s``, ``class_kept``,
        ``min_dtw_to_training``, ``train_s``, ``s_per_synth_second``) and the checks.
    """
    with one_blas_thread():
        return _run_synthesis_eval(clips, **kwargs)


def _run_synthesis_eval(
    clips: list[Path],
    *,
    library: Path,
    labels: Path,
    label_column: str = "label",
    variants: int = 20,
    seconds: float | None = None,
    seed: int = 0,
    out_dir: Path,
    model: MotionSynthesisModel | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """:func:`run_synthesis_eval` (``model``: a fitted model instead of training one)."""

    def say(stage: str, frac: float) -> None:
        if progress is not None:
            progress(stage, frac)

    out_dir.mkdir(parents=True, exist_ok=True)
    train = []
    for path in clips:
        train.append(read_bvh(path))
    say("training", 0.0)
    if model is None:
        model = MotionSynthesisModel(random_state=seed).fit(train, [str(p) for p in clips])
    s = model.structure_
    fps = 1.0 / s.frame_time
    if seconds is None:
        seconds = float(np.mean([c.n_frames for c in train])) / fps
    n_frames = max(4, round(seconds * fps))
    rng = np.random.default_rng(seed)
    model.sample(8, np.random.default_rng(0))  # compile before timing
    synth: list[BvhClip] = []
    rejected, unaccepted = 0, 0
    began = time.perf_counter()
    for i in range(variants):
        clip, n_rejected, accepted = model.sample_checked(n_frames, rng)
        synth.append(clip)
        rejected += n_rejected
        unaccepted += not accepted
        say("sampling", (i + 1) / variants)
    sample_s = time.perf_counter() - began
    var_dir = out_dir / "variants"
    var_dir.mkdir(exist_ok=True)
    for i, clip in enumerate(synth):
        write_bvh(clip, var_dir / f"variant_{i:03d}.bvh")
    perlin_rng = np.random.default_rng(seed + 1)
    perlin = [perlin_variant(train[i % len(train)], perlin_rng) for i in range(variants)]

    say("distances", 0.0)
    seq_train = [dtw_sequence(c) for c in train]
    seq_synth = [dtw_sequence(c) for c in synth]
    seq_perlin = [dtw_sequence(c) for c in perlin]
    v_train = mean_pairwise(seq_train)
    v_synth = mean_pairwise(seq_synth)
    v_perlin = mean_pairwise(seq_perlin)
    to_train = np.stack([dtw_distances(q, seq_train) for q in seq_synth])
    nearest_train = to_train.min(axis=1)

    paths, classes = _library(library, labels, label_column)
    by_name = {p.name: c for p, c in zip(paths, classes, strict=True)}
    train_classes = {by_name[p.name] for p in clips if p.name in by_name}
    if len(train_classes) != 1:
        raise SynthesisError(
            "cannot tell the training clips' class from the labels "
            f"(found {sorted(train_classes) or 'none'})",
            file=labels,
        )
    target = train_classes.pop()
    lib_seqs: list[FloatArray] = []
    lib_classes: list[str] = []
    for p, c in zip(paths, classes, strict=True):
        try:
            lib_seqs.append(motion_sequence(read_normalised(p, mode="clip"), target_fps=DTW_FPS))
            lib_classes.append(c)
        except MotionError:
            continue
    say("class kept", 0.5)
    kept = []
    for q in seq_synth:
        d = dtw_distances(q, lib_seqs)
        kept.append(lib_classes[int(np.argmin(d))] == target)

    cm = s.cm_per_unit
    jerk_train = float(np.mean([jerk(c, cm) for c in train]))
    jerk_synth = float(np.mean([jerk(c, cm) for c in synth]))
    jerk_perlin = float(np.mean([jerk(c, cm) for c in perlin]))
    slide_train = float(np.mean([slide(c, s) for c in train]))
    slide_synth = float(np.mean([slide(c, s) for c in synth]))
    slide_perlin = float(np.mean([slide(c, s) for c in perlin]))
    synth_seconds = variants * n_frames / fps
    result: dict[str, Any] = {
        "training_clips": len(train),
        "class": target,
        "variants": variants,
        "seconds": round(n_frames / fps, 3),
        "seed": seed,
        "variation": v_synth,
        "variation_training": v_train,
        "variation_perlin": v_perlin,
        "jerk_cm_s3": {"variants": jerk_synth, "training": jerk_train, "perlin": jerk_perlin},
        "jerk_ratio": jerk_synth / jerk_train,
        "jerk_ratio_perlin": jerk_perlin / jerk_train,
        "foot_slide_cm_per_s": {
            "variants": slide_synth,
            "training": slide_train,
            "perlin": slide_perlin,
        },
        "class_kept": float(np.mean(kept)),
        "library_clips": len(lib_seqs),
        "min_dtw_to_training": float(nearest_train.min()),
        "mean_nearest_dtw_to_training": float(nearest_train.mean()),
        "copy_threshold": 0.25 * v_train,
        "train_s": model.train_seconds_,
        "s_per_synth_second": sample_s / synth_seconds,
        "acceptance": {
            "speed_range_cm_s": list(model.speed_range_),
            "margin": model.accept_margin,
            "max_retries": model.accept_retries,
            "rejected_draws": rejected,
            "unaccepted_variants": unaccepted,
        },
    }
    result["targets"] = {
        "variation_ge_training": result["variation"] >= v_train,
        "class_kept_ge_0.95": result["class_kept"] >= 0.95,
        "jerk_ratio_le_1.5": result["jerk_ratio"] <= 1.5,
        "foot_slide_within_2cm_s": slide_synth <= slide_train + 2.0,
        "no_copies": result["min_dtw_to_training"] >= 0.25 * v_train,
    }
    # Wall-clock figures move with the machine's load: reported apart from the accuracy
    # targets, and measured against their targets by ``mocap bench synthesis``.
    result["timing_targets"] = timing_targets(result["train_s"], result["s_per_synth_second"])
    result["pca1_std_ratio"] = _pca_amplitude_ratio(seq_train, seq_synth)
    _pca_figure(seq_train[0], seq_synth, out_dir / "pca_variants.png", DTW_FPS)
    for key, value in list(result.items()):
        if isinstance(value, float) and not math.isfinite(value):
            result[key] = None
    say("done", 1.0)
    return result
