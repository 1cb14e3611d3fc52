"""What tells the variants from the takes: the two-sample test's evidence, feature by feature.

``python -m worker.synthesis.diagnose CLIPS... --model M.npz [--variants 20] [--seed S]`` samples
variants of the takes' mean length (with and without the foot clean-up) and prints one JSON
object: per summary feature of the two-sample test's 1-s windows (each coordinate's mean, spread,
mean absolute velocity and velocity spread over the window), the area under the ROC curve of
takes against variants, the most telling first; per named coordinate the velocity spread of the
variants over the takes' (raw and cleaned); and the power spectrum of a few coordinates' motion
(4.3-s Hann windows at 15 fps), takes beside variants. The ablation (``ablation.py``) says how
far each measure is from the takes'; this says *where* the difference lives (issue 16:
docs/synthesis.md, "Fixes and findings, 22 Dec 2026 (third session)").
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocap_common.threads import one_blas_thread
from motion import skeleton
from motion.errors import MotionError
from motion.formats.bvh import read_bvh
from worker.synthesis.evaluation import DTW_FPS, _pca_spreads, dtw_sequence
from worker.synthesis.model import MotionSynthesisModel
from worker.synthesis.realism import WINDOW_S

FloatArray = NDArray[np.float64]

STATS = ("mean", "std", "absvel", "velstd")
"""The per-window summaries of each coordinate."""

SPECTRUM_WINDOW = 64
"""Frames per spectrum window at 15 fps (4.3 s, 0.23 Hz resolution)."""


def coordinate_names() -> list[str]:
    """Names of the 63 columns of the evaluation's frame vectors (20 joints, root velocity)."""
    names = [f"{j}.{a}" for j in skeleton.JOINTS for a in "xyz"]
    return names + [f"root_velocity.{a}" for a in "xyz"]


def window_summaries(seq: FloatArray, fps: float = DTW_FPS) -> FloatArray:
    """Per 1-s half-overlapping window: each coordinate's mean, std, mean |velocity| and
    velocity std. Shape (n_windows, 4 · d)."""
    w = max(2, round(WINDOW_S * fps))
    vel = np.diff(seq, axis=0) * fps
    pose = seq[1:]
    rows = []
    for b in range(0, pose.shape[0] - w + 1, max(1, w // 2)):
        p, v = pose[b : b + w], vel[b : b + w]
        rows.append(np.concatenate([p.mean(0), p.std(0), np.abs(v).mean(0), v.std(0)]))
    return np.asarray(rows).reshape(-1, 4 * seq.shape[1])


def telling_features(
    takes: Sequence[FloatArray], variants: Sequence[FloatArray], top: int = 15
) -> list[dict[str, Any]]:
    """The window summaries whose ROC AUC (takes 0, variants 1) is furthest from 0.5."""
    from sklearn.metrics import roc_auc_score

    xt = np.concatenate([window_summaries(s) for s in takes])
    xv = np.concatenate([window_summaries(s) for s in variants])
    x = np.concatenate([xt, xv])
    y = np.r_[np.zeros(len(xt)), np.ones(len(xv))]
    names = [f"{stat}:{c}" for stat in STATS for c in coordinate_names()[: x.shape[1] // 4]]
    auc = np.array([roc_auc_score(y, x[:, i]) for i in range(x.shape[1])])
    order = np.argsort(-np.abs(auc - 0.5))[:top]
    return [
        {
            "feature": names[i],
            "auc": round(float(auc[i]), 3),
            "takes": round(float(xt[:, i].mean()), 3),
            "variants": round(float(xv[:, i].mean()), 3),
        }
        for i in order
    ]


def velocity_spread(seqs: Sequence[FloatArray], fps: float = DTW_FPS) -> FloatArray:
    """Std of every coordinate's velocity over all frames of ``seqs``. Shape (d,)."""
    out: FloatArray = np.concatenate([np.diff(s, axis=0) * fps for s in seqs]).std(axis=0)
    return out


def spectrum(seqs: Sequence[FloatArray], column: int) -> FloatArray:
    """Mean power spectrum of one coordinate (mean removed per window). Shape (33,)."""
    n = SPECTRUM_WINDOW
    taper = np.hanning(n)
    powers = []
    for s in seqs:
        x = s[:, column]
        for b in range(0, x.size - n + 1, n // 4):
            seg = (x[b : b + n] - x[b : b + n].mean()) * taper
            powers.append(np.abs(np.fft.rfft(seg)) ** 2)
    if not powers:
        return np.full(n // 2 + 1, np.nan)
    mean: FloatArray = np.mean(powers, axis=0)
    return mean


def amplitude_by_part(
    takes: Sequence[FloatArray], seqs: Sequence[FloatArray], parts: int = 10
) -> list[list[float]]:
    """Per sequence, the spread of the first principal component of the pose (the 60 joint
    coordinates, fitted on all the takes' frames) within each of ``parts`` equal parts of it
    after its first second, over the takes' mean spread (each take after its first second):
    the evaluation's ``pca1_std_ratio`` part by part. Shape (len(seqs), parts)."""
    from sklearn.decomposition import PCA

    skip = round(DTW_FPS)
    pca = PCA(n_components=1).fit(np.concatenate([t[:, :60] for t in takes]))
    ref = float(np.mean([pca.transform(t[skip:, :60])[:, 0].std() for t in takes]))
    out = []
    for q in seqs:
        z = pca.transform(q[skip:, :60])[:, 0]
        if z.size < 2 * parts:
            raise ValueError(f"a sequence of {q.shape[0]} frames is too short for {parts} parts")
        out.append([float(z[idx].std()) / ref for idx in np.array_split(np.arange(z.size), parts)])
    return out


SPECTRA = ("HipLeft.y", "Spine.x", "KneeLeft.y", "HandLeft.x")
"""Coordinates whose spectra are reported: the pelvis's roll (a hip's height relative to the
pelvis centre), the trunk's sway, a knee, a hand."""


def diagnose(
    takes: Sequence[Any],
    model: MotionSynthesisModel,
    *,
    variants: int = 20,
    seed: int = 0,
    long_factor: float = 0.0,
    long_variants: int = 3,
) -> dict[str, Any]:
    """The report described in the module docstring, for BVH takes and a fitted model
    (``long_factor`` > 0: also the amplitude per tenth of ``long_variants`` long variants)."""
    n_frames = max(8, round(float(np.mean([c.n_frames for c in takes]))))
    seq_takes = [dtw_sequence(c) for c in takes]
    sampled: dict[str, list[FloatArray]] = {}
    for name, cleanup in (("cleaned", True), ("raw", False)):
        rng = np.random.default_rng(seed)
        sampled[name] = [
            dtw_sequence(model.sample(n_frames, rng, foot_cleanup=cleanup)) for _ in range(variants)
        ]
    names = coordinate_names()
    ref = velocity_spread(seq_takes)
    ratio = {k: velocity_spread(v) / np.maximum(ref, 1e-9) for k, v in sampled.items()}
    freqs = np.fft.rfftfreq(SPECTRUM_WINDOW, 1.0 / DTW_FPS)
    spectra = {}
    for coord in SPECTRA:
        col = names.index(coord)
        spectra[coord] = {
            "hz": [round(float(f), 2) for f in freqs],
            "takes": [round(float(p), 2) for p in spectrum(seq_takes, col)],
            **{k: [round(float(p), 2) for p in spectrum(v, col)] for k, v in sampled.items()},
        }
    amplitude: dict[str, Any] = {
        k: round(float(np.mean(_pca_spreads(seq_takes, v))), 3) for k, v in sampled.items()
    }
    if long_factor > 0:
        rng = np.random.default_rng(seed)
        n_long = max(8, round(long_factor * n_frames))
        seqs = [dtw_sequence(model.sample(n_long, rng)) for _ in range(long_variants)]
        parts = np.asarray(amplitude_by_part(seq_takes, seqs))
        amplitude["long"] = {
            "factor": long_factor,
            "variants": long_variants,
            "by_tenth": [round(float(a), 3) for a in parts.mean(0)],
            "per_variant": [[round(float(a), 3) for a in row] for row in parts],
        }
    return {
        "variants": variants,
        "seed": seed,
        "frames": n_frames,
        "amplitude": amplitude,
        "telling_features": telling_features(seq_takes, sampled["cleaned"]),
        "velocity_spread_over_takes": {
            coord: {k: round(float(r[names.index(coord)]), 3) for k, r in ratio.items()}
            for coord in (*SPECTRA, "KneeLeft.z", "AnkleLeft.y", "root_velocity.y")
        },
        "spectra": spectra,
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m worker.synthesis.diagnose")
    parser.add_argument("clips", nargs="+", type=Path, help="the training takes (BVH)")
    parser.add_argument("--model", type=Path, required=True, help="a model trained on them")
    parser.add_argument("--variants", type=int, default=20, choices=range(2, 201), metavar="N")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--long-factor", type=float, default=0.0, help="also long variants of K × the takes"
    )
    parser.add_argument("--long-variants", type=int, default=3, choices=range(1, 51), metavar="N")
    args = parser.parse_args(argv)
    try:
        takes = [read_bvh(p) for p in args.clips]
        model = MotionSynthesisModel.load(args.model)
    except MotionError as exc:  # a reader's error names the file and line; ModelFileError too
        print(f"error: {exc}", file=sys.stderr)
        return 2
    with one_blas_thread():
        report = diagnose(
            takes,
            model,
            variants=args.variants,
            seed=args.seed,
            long_factor=args.long_factor,
            long_variants=args.long_variants,
        )
    print(json.dumps(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
