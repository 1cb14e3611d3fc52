"""``mocap bench synthesis``: training time and sampling time per synthesised second (medians),
beside baselines measured in the same process:

- the exact SLFM against the VFE (inducing-point) SLFM on one real conditional (the left hip's
  ``t > 3`` model, the same 300 rows for both, held-out rows scored): fit time and held-out log
  predictive density per row;
- one objective-and-gradient evaluation, exact and VFE, at several training-set sizes (the
  measurement behind ``exact_max``);
- the thesis's figure (0.14–0.17 s per synthesised second on a 2008 desktop) as a reference.

``mocap bench synthesis --against DIR`` (:func:`bench_against`) instead scores a folder of
another system's BVH variants with the realism measures of ``mocap eval synthesis``, beside as
many of our variants of the same lengths, against the same takes, in one process.

Everything runs with one BLAS thread (see :meth:`MotionSynthesisModel.fit`).
"""

from __future__ import annotations

import math
import os
import time
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from mocap_common.threads import one_blas_thread
from motion.clip import BvhClip
from motion.errors import MotionError
from motion.formats.bvh import read_bvh
from worker.synthesis.errors import SynthesisError
from worker.synthesis.model import MotionSynthesisModel
from worker.synthesis.representation import check_training_clips
from worker.synthesis.slfm import SLFM, FloatArray, exact_objective, vfe_objective

THESIS_S_PER_SYNTH_SECOND = (0.14, 0.17)
TRAIN_S_TARGET = 60.0
S_PER_SYNTH_SECOND_TARGET = 0.02


def timing_targets(train_s: float, s_per_synth_second: float) -> dict[str, bool]:
    """The issue's speed targets, met or not (wall-clock: they move with the machine's load)."""
    return {
        "train_le_60s": train_s <= TRAIN_S_TARGET,
        "sampling_le_0.02": s_per_synth_second <= S_PER_SYNTH_SECOND_TARGET,
    }


def _median_time(fn: Any, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        fn()
        times.append(time.perf_counter() - began)
    return float(np.median(times))


def crossover(
    sizes: tuple[int, ...] = (50, 100, 150, 200, 300, 400),
    *,
    n_in: int = 30,
    n_inducing: int = 60,
    repeats: int = 3,
) -> list[dict[str, float]]:
    """Seconds per objective+gradient, exact and VFE, at several training-set sizes."""
    rng = np.random.default_rng(0)
    rows = []
    for n in sizes:
        X = rng.normal(size=(n, n_in))
        Y = np.sin(X[:, :3]) + 0.1 * rng.normal(size=(n, 3))
        params = SLFM()._initial(X, Y)
        Z = X[: min(n_inducing, n)]
        rows.append(
            {
                "n": n,
                "exact_s": _median_time(partial(exact_objective, params, X, Y), repeats),
                "vfe_s": _median_time(partial(vfe_objective, params, X, Y, Z), repeats),
            }
        )
    return rows


def _log_density(model: SLFM, X: FloatArray, Y: FloatArray) -> float:
    """Mean log predictive density of the rows of ``Y`` (nats per row)."""
    mean, cov = model.predict(X, return_cov=True)
    assert isinstance(cov, np.ndarray)
    total = 0.0
    for i in range(Y.shape[0]):
        chol = np.linalg.cholesky(cov[i])
        z = np.linalg.solve(chol, Y[i] - mean[i])
        total += -0.5 * float(z @ z) - float(np.log(np.diag(chol)).sum())
        total -= 0.5 * Y.shape[1] * math.log(2 * math.pi)
    return float(total / Y.shape[0])


def exact_vs_vfe(
    model: MotionSynthesisModel, clips: list[Any], names: list[str], *, rows: int = 300
) -> dict[str, Any]:
    """Exact and VFE SLFM on the same ``rows`` rows of one real conditional, scored held out."""
    s, units, _, starts, frames = model.training_frames(clips, names)
    hip = s.joints[int(s.legs[0, 0])].name
    unit = next(u for u in units if u.name == hip)
    X, Y = model.conditional_rows(frames, starts, unit, 4)
    order = np.random.default_rng(0).permutation(X.shape[0])
    train, test = order[:rows], order[rows : 2 * rows]
    out: dict[str, Any] = {"unit": f"{hip}/4", "train_rows": int(train.size)}
    out["test_rows"] = int(test.size)
    out["inputs"] = int(X.shape[1])
    for name, slfm in (
        ("exact", SLFM(exact_max=10**9, max_iter=model.max_iter)),
        (
            "vfe",
            SLFM(
                exact_max=0,
                n_inducing=model.n_inducing,
                max_opt_rows=None,
                max_iter=model.max_iter,
            ),
        ),
    ):
        slfm.min_inv_lengthscale = model.min_inv_lengthscale
        began = time.perf_counter()
        slfm.fit(X[train], Y[train])
        fit_s = time.perf_counter() - began
        out[name] = {
            "fit_s": fit_s,
            "heldout_log_density_per_row": _log_density(slfm, X[test], Y[test]),
            "train_objective": slfm.log_marginal_likelihood_,
        }
    out["vfe_speedup"] = out["exact"]["fit_s"] / out["vfe"]["fit_s"]
    return out


def bench(
    clips: list[Path], *, seconds: float = 10.0, repeats: int = 5, train_repeats: int = 3
) -> dict[str, Any]:
    """Train ``train_repeats`` times on ``clips`` and time ``repeats`` variants of ``seconds``;
    report the medians, the baselines and the machine."""
    read = [read_bvh(p) for p in clips]
    names = [str(p) for p in clips]
    load_before = os.getloadavg()
    with one_blas_thread():
        train_times = []
        model = MotionSynthesisModel()
        for _ in range(train_repeats):
            began = time.perf_counter()
            model = MotionSynthesisModel().fit(read, names)
            train_times.append(time.perf_counter() - began)
        n_frames = round(seconds / model.structure_.frame_time)
        model.sample(8, np.random.default_rng(0))  # compile
        per = []
        for k in range(repeats):
            t0 = time.perf_counter()
            model.sample(n_frames, np.random.default_rng(k))
            per.append((time.perf_counter() - t0) / (n_frames * model.structure_.frame_time))
        baseline = exact_vs_vfe(model, read, names)
        cross = crossover()
    return {
        "cores": os.cpu_count(),
        "load_average_1_5_15_before": [round(v, 2) for v in load_before],
        "load_average_1_5_15_after": [round(v, 2) for v in os.getloadavg()],
        "blas_threads": 1,
        "training_clips": len(read),
        "training_frames": model.n_training_frames_,
        "train_s": float(np.median(train_times)),
        "train_s_runs": [round(t, 2) for t in train_times],
        "s_per_synth_second": float(np.median(per)),
        "s_per_synth_second_max": float(np.max(per)),
        "variant_seconds": seconds,
        "sample_repeats": repeats,
        "thesis_s_per_synth_second": list(THESIS_S_PER_SYNTH_SECOND),
        "speedup_over_thesis": THESIS_S_PER_SYNTH_SECOND[0] / float(np.median(per)),
        "baseline_exact_vs_vfe": baseline,
        "exact_vs_vfe_objective_s": cross,
        "exact_max": model.exact_max,
        "n_inducing": model.n_inducing,
        "max_opt_rows": model.max_opt_rows,
        "targets": timing_targets(float(np.median(train_times)), float(np.median(per))),
    }


def read_variants(folder: Path, takes: list[BvhClip], take_name: str) -> list[tuple[Path, BvhClip]]:
    """The BVH files of ``folder`` (sorted by name), each checked to be on the takes' skeleton.

    Raises
    ------
    SynthesisError
        No folder, no BVH file in it, or a file that cannot be read (its reader's error, with
        the file), is shorter than 8 frames or on another skeleton (joint names, hierarchy,
        channels, frame time or bone lengths beyond 5 %; ``SkeletonMismatch``, naming it).
    """
    if not folder.is_dir():
        raise SynthesisError("not a folder of BVH variants", file=folder)
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".bvh" and p.is_file())
    if not paths:
        raise SynthesisError("no .bvh file in the folder", file=folder)
    out = []
    for path in paths:
        try:
            clip = read_bvh(path)
        except MotionError as exc:
            if str(path) in str(exc) or path.name in str(exc):
                raise
            raise SynthesisError(f"cannot read the variant ({exc})", file=path) from exc
        check_training_clips([takes[0], clip], [take_name, str(path)])
        out.append((path, clip))
    return out


def _scored(
    clips: list[BvhClip],
    ref: dict[str, Any],
    model: MotionSynthesisModel,
    seed: int,
    realism: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Variation and the realism measures (unless given) of one side, and its targets."""
    from worker.synthesis.evaluation import dtw_sequence, mean_pairwise, realism_measures
    from worker.synthesis.longloop import realism_summary

    seqs = [dtw_sequence(c) for c in clips]
    if realism is None:
        realism = realism_measures(
            ref["train"], clips, [], ref["seq_train"], seqs, [], model.structure_,
            random_state=seed, reference=ref["realism"],
        )  # fmt: skip
    summary = realism_summary(realism)
    variation = mean_pairwise(seqs) if len(seqs) > 1 else float("nan")
    slide, copied = summary["foot_slide_cm_per_s"], summary["copied"]
    two = summary["two_sample"]["variants"]
    return {
        "variants": len(clips),
        "seconds": [round(c.n_frames / c.fps, 3) for c in clips],
        "variation": variation,
        "summary": summary,
        "realism": realism,
        "targets": {
            "speed_all_in_range_5pc": summary["share_in_range"] == 1.0,
            "pca1_std_ratio_ge_0.95": summary["pca1_std_ratio"] >= 0.95,
            "jerk_ratio_0.85_1.15": 0.85 <= summary["jerk_ratio"] <= 1.15,
            "foot_slide_le_training": slide["variants"] <= slide["training"],
            "variation_ge_1.2x_training": bool(variation >= 1.2 * ref["variation_training"]),
            "copied_le_takes_longest": copied["variants"] <= copied["takes"],
            "two_sample_le_0.65": two is not None and bool(two <= 0.65),
        },
    }


def bench_against(
    clips: list[Path],
    against: Path,
    *,
    seed: int = 0,
    params: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Score another system's variants (``against``, a folder of BVH files on the takes'
    skeleton) and ours, as many and of the same lengths, against the takes ``clips``.

    Both sides get the realism measures of ``mocap eval synthesis``
    (:func:`~worker.synthesis.evaluation.realism_measures`; the Perlin and takes-against-takes
    two-sample figures are computed once and shared), the variation (eq. 4.5) and issue 16's
    targets that need no labels; ours also the training time and the sampling time per
    synthesised second (this process, one BLAS thread).

    Parameters
    ----------
    clips : list of Path
        The training takes.
    against : Path
        The other system's variants.
    seed : int
        Of our model, our variants, the Perlin reference and the classifiers.
    params : dict, optional
        Constructor parameters of :class:`MotionSynthesisModel`.

    Returns
    -------
    dict
        ``against``, ``training`` (``clips``, ``variation``, ``two_sample_takes_vs_takes``,
        ``two_sample_perlin``), ``ours`` and ``theirs`` (each ``variants``, ``seconds``,
        ``variation``, ``summary``, ``realism``, ``targets``; ``ours`` also ``train_s`` and
        ``s_per_synth_second``), the machine's load average before and after.
    """
    from worker.synthesis.baselines import perlin_variant
    from worker.synthesis.evaluation import (
        _finite,
        dtw_sequence,
        mean_pairwise,
        realism_measures,
    )

    load_before = os.getloadavg()
    takes = [read_bvh(p) for p in clips]
    theirs = read_variants(against, takes, str(clips[0]))
    with one_blas_thread():
        began = time.perf_counter()
        model = MotionSynthesisModel(**{"random_state": seed, **(params or {})})
        model.fit(takes, [str(p) for p in clips])
        train_s = time.perf_counter() - began
        model.sample(8, np.random.default_rng(0))  # compile before timing
        rng = np.random.default_rng(seed)
        frame_time = model.structure_.frame_time
        lengths = [max(4, round(c.n_frames / c.fps / frame_time)) for _, c in theirs]
        began = time.perf_counter()
        ours = [model.sample(n, rng) for n in lengths]
        per_second = (time.perf_counter() - began) / (sum(lengths) * frame_time)
        perlin_rng = np.random.default_rng(seed + 1)
        perlin = [perlin_variant(takes[i % len(takes)], perlin_rng) for i in range(len(theirs))]
        seq_train = [dtw_sequence(c) for c in takes]
        first = realism_measures(  # ours, with the takes' and Perlin's figures for both
            takes, ours, perlin, seq_train, [dtw_sequence(c) for c in ours],
            [dtw_sequence(c) for c in perlin], model.structure_, random_state=seed,
        )  # fmt: skip
        ref = {
            "train": takes,
            "seq_train": seq_train,
            "realism": first,
            "variation_training": mean_pairwise(seq_train),
        }
        scored_ours = _scored(ours, ref, model, seed, first)
        scored_theirs = _scored([c for _, c in theirs], ref, model, seed)
    scored_ours.update(train_s=train_s, s_per_synth_second=per_second)
    scored_ours["targets"]["sampling_le_0.02"] = per_second <= S_PER_SYNTH_SECOND_TARGET
    scored_theirs["files"] = [p.name for p, _ in theirs]
    out: dict[str, Any] = _finite(
        {
            "against": str(against),
            "seed": seed,
            "training": {
                "clips": len(takes),
                "variation": ref["variation_training"],
                "two_sample_takes_vs_takes": first["two_sample"]["takes_vs_takes"],
                "two_sample_perlin": first["two_sample"]["perlin"],
            },
            "ours": scored_ours,
            "theirs": scored_theirs,
            "cores": os.cpu_count(),
            "load_average_1_5_15_before": [round(v, 2) for v in load_before],
            "load_average_1_5_15_after": [round(v, 2) for v in os.getloadavg()],
        }
    )
    return out
