"""``mocap eval synthesis``: variation (eq. 4.5), class kept, smoothness, foot sliding, novelty.

Distances are the retrieval baseline's length-normalised DTW (:mod:`indexer.dtw`, squared step
cost) on the common 20-joint skeleton, per-clip normalised with root velocity (63 values a frame),
resampled to 15 fps. Jerk is the mean norm of the third finite difference of every joint's world
position (cm/s³) on the clip's own skeleton. Foot sliding is :func:`footcontact.foot_slide` on the
ankles and toes.
"""

from __future__ import annotations

import csv
import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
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
from worker.synthesis.longloop import (
    long_measures,
    long_targets,
    loop_targets,
    realism_summary,
    seam_measures,
)
from worker.synthesis.model import MotionSynthesisModel, SampleReport
from worker.synthesis.realism import (
    COPY_TOLERANCE,
    copied_stretches,
    median_step,
    root_speed,
    spread_range,
    takes_vs_takes,
    two_sample_accuracy,
    within,
)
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


@functools.lru_cache(maxsize=2)
def _library_sequences(
    paths: tuple[Path, ...], classes: tuple[str, ...]
) -> tuple[list[FloatArray], list[str]]:
    """DTW sequences and classes of the readable library files (cached: the ablations of
    docs/synthesis.md evaluate many models against one library in one process)."""
    lib_seqs: list[FloatArray] = []
    lib_classes: list[str] = []
    for p, c in zip(paths, classes, strict=True):
        try:
            lib_seqs.append(motion_sequence(read_normalised(p, mode="clip"), target_fps=DTW_FPS))
            lib_classes.append(c)
        except MotionError:
            continue
    return lib_seqs, lib_classes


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


def _pca_spreads(train: list[FloatArray], seqs: list[FloatArray]) -> list[float]:
    """Per clip: std of the first PCA dimension (fitted on all training frames) after the
    first second, over the takes' mean of it."""
    from sklearn.decomposition import PCA

    skip = round(DTW_FPS)
    pca = PCA(n_components=1).fit(np.concatenate([t[:, :60] for t in train]))

    def spread(q: FloatArray) -> float:
        return float(pca.transform(q[skip:, :60])[:, 0].std())

    ref = float(np.mean([spread(t) for t in train]))
    return [spread(q) / ref for q in seqs]


def realism_measures(
    train: list[BvhClip],
    synth: list[BvhClip],
    perlin: list[BvhClip],
    seq_train: list[FloatArray],
    seq_synth: list[FloatArray],
    seq_perlin: list[FloatArray],
    s: Structure,
    *,
    random_state: int = 0,
    reference: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The realism measures of issue 16, each per clip and against the takes' own range.

    Parameters
    ----------
    train, synth, perlin : list of BvhClip
        The takes, the variants and the Perlin-perturbed takes.
    seq_train, seq_synth, seq_perlin : list of ndarray of shape (n_k, 63)
        Their 15-fps normalised sequences (:func:`dtw_sequence`).
    s : Structure
        The model's structure (pelvis, feet, up axis, unit).
    random_state : int
        Of the two-sample classifiers.
    reference : dict, optional
        The result of an earlier call on the same takes and Perlin clips: its ``two_sample``
        ``perlin`` and ``takes_vs_takes`` figures are reused (``perlin`` and ``seq_perlin`` are
        then not read).

    Returns
    -------
    dict
        ``root_speed_cm_s`` (per variant, the takes' range, ``share_in_range`` within ±5 %),
        ``pca1_std_ratio``, ``jerk_ratio`` and ``foot_slide_cm_per_s`` (per variant and the takes'
        own range, each clip over the takes' mean), ``longest_copied_stretch`` (15-fps frames;
        variants, takes against the other takes, the tolerance) and ``two_sample`` (classifier
        accuracy of takes against variants, against Perlin and of takes against takes).
    """
    cm = s.cm_per_unit
    speed_t = [root_speed(c, s) for c in train]
    speed_v = [root_speed(c, s) for c in synth]
    pca_t, pca_v = _pca_spreads(seq_train, seq_train), _pca_spreads(seq_train, seq_synth)
    jerk_t, jerk_v = [jerk(c, cm) for c in train], [jerk(c, cm) for c in synth]
    slide_t, slide_v = [slide(c, s) for c in train], [slide(c, s) for c in synth]
    tolerance = COPY_TOLERANCE * median_step(seq_train)
    copy_v, copy_t = copied_stretches(seq_synth, seq_train, tolerance)

    def relative(values: list[float], ref: list[float]) -> list[float]:
        mean = float(np.mean(ref))
        return [v / mean for v in values]

    def block(variants: list[float], takes: list[float]) -> dict[str, Any]:
        return {"variants": variants, "training": spread_range(takes)}

    lo, hi = min(speed_t), max(speed_t)
    if reference is not None:
        perlin_two = reference["two_sample"]["perlin"]
        takes_two = reference["two_sample"]["takes_vs_takes"]
    else:
        perlin_two = two_sample_accuracy(seq_train, seq_perlin, DTW_FPS, random_state=random_state)
        takes_two = takes_vs_takes(seq_train, DTW_FPS, random_state=random_state)
    return {
        "root_speed_cm_s": {
            "variants": speed_v,
            "training": spread_range(speed_t),
            "share_in_range": within(speed_v, lo, hi, 0.05),
        },
        "pca1_std_ratio": block(pca_v, pca_t),
        "jerk_ratio": block(relative(jerk_v, jerk_t), relative(jerk_t, jerk_t)),
        "foot_slide_cm_per_s": block(slide_v, slide_t),
        "longest_copied_stretch": {
            "variants": copy_v,
            "training": spread_range([float(v) for v in copy_t]),
            "max_variants": max(copy_v),
            "tolerance": tolerance,
            "fps": DTW_FPS,
        },
        "two_sample": {
            "variants": two_sample_accuracy(
                seq_train, seq_synth, DTW_FPS, random_state=random_state
            ),
            "perlin": perlin_two,
            "takes_vs_takes": takes_two,
        },
    }


def _realism_figure(realism: dict[str, Any], path: Path) -> None:
    """Per-variant measures (dots) against the takes' range (grey band), and the two-sample
    accuracies."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = ["root_speed_cm_s", "pca1_std_ratio", "jerk_ratio", "foot_slide_cm_per_s"]
    fig, axes = plt.subplots(1, len(keys) + 1, figsize=(15, 3.2))
    for ax, key in zip(axes, keys, strict=False):
        r = realism[key]
        ax.axhspan(r["training"]["min"], r["training"]["max"], color="0.85", label="takes")
        v = np.asarray(r["variants"], dtype=np.float64)
        ax.plot(np.arange(v.size), v, "o", ms=3, color="C0", label="variants")
        ax.set_title(key, fontsize=9)
        ax.set_xlabel("variant")
    axes[0].legend(fontsize=7)
    ts = realism["two_sample"]
    names = ["variants", "perlin", "takes_vs_takes"]
    axes[-1].bar(names, [ts[n]["accuracy"] for n in names], color=["C0", "C1", "0.5"])
    axes[-1].axhline(0.5, color="k", lw=0.8)
    axes[-1].set_ylim(0, 1)
    axes[-1].set_title("two-sample accuracy (0.5: alike)", fontsize=9)
    axes[-1].tick_params(axis="x", labelsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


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
        ``min_dtw_to_training``, ``train_s``, ``s_per_synth_second``) and the checks; with
        ``long_factor`` also ``long``, with ``loop`` also ``loop`` (docs/synthesis.md, "Long
        and looping variants").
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
    params: dict[str, Any] | None = None,
    foot_cleanup: bool = True,
    progress: Progress | None = None,
    long_factor: float | None = None,
    long_variants: int = 5,
    loop: bool = False,
) -> dict[str, Any]:
    """:func:`run_synthesis_eval` (``model``: a fitted model instead of training one;
    ``params``: constructor parameters of :class:`MotionSynthesisModel` to change, for the
    ablations of docs/synthesis.md; ``foot_cleanup``: False to skip the foot clean-up;
    ``long_factor``: also ``long``, ``long_variants`` variants of that many times the takes'
    mean length (:func:`_long_eval`); ``loop``: also ``loop``, ``variants`` looping variants
    of about the evaluation's length (:func:`_loop_eval`))."""

    def say(stage: str, frac: float) -> None:
        if progress is not None:
            progress(stage, frac)

    out_dir.mkdir(parents=True, exist_ok=True)
    train = []
    for path in clips:
        train.append(read_bvh(path))
    say("training", 0.0)
    if model is None:
        model = MotionSynthesisModel(random_state=seed, **(params or {}))
        model.fit(train, [str(p) for p in clips])
    elif params:
        model.set_params(**params)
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
        clip, n_rejected, accepted = model.sample_checked(n_frames, rng, foot_cleanup=foot_cleanup)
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
    lib_seqs, lib_classes = _library_sequences(tuple(paths), tuple(classes))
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
            # the takes' smallest and largest pose amplitude, cm (None: a bundle without them)
            "amplitude_range_cm": (
                list(model.amplitude_range_) if model.amplitude_range_ is not None else None
            ),
            "amplitude_margin": model.accept_amplitude_margin,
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
    say("realism", 0.0)
    result["realism"] = realism_measures(
        train, synth, perlin, seq_train, seq_synth, seq_perlin, s, random_state=seed
    )
    _realism_figure(result["realism"], out_dir / "realism.png")
    result["realism_targets"] = realism_targets(result)
    others = _Reference(train, seq_train, v_train, lib_seqs, lib_classes, target, result["realism"])
    if long_factor is not None:
        say("long variants", 0.0)
        n_long = round(long_factor * float(np.mean([c.n_frames for c in train])))
        result["long"] = _long_eval(
            model, others, n_long, long_variants, seed, foot_cleanup, out_dir / "long"
        )
        result["long"]["factor"] = long_factor
        _long_pace_figure(result["long"], out_dir / "long_pace.png")
    if loop:
        say("looping variants", 0.0)
        result["loop"] = _loop_eval(model, others, n_frames, variants, seed, out_dir / "loop")
    say("done", 1.0)
    out: dict[str, Any] = _finite(result)
    return out


@dataclass(frozen=True)
class _Reference:
    """What further variant sets (long, looping) are measured against: the takes, their
    sequences and variation, the library's sequences and classes, the takes' class, and the
    main set's realism measures (for the takes' and Perlin's two-sample figures)."""

    train: list[BvhClip]
    seq_train: list[FloatArray]
    variation_training: float
    lib_seqs: list[FloatArray]
    lib_classes: list[str]
    target: str
    realism: dict[str, Any]


def _set_measures(
    ref: _Reference, clips: list[BvhClip], s: Structure, random_state: int
) -> dict[str, Any]:
    """Variation, class kept and the realism measures of a set of variants against the takes.

    Returns
    -------
    dict
        ``variation`` (None for one variant), ``variation_training``, ``class_kept``,
        ``realism`` (:func:`realism_measures`) and ``summary``
        (:func:`~worker.synthesis.longloop.realism_summary`).
    """
    seqs = [dtw_sequence(c) for c in clips]
    kept = [
        ref.lib_classes[int(np.argmin(dtw_distances(q, ref.lib_seqs)))] == ref.target for q in seqs
    ]
    realism = realism_measures(
        ref.train,
        clips,
        [],
        ref.seq_train,
        seqs,
        [],
        s,
        random_state=random_state,
        reference=ref.realism,
    )
    return {
        "variation": mean_pairwise(seqs) if len(seqs) > 1 else float("nan"),
        "variation_training": ref.variation_training,
        "class_kept": float(np.mean(kept)),
        "realism": realism,
        "summary": realism_summary(realism),
    }


def _sample_reports(
    model: MotionSynthesisModel,
    n_frames: int,
    count: int,
    rng: np.random.Generator,
    out_dir: Path,
    **kwargs: Any,
) -> tuple[list[SampleReport], float]:
    """``count`` variants of ``n_frames`` (written to ``out_dir``) and the sampling time per
    synthesised second."""
    out_dir.mkdir(parents=True, exist_ok=True)
    began = time.perf_counter()
    reports = [model.sample_report(n_frames, rng, **kwargs) for _ in range(count)]
    per_second = (time.perf_counter() - began) / (count * n_frames * model.structure_.frame_time)
    for i, r in enumerate(reports):
        write_bvh(r.clip, out_dir / f"variant_{i:03d}.bvh")
    return reports, per_second


def _long_eval(
    model: MotionSynthesisModel,
    ref: _Reference,
    n_frames: int,
    count: int,
    seed: int,
    foot_cleanup: bool,
    out_dir: Path,
) -> dict[str, Any]:
    """Long variants (``n_frames`` each): :func:`~worker.synthesis.longloop.long_measures`,
    :func:`_set_measures` and :func:`~worker.synthesis.longloop.long_targets`."""
    s = model.structure_
    rng = np.random.default_rng([seed, 1])
    reports, per_second = _sample_reports(
        model, n_frames, count, rng, out_dir, foot_cleanup=foot_cleanup
    )
    out = long_measures(ref.train, reports, s)
    out.update(_set_measures(ref, [r.clip for r in reports], s, seed))
    out["s_per_synth_second"] = per_second
    out["targets"] = long_targets(out)
    return out


def _loop_eval(
    model: MotionSynthesisModel,
    ref: _Reference,
    n_frames: int,
    count: int,
    seed: int,
    out_dir: Path,
) -> dict[str, Any]:
    """Looping variants of about ``n_frames`` (:meth:`MotionSynthesisModel.loop_frames`: a
    whole number of cycles at the takes' mean tempo): ``seam``
    (:func:`~worker.synthesis.longloop.seam_measures`), :func:`_set_measures` and
    :func:`~worker.synthesis.longloop.loop_targets`."""
    s = model.structure_
    n_frames = model.loop_frames(n_frames)
    rng = np.random.default_rng([seed, 2])
    reports, per_second = _sample_reports(model, n_frames, count, rng, out_dir, loop=True)
    clips = [r.clip for r in reports]
    out: dict[str, Any] = {
        "variants": count,
        "frames": n_frames,
        "seconds": n_frames * s.frame_time,
        "seam": seam_measures(ref.train, clips, s),
        "rejected_draws": sum(r.rejected for r in reports),
        "unaccepted_variants": sum(not r.accepted for r in reports),
    }
    out.update(_set_measures(ref, clips, s, seed))
    out["s_per_synth_second"] = per_second
    out["targets"] = loop_targets(out["seam"], out)
    return out


def _long_pace_figure(long: dict[str, Any], path: Path) -> None:
    """Pace per tenth of every long variant (grey; their mean in blue) against the takes'
    range of mean speeds ±5 % (band)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pace = long["pace_cm_s"]
    lo, hi = pace["training"]["min"], pace["training"]["max"]
    parts = np.arange(1, long["parts"] + 1)
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.axhspan(0.95 * lo, 1.05 * hi, color="0.92", label="takes' range ±5 %")
    ax.axhspan(lo, hi, color="0.8", label="takes' range")
    for v in pace["variants"]:
        ax.plot(parts, v, color="0.5", lw=0.8)
    ax.plot(parts, [b["mean"] for b in pace["by_part"]], "o-", color="C0", label="mean")
    ax.set_xlabel(f"tenth of the variant ({long['seconds']:.0f} s)")
    ax.set_ylabel("mean pelvis speed (cm/s)")
    ax.set_title(f"{long['variants']} variants of {long['factor']:g}× the takes' mean length")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def realism_targets(result: dict[str, Any]) -> dict[str, bool]:
    """Issue 16's targets, each against the takes' figure of the same run."""
    r = result["realism"]
    slide_ = result["foot_slide_cm_per_s"]
    copies = r["longest_copied_stretch"]
    return {
        "speed_all_in_range_5pc": r["root_speed_cm_s"]["share_in_range"] == 1.0,
        "pca1_std_ratio_ge_0.95": result["pca1_std_ratio"] >= 0.95,
        "jerk_ratio_0.85_1.15": 0.85 <= result["jerk_ratio"] <= 1.15,
        "foot_slide_le_training": slide_["variants"] <= slide_["training"],
        "variation_ge_1.2x_training": result["variation"] >= 1.2 * result["variation_training"],
        "copied_le_takes_longest": copies["max_variants"] <= copies["training"]["max"],
        "class_kept_1": result["class_kept"] == 1.0,
        "two_sample_le_0.65": bool(r["two_sample"]["variants"]["accuracy"] <= 0.65),
    }


def _finite(value: Any) -> Any:
    """``value`` with every non-finite float (nested too) replaced by None (valid JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, np.integer | np.floating):
        return _finite(value.item())
    return value
