"""The issue's targets on Bandai-Namco dataset-2 walk_normal and run_normal (data tier)."""

from __future__ import annotations

import json
from pathlib import Path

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
