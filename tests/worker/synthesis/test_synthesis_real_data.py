"""The issue's targets on Bandai-Namco dataset-2 walk_normal and run_normal (data tier)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from mocap_cli.app import app


@pytest.mark.data
@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 2])
@pytest.mark.parametrize("kind", ["walk", "run"])
def test_eval_synthesis_meets_the_targets(
    kind: str, seed: int, shared_data: Path, tmp_path: Path
) -> None:
    # seed 2 is the one at which run_normal lost its gait before the phase clock (docs)
    root = shared_data / "bandai-namco"
    clips = sorted((root / "dataset-2" / "data").glob(f"dataset-2_{kind}_normal_0*.bvh"))
    assert len(clips) == 10
    # seed 0 also measures 10× long and looping variants (Build point 3), on this model
    long_loop = ["--long-factor", "10", "--loop"] if seed == 0 else []
    result = CliRunner().invoke(
        app,
        [
            "eval", "synthesis", *map(str, clips),
            "--library", str(root / "dataset-2"),
            "--labels", str(root / "labels.csv"),
            "--label-column", "content",
            "--variants", "20",
            "--out", str(tmp_path),
            "--seed", str(seed),
            *long_loop,
        ],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "synthesis.json").read_text())
    assert report["class"] == kind
    assert report["seed"] == seed
    acceptance = report["acceptance"]
    assert acceptance["rejected_draws"] >= 0 and acceptance["unaccepted_variants"] >= 0
    assert report["variation"] >= report["variation_training"]
    assert report["class_kept"] >= 0.95
    assert report["jerk_ratio"] <= 1.5
    assert "jerk_ratio_perlin" in report
    slide = report["foot_slide_cm_per_s"]
    assert slide["variants"] <= slide["training"] + 2.0
    assert report["min_dtw_to_training"] >= 0.25 * report["variation_training"]
    # Speed is measured against its targets by `mocap bench synthesis` (docs/BENCHMARKS.md);
    # here only that the timings were taken and are reported apart from the accuracy targets.
    assert report["train_s"] > 0 and report["s_per_synth_second"] > 0
    assert set(report["timing_targets"]) == {"train_le_60s", "sampling_le_0.02"}
    assert all(report["targets"].values()), report["targets"]
    assert (tmp_path / "pca_variants.png").stat().st_size > 0
    assert len(list((tmp_path / "variants").glob("*.bvh"))) == 20
    _realism(kind, seed, report)
    assert (tmp_path / "realism.png").stat().st_size > 0
    if long_loop:
        _long_and_loop(kind, report)
        assert (tmp_path / "long_pace.png").stat().st_size > 0
        assert len(list((tmp_path / "long").glob("*.bvh"))) == 5
        assert len(list((tmp_path / "loop").glob("*.bvh"))) == 20
    else:
        assert "long" not in report and "loop" not in report


def _realism(kind: str, seed: int, report: dict[str, Any]) -> None:
    """Issue 16's realism targets that the model reaches (docs/synthesis.md), each against the
    takes' own figure of the same run; the figures are printed (``pytest -s``)."""
    r = report["realism"]
    speed, copies = r["root_speed_cm_s"], r["longest_copied_stretch"]
    slide = report["foot_slide_cm_per_s"]
    two = r["two_sample"]
    print(
        f"\n{kind} seed {seed}: speed {min(speed['variants']):.0f}-{max(speed['variants']):.0f}"
        f" (takes {speed['training']['min']:.0f}-{speed['training']['max']:.0f}),"
        f" in range {speed['share_in_range']:.2f}; pca1 {report['pca1_std_ratio']:.3f};"
        f" jerk {report['jerk_ratio']:.2f}; slide {slide['variants']:.1f}"
        f" (takes {slide['training']:.1f}); variation {report['variation']:.1f}"
        f" (takes {report['variation_training']:.1f}); copied {copies['max_variants']}"
        f" (takes {copies['training']['max']:.0f}); class kept {report['class_kept']:.2f};"
        f" two-sample {two['variants']['accuracy']:.2f} (Perlin {two['perlin']['accuracy']:.2f},"
        f" takes vs takes {two['takes_vs_takes']['accuracy']:.2f})"
    )
    targets = report["realism_targets"]
    for key in REACHED[kind]:
        assert targets[key], (key, targets)
    # Not reached (docs/synthesis.md, "Issue 16"): run's pace for every variant (one of 20 at
    # seed 4 below the takes' range with the phase anchor: 288 cm/s against 291) and the
    # two-sample accuracy of both sets (0.79-0.92 with the classes weighted, against 0.65;
    # takes against takes 0.56-0.68 / 0.76): asserted where they are, so that a regression
    # shows.
    assert speed["share_in_range"] >= 0.95
    assert report["pca1_std_ratio"] >= 0.85
    assert two["variants"]["accuracy"] <= 0.95


NOVELTY = ["variation_ge_1.2x_training", "copied_le_takes_longest", "class_kept_1"]
REACHED: dict[str, list[str]] = {
    "walk": [
        *NOVELTY,
        "speed_all_in_range_5pc",
        "pca1_std_ratio_ge_0.95",
        "jerk_ratio_0.85_1.15",
        "foot_slide_le_training",
    ],
    # the amplitude since the phase anchor (0.88-0.93 before it, 0.97-1.00 with it, seeds 0-4)
    "run": [*NOVELTY, "pca1_std_ratio_ge_0.95", "jerk_ratio_0.85_1.15", "foot_slide_le_training"],
}
"""Issue 16's targets (``realism_targets``) that the model reaches on each set."""


def _long_and_loop(kind: str, report: dict[str, Any]) -> None:
    """Build point 3 at seed 0: the targets that hold are asserted; the others
    (docs/synthesis.md, "Long and looping variants") where they are, so that a regression
    shows. The figures are printed (``pytest -s``)."""
    long, loop = report["long"], report["loop"]
    pace, head, height = long["pace_cm_s"], long["heading_drift_deg"], long["height_drift_cm"]
    seam = loop["seam"]
    print(
        f"\n{kind} long ×{long['factor']:g} ({long['seconds']:.0f} s, {long['variants']} variants):"
        f" tenths {min(b['min'] for b in pace['by_part']):.0f}-"
        f"{max(b['max'] for b in pace['by_part']):.0f} cm/s (takes {pace['training']['min']:.0f}-"
        f"{pace['training']['max']:.0f}), in range {pace['share_in_range']:.2f}; heading drift"
        f" {head['max_abs_variants']:.1f}° (takes {head['max_abs_training']:.1f}); height"
        f" {height['max_abs_variants']:.2f} cm (takes {height['max_abs_training']:.2f}); redraws"
        f" per piece {long['redraws']['per_piece_first_half']:.2f} →"
        f" {long['redraws']['per_piece_second_half']:.2f}; {long['summary']}"
        f"\n{kind} loop ({loop['seconds']:.2f} s): seams "
        + ", ".join(
            f"{k} {v['max']:.2f} (takes p99 {v['takes_p99']:.2f}, variants' own"
            f" {v['variants_p99']:.2f})"
            for k, v in seam.items()
        )
        + f"; {loop['summary']}"
    )
    for key in LONG_REACHED[kind]:
        assert long["targets"][key], (key, long["targets"])
    for key in LOOP_REACHED[kind]:
        assert loop["targets"][key], (key, loop["targets"])
    # Not reached (docs): walk: one tenth of 50 a little under the takes' range ±5 % (before
    # the phase anchor; all 50 in range with it); run: the loops' pace (19 of 20); both:
    # the two-sample accuracy (as for the variants of the takes' length), and the loops' seams
    # against the takes' 99th-percentile step. The seams are steps of the cleaned motion
    # itself (the clean-up of a loop is periodic: its tripled copy repeats to 0.00 cm), at the
    # takes' aligned start phase; the typical seam is within the variants' own steps' p99.
    assert pace["share_in_range"] >= (0.95 if kind == "walk" else 0.8)
    assert long["summary"]["two_sample"]["variants"] <= 0.95
    assert loop["summary"]["two_sample"]["variants"] <= 0.97
    assert loop["summary"]["share_in_range"] >= (1.0 if kind == "walk" else 0.8)
    for key, v in seam.items():
        assert v["median"] <= v["variants_p99"] and v["max"] <= 2.0 * v["variants_p99"], (key, v)


LONG_REACHED: dict[str, list[str]] = {
    "walk": [
        "heading_drift_le_takes_plus_5deg", "height_drift_le_takes_plus_2cm", "redraws_not_growing",
        "pca1_std_ratio_ge_0.95", "jerk_ratio_0.85_1.15", "foot_slide_le_training", *NOVELTY,
    ],
    # the heading drift since the envelope's band is the takes' slow heading (27.9° before,
    # against the takes' 13.2° + 5°)
    "run": [
        "heading_drift_le_takes_plus_5deg", "height_drift_le_takes_plus_2cm", "redraws_not_growing",
        "jerk_ratio_0.85_1.15", *NOVELTY,
        # since the phase anchor: the long run variants keep the takes' amplitude (0.885 ->
        # 0.997 at seed 0), their pace (tenths in range 0.84 -> 1.00) and their sliding
        "pca1_std_ratio_ge_0.95", "pace_all_parts_in_range_5pc", "foot_slide_le_training",
    ],
}  # fmt: skip
LOOP_REACHED: dict[str, list[str]] = {
    "walk": [
        "speed_all_in_range_5pc", "pca1_std_ratio_ge_0.95", "jerk_ratio_0.85_1.15",
        "foot_slide_le_training", *NOVELTY,
    ],
    "run": ["seam_root_velocity_le_takes_p99", "jerk_ratio_0.85_1.15", "foot_slide_le_training",
            *NOVELTY],
}  # fmt: skip
"""Build point 3's targets (``long.targets``, ``loop.targets``) that hold at seed 0."""


@pytest.mark.data
def test_bandai_variant_opens_in_both_readers(shared_data: Path, tmp_path: Path) -> None:
    import numpy as np
    import pybvh

    from motion.formats.bvh import read_bvh, write_bvh
    from motion.kinematics import forward_kinematics
    from worker.synthesis.model import MotionSynthesisModel

    data = shared_data / "bandai-namco" / "dataset-2" / "data"
    clips = [read_bvh(p) for p in sorted(data.glob("dataset-2_walk_normal_00[1-3].bvh"))]
    model = MotionSynthesisModel(max_iter=10, n_inducing=16, max_opt_rows=150).fit(clips)
    full = model.sample(60, np.random.default_rng(0))
    compact = model.sample(60, np.random.default_rng(0), compact=True)
    assert full.joint_names == clips[0].joint_names  # the training skeleton, 6 channels a joint
    ours = read_bvh(write_bvh(full, tmp_path / "full.bvh"))
    assert ours.n_frames == 60
    path = write_bvh(compact, tmp_path / "compact.bvh")
    other = pybvh.read_bvh_file(path, warn_on_world_up_disagreement=False)
    theirs = np.asarray(pybvh.frames_to_node_positions(other, centered="world"))
    names = [n.name for n in other.nodes]
    a = forward_kinematics(full)
    b = forward_kinematics(read_bvh(path))
    for name in ("Hips", "Head", "Foot_L", "Hand_R"):
        np.testing.assert_allclose(
            a.positions[:, a.names.index(name)], b.positions[:, b.names.index(name)], atol=1e-6
        )
        np.testing.assert_allclose(
            theirs[:, names.index(name)], b.positions[:, b.names.index(name)], atol=1e-4
        )
