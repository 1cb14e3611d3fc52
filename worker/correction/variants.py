"""One model, several corrector variants, the same pairs: where the tracked joints' movement
comes from (issue 14, "Do no harm" in docs/correction.md).

``python -m worker.correction.variants MODEL [--variant NAME ...]`` simulates the data tier's
evaluation (every fourth held-out Bandai-Namco clip of :func:`~worker.correction.split.bandai_split`
at the 2 evaluation cameras, seed 9000, through the current simulator and with ``silhouette``
forced; the 10 UTKinect continuous recordings and every 40th MSR Action3D recording) and prints
one JSON line per variant: error ratio, visible tracked / inferred / occluded errors, the share
and error of the visible tracked joints another cue vetoed (r < 0.5), and the real-data
bone-length std and jitter median, raw and corrected. Only the full energy is run (no ablation).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from worker.correction.corrector import CorrectorSettings, EnergyWeights, PostureCorrector
from worker.correction.frames import CM_PER_M, missing_mask
from worker.correction.model import CorrectionModel
from worker.correction.plausibility import crossed_legs
from worker.correction.reliability import ReliabilityConfig
from worker.correction.simulator import SimulatedRecording
from worker.correction.stats import Recording, bone_length_std, second_difference_norms
from worker.correction.training import correction_error, scored_mask

Variant = Callable[[CorrectionModel, bool], PostureCorrector]


def _with(
    weights: dict[str, Any] | None = None,
    settings: dict[str, Any] | None = None,
    reliability: dict[str, Any] | None = None,
) -> Variant:
    def build(model: CorrectionModel, floor: bool) -> PostureCorrector:
        w: EnergyWeights = replace(model.weights, **(weights or {}))
        rel: ReliabilityConfig = replace(model.reliability, **(reliability or {}))
        st = CorrectorSettings(**{"floor_from_input": floor, **(settings or {})})
        if st.unswap_legs is None:
            st = replace(st, unswap_legs=model.knows_leg_swaps())
        return PostureCorrector(model.prior, w, rel, st)

    return build


VARIANTS: dict[str, Variant] = {
    "as-trained": _with(),
    "u_R=0.4-quadratic": _with({"reliability_unit_cm": 0.4, "data_term": "quadratic"}),
    "no-temporal": _with({"temporal": 0.0}),
    "no-length-projection": _with(settings={"length_iterations": 0}),
    "kinematic-cue-off": _with(reliability={"length_tolerance": 1e9}),
    "behaviour-cue-off": _with(reliability={"speed_low": 1e9, "speed_high": 2e9}),
    "mixture-u_R=0.4": _with({"reliability_unit_cm": 0.4, "data_term": "mixture"}),
    "floor-rule-off": _with(settings={"floor_from_input": False}),
    "tracked-prior-floor=0.5": _with(settings={"tracked_prior_floor": 0.5}),
    "tracked-prior-floor=0.9": _with(settings={"tracked_prior_floor": 0.9}),
    "unswap-off": _with(settings={"unswap_legs": False}),
    "unswap-heuristic": _with(settings={"unswap_legs": True, "leg_swap_method": "heuristic"}),
    "unswap-evidence": _with(settings={"unswap_legs": True, "leg_swap_method": "evidence"}),
}
"""The variants of the docs' table, each a change of the loaded model's corrector."""


def score_pairs(pairs: Sequence[SimulatedRecording], corrector: PostureCorrector) -> dict[str, Any]:
    """Ratio and the error of the visible tracked / inferred and occluded joints (cm)."""
    truth = np.concatenate([p.truth for p in pairs])
    raw = np.concatenate([np.nan_to_num(p.kinect) for p in pairs])
    scored = np.concatenate([scored_mask(p) for p in pairs])
    runs = [corrector.correct_sequence(p.kinect, p.tracking, p.timestamps) for p in pairs]
    out = np.concatenate([r.positions for r in runs])
    rel = np.concatenate([r.reliability for r in runs])
    e_raw, e_out = correction_error(raw, truth, scored)[0], correction_error(out, truth, scored)[0]
    occluded = np.concatenate([p.occluded for p in pairs])
    inferred = np.concatenate([p.tracking for p in pairs]) == 1
    d_raw = np.linalg.norm(raw - truth, axis=-1) * CM_PER_M
    d_out = np.linalg.norm(out - truth, axis=-1) * CM_PER_M
    tracked = scored & ~occluded & ~inferred
    parts = {
        "occluded": scored & occluded,
        "visible_tracked": tracked,
        "visible_inferred": scored & ~occluded & inferred,
        "visible_tracked_vetoed": tracked & (rel < 0.5),
        "visible_tracked_not_vetoed": tracked & (rel >= 0.5),
    }
    result: dict[str, Any] = {"ratio": round(e_out / e_raw, 4), "kinect": round(e_raw, 3)}
    for name, part in parts.items():
        if part.any():
            result[name] = [
                round(float(d_raw[part].mean()), 3),
                round(float(d_out[part].mean()), 3),
            ]
    result["vetoed_share"] = round(float((rel[tracked] < 0.5).mean()), 4)
    unswapped = np.concatenate(
        [r.legs_unswapped for r in runs if r.legs_unswapped is not None] or [np.zeros(0, bool)]
    )
    result["legs_unswapped_frames"] = int(unswapped.sum())
    swapped = np.concatenate(
        [p.swapped if p.swapped is not None else np.zeros(p.n_frames, bool) for p in pairs]
    )
    if swapped.any():
        from worker.correction.evaluation import leg_swaps_undone

        undone = leg_swaps_undone(raw, out, truth, swapped)
        result["leg_swaps"] = {k: undone[k] for k in ("frames", "undone_share")}
    return result


def score_real(recordings: Sequence[Recording], corrector: PostureCorrector) -> dict[str, Any]:
    """Median bone-length std and jitter median (cm), raw and corrected."""
    before, after, j_raw, j_out = [], [], [], []
    crossed = [0, 0]
    frames = unswapped = 0
    for rec in recordings:
        stamps = np.arange(rec.positions.shape[0]) / rec.fps
        out = corrector.correct_sequence(rec.positions, rec.tracking, stamps)
        present = ~missing_mask(rec.positions, rec.tracking)
        live = np.array([s == "corrected" for s in out.status])
        raw_cm, out_cm = np.nan_to_num(rec.positions) * CM_PER_M, out.positions * CM_PER_M
        b, _ = bone_length_std(raw_cm, present)
        a, _ = bone_length_std(out_cm, np.broadcast_to(live[:, None], present.shape))
        if np.isfinite(a) and np.isfinite(b):
            before.append(b)
            after.append(a)
        j_raw.append(second_difference_norms(raw_cm, present))
        j_out.append(second_difference_norms(out_cm, present))
        full = np.broadcast_to(live[:, None], present.shape)
        crossed[0] += int(crossed_legs(raw_cm, present)[live].sum())
        crossed[1] += int(crossed_legs(out_cm, full)[live].sum())
        frames += int(live.sum())
        unswapped += int(out.legs_unswapped.sum()) if out.legs_unswapped is not None else 0
    return {
        "bone_length_std_cm": [round(float(np.median(v)), 4) for v in (before, after)],
        "jitter_median_cm": [round(float(np.median(np.concatenate(v))), 3) for v in (j_raw, j_out)],
        "crossed_legs_frame_share": [round(c / max(frames, 1), 4) for c in crossed],
        "legs_unswapped_frames": unswapped,
    }


def leg_swap_inputs(shared: Path) -> list[SimulatedRecording]:
    """The data tier's evaluation clips and cameras with ``leg-swap`` forced (other axes from
    every family)."""
    from worker.correction.noise.families import parse_weights, simulate_family_pairs
    from worker.correction.split import EVAL_CAMERAS, bandai_split

    held = bandai_split(shared / "bandai-namco")["eval"][::4]
    return simulate_family_pairs(
        held, EVAL_CAMERAS, weights=parse_weights(["all"]), force="leg-swap", seed=9000
    )


def data_tier_inputs(
    shared: Path,
) -> tuple[list[SimulatedRecording], list[SimulatedRecording], list[Recording]]:
    """The data tier's evaluation pairs (current simulator, ``silhouette``) and recordings."""
    from worker.correction.batch import read_kinect_input
    from worker.correction.noise.families import parse_weights, simulate_family_pairs
    from worker.correction.split import EVAL_CAMERAS, bandai_split
    from worker.correction.training import simulate_pairs

    held = bandai_split(shared / "bandai-namco")["eval"][::4]
    current = simulate_pairs(held, EVAL_CAMERAS, seed=9000)
    family = simulate_family_pairs(
        held, EVAL_CAMERAS, weights=parse_weights(["all"]), force="silhouette", seed=9000
    )
    from motion.formats import format_suffixes, motion_files

    kinect = format_suffixes("kinect-jsonl", "msr-action3d")
    files = motion_files([shared / "utkinect-action3d" / "continuous"], kinect)
    files += sorted((shared / "msr-action3d" / "skeleton_real3d").glob("*.txt"))[::40]
    recordings = []
    for f in files:
        data = read_kinect_input(f)
        recordings.append(Recording(data.positions, data.tracking, data.fps, data.name))
    return current, family, recordings


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path)
    parser.add_argument("--shared", type=Path, default=Path("../shared/data"))
    parser.add_argument("--variant", action="append", choices=sorted(VARIANTS))
    parser.add_argument(
        "--no-floor-rule",
        action="store_true",
        help="floor_from_input off (as before issue 14's rule)",
    )
    args = parser.parse_args(argv)
    model = CorrectionModel.load(args.model)
    current, family, recordings = data_tier_inputs(args.shared)
    swaps = leg_swap_inputs(args.shared)
    for name in args.variant or list(VARIANTS):
        build = VARIANTS[name]
        floor = not args.no_floor_rule
        line = {
            "variant": name,
            "current": score_pairs(current, build(model, floor)),
            "silhouette": score_pairs(family, build(model, floor)),
            "leg-swap": score_pairs(swaps, build(model, floor)),
            "real": score_real(recordings, build(model, floor)),
        }
        print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
