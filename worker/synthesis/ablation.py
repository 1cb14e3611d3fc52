"""Where the energy goes: the synthesis model with one part at a time switched off or replaced.

``python -m worker.synthesis.ablation CLIPS... --seed S --out DIR`` trains the model once (or
loads it from ``DIR/model.npz``), then samples the same number of variants under every sampling
configuration of :data:`CONFIGS` from the same seed and writes one JSON line per configuration:
the realism measures that need no library (per-variant mean root speed against the takes'
range, ``pca1_std_ratio``, jerk ratio, foot sliding), the root speed of the sampled root before
the foot clean-up, the acceptance test's redraws and the posterior shrinkage of the ``t > 3``
conditionals (:func:`shrinkage`). The full evaluation of one configuration is
``mocap eval synthesis ... --param NAME=VALUE``.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mocap_common.threads import one_blas_thread
from motion.clip import BvhClip
from motion.formats.bvh import read_bvh
from worker.synthesis.errors import ModelFileError
from worker.synthesis.evaluation import _pca_spreads, dtw_sequence, jerk, slide
from worker.synthesis.model import MotionSynthesisModel
from worker.synthesis.realism import root_speed, within

BEFORE: dict[str, Any] = {
    "smooth_frames": 2.0,
    "noise_frames": 0.0,
    "accept_pace_margin": -1.0,
    "foot_pace_s": 0.0,
    "foot_smooth_frames": 0.0,
    "foot_ik": False,
    "foot_ik_smooth_frames": 0.0,
}
"""The sampling parameters before issue 16 (white noise blended with σ 2 frames, window-speed
acceptance only, root anchoring alone); every ``before:`` configuration starts from them."""

CONFIGS: dict[str, dict[str, Any]] = {
    "before: defaults": BEFORE,
    "before: no foot clean-up": {**BEFORE, "foot_cleanup": False},
    "before: no acceptance test": {**BEFORE, "accept_retries": 0},
    "before: posterior function draws (function_scale=1)": {**BEFORE, "function_scale": 1.0},
    "before: no blending (smooth_frames=0)": {**BEFORE, "smooth_frames": 0.0},
    "after: defaults": {},
    "after: no foot clean-up": {"foot_cleanup": False},
    "after: no pace acceptance": {"accept_pace_margin": -1.0},
    "after: white noise blended (noise_frames=0, smooth_frames=2)": {
        "noise_frames": 0.0,
        "smooth_frames": 2.0,
    },
    "after: anchoring only (no pace gain, no smoothing, no IK)": {
        "foot_pace_s": 0.0,
        "foot_smooth_frames": 0.0,
        "foot_ik": False,
    },
}


def shrinkage(model: MotionSynthesisModel, clips: Sequence[BvhClip]) -> dict[str, float]:
    """How far the ``t > 3`` posterior mean functions shrink towards the mean, one step ahead.

    For every unit, the standard deviation of the posterior mean on its own training inputs over
    the standard deviation of its training outputs, per output, averaged (1: no shrinkage).
    """
    _, _, _, starts, frames = model.training_frames(clips)
    ratios: dict[str, list[float]] = {"joints": [], "root_pose": [], "root_motion": []}
    for unit in model.units_:
        x, y = model.conditional_rows(frames, starts, unit, 4)
        pred = np.asarray(model.models_[f"{unit.name}/4"].predict(x))
        sd = y.std(0)
        keep = sd > 1e-9
        r = float(np.mean(pred.std(0)[keep] / sd[keep])) if keep.any() else 1.0
        key = unit.name if unit.name in ratios else "joints"
        ratios[key].append(r)
    return {k: float(np.mean(v)) for k, v in ratios.items()}


def measure(
    model: MotionSynthesisModel,
    train: Sequence[BvhClip],
    *,
    variants: int,
    seed: int,
    config: dict[str, Any],
) -> dict[str, Any]:
    """Sample ``variants`` under ``config`` (model parameters and ``foot_cleanup``), measure."""
    s = model.structure_
    cfg = dict(config)
    foot_cleanup = bool(cfg.pop("foot_cleanup", True))
    saved = {k: getattr(model, k) for k in cfg}
    learned = (model.noise_frames_, model.smooth_frames_)
    model.set_params(**cfg)
    try:
        fps = 1.0 / s.frame_time
        n_frames = round(float(np.mean([c.n_frames for c in train])))
        rng = np.random.default_rng(seed)
        synth, rejected, unaccepted = [], 0, 0
        began = time.perf_counter()
        for _ in range(variants):
            clip, n_rej, ok = model.sample_checked(n_frames, rng, foot_cleanup=foot_cleanup)
            synth.append(clip)
            rejected += n_rej
            unaccepted += not ok
        sample_s = time.perf_counter() - began
    finally:
        model.set_params(**saved)
        model.noise_frames_, model.smooth_frames_ = learned
    cm = s.cm_per_unit
    speed_t = [root_speed(c, s) for c in train]
    speed_v = [root_speed(c, s) for c in synth]
    seq_t = [dtw_sequence(c) for c in train]
    seq_v = [dtw_sequence(c) for c in synth]
    jt = float(np.mean([jerk(c, cm) for c in train]))
    return {
        "speed_takes": [min(speed_t), max(speed_t)],
        "speed_variants": [min(speed_v), float(np.median(speed_v)), max(speed_v)],
        "speed_share_in_range": within(speed_v, min(speed_t), max(speed_t), 0.05),
        "pca1_std_ratio": float(np.mean(_pca_spreads(seq_t, seq_v))),
        "jerk_ratio": float(np.mean([jerk(c, cm) for c in synth])) / jt,
        "foot_slide": [
            float(np.mean([slide(c, s) for c in synth])),
            float(np.mean([slide(c, s) for c in train])),
        ],
        "rejected": rejected,
        "unaccepted": unaccepted,
        "s_per_synth_second": sample_s / (variants * n_frames / fps),
    }


def main(argv: Sequence[str] | None = None) -> None:
    """Command line: see the module docstring."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("clips", nargs="+", type=Path)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--variants", type=int, default=20)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--configs", nargs="*", default=None, help="names of CONFIGS (default all)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    train = [read_bvh(p) for p in args.clips]
    path = args.out / "model.npz"
    with one_blas_thread():
        try:
            model = MotionSynthesisModel.load(path)
        except ModelFileError:  # none yet, or of an older version
            model = MotionSynthesisModel(random_state=args.seed).fit(train)
            model.save(path)
        head = {"seed": args.seed, "train_s": model.train_seconds_}
        head["shrinkage"] = shrinkage(model, train)
        print(json.dumps(head), flush=True)
        for name in args.configs or list(CONFIGS):
            row = measure(
                model, train, variants=args.variants, seed=args.seed, config=CONFIGS[name]
            )
            print(json.dumps({"config": name, "seed": args.seed, **row}), flush=True)


if __name__ == "__main__":
    main()
