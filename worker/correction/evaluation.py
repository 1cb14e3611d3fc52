"""``mocap eval correction``: scores on pairs (simulated or given) and measurements on real data.

Pairs (ground truth known): the error of eq. 5.7–5.9 (cm) of the raw Kinect input, of the full
energy and of every subset of its terms (thesis Table 5.3), per joint, and the frame rate; all
methods are scored on the same joint-frames, those for which the raw input has a position
(``error_cm_missing`` scores the reconstruction of the other joints in the frames that were
corrected, not held or passed through as lost; for simulated pairs,
``error_cm_occluded`` / ``error_cm_visible`` split the joint-frames by whether the body hid the
joint, as a mean over joint-frames, and ``error_cm_visible_tracked`` /
``error_cm_visible_inferred`` split the visible ones by the state the sensor reported). The
Figure 5.7 analogue is the error of one joint across frames, raw against corrected, for the pair
and joint where correction changes the most.

Real recordings (no ground truth): bone-length standard deviation and frame-to-frame jitter
(:mod:`worker.correction.stats`) before and after, and the distance of each corrected joint to
the input joint where that input is reliable (tracked, reliability ≥ 0.5).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from motion import skeleton
from worker.correction.corrector import ABLATIONS, ablation_name
from worker.correction.frames import CM_PER_M, missing_mask
from worker.correction.model import CorrectionModel
from worker.correction.simulator import SimulatedRecording
from worker.correction.stats import (
    Recording,
    bone_length_std,
    measure,
    second_difference_norms,
)
from worker.correction.training import correction_error, scored_mask


def _round(value: float, digits: int = 3) -> float | None:
    return round(float(value), digits) if np.isfinite(value) else None


def evaluate_pairs(
    pairs: Sequence[SimulatedRecording],
    model: CorrectionModel,
    *,
    out_dir: Path | None = None,
    progress: bool = False,
    target_ratio: float = 0.55,
) -> dict[str, Any]:
    """Errors of raw, corrected and the ablation on ``pairs`` (see the module docstring).

    ``target_ratio`` is the corrected / raw ratio checked as ``targets.corrected_le_target``
    (0.55 for the current simulator, issue 7; 0.65 on a held-out noise family, issue 14).
    """
    from mocap_common.progress import progress_bar

    truth = np.concatenate([p.truth for p in pairs])
    raw = np.concatenate([np.nan_to_num(p.kinect) for p in pairs])
    scored = np.concatenate([scored_mask(p) for p in pairs])
    errors: dict[str, float | None] = {}
    raw_error, raw_joint = correction_error(raw, truth, scored)
    errors["kinect"] = _round(raw_error)
    outputs: dict[str, np.ndarray] = {}
    frames = int(truth.shape[0])
    fps = float("nan")
    for terms in progress_bar(ABLATIONS, "scoring the energy's terms", enabled=progress):
        corrector = model.corrector(model.weights.only(terms))
        start = time.perf_counter()
        runs = [corrector.correct_sequence(p.kinect, p.tracking, p.timestamps) for p in pairs]
        elapsed = time.perf_counter() - start
        outputs[ablation_name(terms)] = np.concatenate([run.positions for run in runs])
        if terms == ("ES", "ET", "ER"):
            status = np.array([s for run in runs for s in run.status])
        if terms == ("ES", "ET", "ER"):
            fps = frames / max(elapsed, 1e-9)
        errors[ablation_name(terms)] = _round(
            correction_error(outputs[ablation_name(terms)], truth, scored)[0]
        )
    full = outputs["ES+ET+ER"]
    corrected_error, corrected_joint = correction_error(full, truth, scored)
    errors["corrected"] = _round(corrected_error)
    # Missing joints of frames that were corrected (lost frames are held or passed through).
    rebuilt = ~scored & (status == "corrected")[:, None]
    missing_error = correction_error(full, truth, rebuilt)[0] if rebuilt.any() else np.nan
    subsets = {k: v for k, v in errors.items() if k not in ("kinect", "corrected", "ES+ET+ER")}
    result: dict[str, Any] = {
        "pairs": len(pairs),
        "frames": frames,
        "error_cm": errors,
        "ratio_corrected_to_kinect": _round(corrected_error / raw_error, 4),
        "error_cm_missing": _round(missing_error),
        "missing_joint_frames": int(rebuilt.sum()),
        "lost_frames": {
            "held": int((status == "held").sum()),
            "empty": int((status == "empty").sum()),
        },
        "error_cm_per_joint": {
            "kinect": {n: _round(raw_joint[j]) for j, n in enumerate(skeleton.JOINTS)},
            "corrected": {n: _round(corrected_joint[j]) for j, n in enumerate(skeleton.JOINTS)},
        },
        "frames_per_s": round(fps, 1),
        "targets": {
            "corrected_le_55pct_of_kinect": bool(corrected_error <= 0.55 * raw_error),
            "target_ratio": target_ratio,
            "corrected_le_target": bool(corrected_error <= target_ratio * raw_error),
            "full_energy_beats_every_subset": bool(
                all(v is not None and corrected_error < v for v in subsets.values())
            ),
        },
    }
    occluded = np.concatenate([p.occluded for p in pairs])
    if occluded.any():
        # Simulated pairs know which joints the body hid from the sensor.
        raw_dist = np.linalg.norm(raw - truth, axis=-1) * CM_PER_M
        cor_dist = np.linalg.norm(full - truth, axis=-1) * CM_PER_M
        inferred = np.concatenate([p.tracking for p in pairs]) == 1
        parts = (
            ("occluded", scored & occluded),
            ("visible", scored & ~occluded),
            ("visible_tracked", scored & ~occluded & ~inferred),
            ("visible_inferred", scored & ~occluded & inferred),
        )
        for name, part in parts:
            if not part.any():
                continue
            result[f"error_cm_{name}"] = {
                "joint_frame_share": _round(float(part.sum() / max(scored.sum(), 1)), 4),
                "kinect": _round(float(raw_dist[part].mean())),
                "corrected": _round(float(cor_dist[part].mean())),
            }
            if name.startswith("visible_"):
                # Issue 14, do no harm: visible joints no worse than raw + 2 %.
                result["targets"][f"{name}_le_raw_plus_2pct"] = bool(
                    cor_dist[part].mean() <= 1.02 * raw_dist[part].mean()
                )
    swaps = [p.swapped if p.swapped is not None else np.zeros(p.n_frames, bool) for p in pairs]
    swapped = np.concatenate(swaps)
    if swapped.any():
        result["leg_swaps"] = leg_swaps_undone(raw, full, truth, swapped)
    if out_dir is not None:
        result["figure"] = str(_figure(pairs, full, out_dir))
        result["ablation_figure"] = str(_ablation_figure(errors, out_dir))
    return result


def leg_swaps_undone(
    raw: np.ndarray, corrected: np.ndarray, truth: np.ndarray, swapped: np.ndarray
) -> dict[str, Any]:
    """Share of leg-swapped frames whose corrected legs are on the right sides again.

    A frame counts as undone when the corrected left knee, ankle and foot are together nearer
    to the true left ones than to the true right ones (and the reverse). Shapes: positions
    (n_frames, 20, 3), ``swapped`` (n_frames,).
    """
    from worker.correction.noise.families import SWAP_PAIRS

    left = [a for a, _ in SWAP_PAIRS]
    right = [b for _, b in SWAP_PAIRS]
    truth = truth[swapped]

    def sides_right(points: np.ndarray) -> np.ndarray:
        kept = np.linalg.norm(points[:, left] - truth[:, left], axis=-1).sum(axis=1)
        kept += np.linalg.norm(points[:, right] - truth[:, right], axis=-1).sum(axis=1)
        crossed = np.linalg.norm(points[:, left] - truth[:, right], axis=-1).sum(axis=1)
        crossed += np.linalg.norm(points[:, right] - truth[:, left], axis=-1).sum(axis=1)
        return np.asarray(kept < crossed)

    raw_ok, cor_ok = sides_right(raw[swapped]), sides_right(corrected[swapped])
    return {
        "frames": int(swapped.sum()),
        "raw_sides_right": _round(float(raw_ok.mean()), 4),
        "undone_share": _round(float(cor_ok.mean()), 4),
        "target_undone_ge_90pct": bool(cor_ok.mean() >= 0.9),
    }


def _ablation_figure(errors: dict[str, float | None], out_dir: Path, clip_cm: float = 12.0) -> Path:
    """Bar chart of thesis Table 5.3's setups beside the raw input (bars clipped at 12 cm)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = ["kinect", *(ablation_name(t) for t in ABLATIONS)]
    values = [float(errors[k] or np.nan) for k in keys]
    fig, ax = plt.subplots(figsize=(7, 3.2))
    colors = ["tab:green"] + ["tab:gray"] * (len(keys) - 2) + ["tab:blue"]
    ax.bar(keys, [min(v, clip_cm) for v in values], color=colors)
    for i, v in enumerate(values):
        ax.text(i, min(v, clip_cm) + 0.15, f"{v:.2f}", ha="center", fontsize=8)
    if np.isfinite(values[0]):
        ax.axhline(0.55 * values[0], color="k", ls="--", lw=0.8, label="55 % of Kinect")
        ax.legend(fontsize=8)
    ax.set_ylabel("error (cm)")
    ax.set_ylim(0, clip_cm + 1)
    ax.set_title(f"Error by energy terms (bars clipped at {clip_cm:g} cm)", fontsize=8)
    fig.tight_layout()
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "correction_ablation.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _figure(pairs: Sequence[SimulatedRecording], corrected: np.ndarray, out_dir: Path) -> Path:
    """Figure 5.7 analogue: one joint's error across frames, raw vs corrected."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    best: tuple[float, int, int] = (-np.inf, 0, 0)
    start = 0
    spans = []
    for i, p in enumerate(pairs):
        sl = slice(start, start + p.n_frames)
        spans.append(sl)
        mask = scored_mask(p)
        raw = np.linalg.norm(np.nan_to_num(p.kinect) - p.truth, axis=-1)
        cor = np.linalg.norm(corrected[sl] - p.truth, axis=-1)
        gain = np.where(mask, raw - cor, 0.0).sum(axis=0)
        j = int(np.argmax(gain))
        if gain[j] > best[0]:
            best = (float(gain[j]), i, j)
        start += p.n_frames
    _, i, j = best
    p = pairs[i]
    mask = scored_mask(p)[:, j]
    t = np.arange(p.n_frames) / p.fps
    raw = np.linalg.norm(np.nan_to_num(p.kinect[:, j]) - p.truth[:, j], axis=-1) * CM_PER_M
    cor = np.linalg.norm(corrected[spans[i], j] - p.truth[:, j], axis=-1) * CM_PER_M
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot(t, np.where(mask, raw, np.nan), color="tab:green", label="Kinect (simulated)")
    ax.plot(t, cor, color="tab:blue", label="corrected")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{skeleton.JOINTS[j]} error (cm)")
    ax.set_title(p.name, fontsize=8)
    ax.legend()
    fig.tight_layout()
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "correction_joint_error.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def evaluate_real(
    recordings: Sequence[Recording],
    model: CorrectionModel,
    *,
    reliable: float = 0.5,
    progress: bool = False,
    out_dir: Path | None = None,
) -> dict[str, Any]:
    """Bone-length std, jitter, distance to reliable input joints and the plausibility checks
    of :mod:`~worker.correction.plausibility`, before and after (``correction_real.png`` in
    ``out_dir``: each measure corrected relative to raw)."""
    from mocap_common.progress import progress_bar
    from worker.correction.plausibility import (
        crossed_legs,
        floor_height,
        floor_penetration,
        joint_angle_violations,
    )

    corrector = model.corrector()
    std_before, std_after, jit_before, jit_after, dist = [], [], [], [], []
    frames = 0
    elapsed = 0.0
    checks = {k: np.zeros(2) for k in ("angle", "floor", "crossed")}
    counts = {k: 0 for k in ("angle", "floor", "crossed")}
    unswapped = 0
    for rec in progress_bar(recordings, "correcting real recordings", enabled=progress):
        stamps = np.arange(rec.positions.shape[0]) / rec.fps
        start = time.perf_counter()
        out = corrector.correct_sequence(rec.positions, rec.tracking, stamps)
        elapsed += time.perf_counter() - start
        frames += rec.positions.shape[0]
        present = ~missing_mask(rec.positions, rec.tracking)
        live = np.array([s == "corrected" for s in out.status])
        raw_cm = np.nan_to_num(rec.positions) * CM_PER_M
        cor_cm = out.positions * CM_PER_M
        before, _ = bone_length_std(raw_cm, present)
        after, _ = bone_length_std(cor_cm, np.broadcast_to(live[:, None], present.shape))
        if np.isfinite(before) and np.isfinite(after):
            std_before.append(before)
            std_after.append(after)
        jit_before.append(second_difference_norms(raw_cm, present))
        jit_after.append(second_difference_norms(cor_cm, present))
        good = present & (np.asarray(rec.tracking) == 2) & (out.reliability >= reliable)
        dist.append(np.linalg.norm(cor_cm - raw_cm, axis=-1)[good])
        # Plausibility without ground truth: scored where the raw frame is corrected.
        both = present & live[:, None]
        angle = [joint_angle_violations(x, both)[live] for x in (raw_cm, cor_cm)]
        checks["angle"] += [a.sum() for a in angle]
        counts["angle"] += int(live.sum()) * angle[0].shape[1]
        floor = floor_height(raw_cm, present)
        if floor is not None:
            checks["floor"] += [
                floor_penetration(x, both, floor)[live].sum() for x in (raw_cm, cor_cm)
            ]
            counts["floor"] += int(live.sum())
        full = np.broadcast_to(live[:, None], present.shape)
        checks["crossed"] += [
            crossed_legs(raw_cm, both)[live].sum(),
            crossed_legs(cor_cm, full)[live].sum(),
        ]
        counts["crossed"] += int(live.sum())
        if out.legs_unswapped is not None:
            unswapped += int(out.legs_unswapped.sum())
    jb, ja, d = np.concatenate(jit_before), np.concatenate(jit_after), np.concatenate(dist)
    sb, sa = float(np.median(std_before)), float(np.median(std_after))
    result: dict[str, Any] = {
        "recordings": len(recordings),
        "frames": frames,
        "bone_length_std_cm": {"kinect": _round(sb, 4), "corrected": _round(sa, 4)},
        "jitter_cm": {
            "kinect": {"median": _round(float(np.median(jb))), "mean": _round(float(np.mean(jb)))},
            "corrected": {
                "median": _round(float(np.median(ja))),
                "mean": _round(float(np.mean(ja))),
            },
        },
        "distance_to_reliable_input_cm": {
            "median": _round(float(np.median(d))),
            "p95": _round(float(np.percentile(d, 95))),
            "max": _round(float(np.max(d))),
            "joint_frames": int(d.size),
        },
        "frames_per_s": round(frames / max(elapsed, 1e-9), 1),
        "joint_angle_violation_share": _shares(checks["angle"], counts["angle"]),
        "floor_penetration_frame_share": _shares(checks["floor"], counts["floor"]),
        "crossed_legs_frame_share": _shares(checks["crossed"], counts["crossed"]),
        "legs_unswapped_frames": unswapped,
        "targets": {
            "bone_length_std_at_least_halved": bool(sa <= 0.5 * sb),
            "jitter_down_10pct": bool(np.median(ja) <= 0.9 * np.median(jb)),
            "no_more_joint_angle_violations": bool(checks["angle"][1] <= checks["angle"][0]),
            "no_more_floor_penetration": bool(checks["floor"][1] <= checks["floor"][0]),
            "jitter_reduced": bool(np.median(ja) < np.median(jb) and np.mean(ja) < np.mean(jb)),
            "within_10cm_of_reliable_input_p95": bool(np.percentile(d, 95) <= 10.0),
        },
    }
    if out_dir is not None:
        result["figure"] = str(_real_figure(result, out_dir))
    return result


def _real_figure(result: dict[str, Any], out_dir: Path) -> Path:
    """Bar chart: each no-ground-truth measure of the real recordings, corrected / raw."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pairs = {
        "bone-length std": result["bone_length_std_cm"],
        "jitter median": {k: v["median"] for k, v in result["jitter_cm"].items()},
        "jitter mean": {k: v["mean"] for k, v in result["jitter_cm"].items()},
        "angle-limit violations": result["joint_angle_violation_share"],
        "floor penetration": result["floor_penetration_frame_share"],
        "crossed legs": result["crossed_legs_frame_share"],
    }
    names, ratios = [], []
    for name, v in pairs.items():
        if v.get("kinect") and v.get("corrected") is not None:
            names.append(name)
            ratios.append(float(v["corrected"]) / float(v["kinect"]))
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.barh(names, ratios, color=["tab:blue" if r <= 1 else "tab:red" for r in ratios])
    ax.axvline(1.0, color="k", lw=0.8)
    for i, r in enumerate(ratios):
        ax.text(r + 0.02, i, f"{r:.2f}", va="center", fontsize=8)
    ax.set_xlabel("corrected / raw Kinect (lower is better)")
    ax.set_title(f"{result['recordings']} real recordings, no ground truth", fontsize=8)
    fig.tight_layout()
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "correction_real.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _shares(values: np.ndarray, count: int) -> dict[str, float | None]:
    return {
        "kinect": _round(float(values[0]) / max(count, 1), 5),
        "corrected": _round(float(values[1]) / max(count, 1), 5),
    }


def simulator_statistics(
    real: Sequence[Recording], simulated: Sequence[SimulatedRecording]
) -> dict[str, Any]:
    """The statistics of :mod:`~worker.correction.stats` for real and simulated side by side."""
    sim = [Recording(p.kinect, p.tracking, p.fps, p.name) for p in simulated]
    return {"real": measure(real), "simulated": measure(sim)}
