"""``mocap synth train|sample`` on generated clips, and the CLI's typed errors (exit code 2)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mocap_cli.app import app
from motion.clip import BvhClip
from motion.formats.bvh import read_bvh, write_bvh
from motion.sample_data import generate_clip


@pytest.fixture(scope="module")
def clip_files(walk_clips: list[BvhClip], tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    folder = tmp_path_factory.mktemp("train")
    return [write_bvh(c, folder / f"walk_{i}.bvh") for i, c in enumerate(walk_clips[:3])]


def test_train_then_sample(clip_files: list[Path], tmp_path: Path) -> None:
    runner = CliRunner()
    model = tmp_path / "walk.npz"
    fast = ["--max-iter", "10", "--inducing", "16"]
    result = runner.invoke(
        app, ["synth", "train", *map(str, clip_files), "--model", str(model), *fast]
    )
    assert result.exit_code == 0, result.output
    out = tmp_path / "variants"
    args = ["synth", "sample", "--model", str(model), "--variants", "2", "--seconds", "1.5"]
    result = runner.invoke(app, [*args, "--seed", "7", "--out", str(out)])
    assert result.exit_code == 0, result.output
    files = sorted(out.glob("*.bvh"))
    assert len(files) == 2
    clip = read_bvh(files[0])
    assert clip.n_frames == round(1.5 * clip.fps)


def test_errors_exit_2_with_the_file(clip_files: list[Path], tmp_path: Path) -> None:
    runner = CliRunner()
    result = runner.invoke(app, ["synth", "train", str(clip_files[0]), "--model", "m.npz"])
    assert result.exit_code == 2
    assert "TooFewClips" in result.output
    other = write_bvh(generate_clip("walk", np.random.default_rng(99)), tmp_path / "other.bvh")
    result = runner.invoke(
        app, ["synth", "train", str(clip_files[0]), str(other), "--model", "m.npz"]
    )
    assert result.exit_code == 2
    assert "other.bvh" in result.output and "SkeletonMismatch" in result.output
    bad = tmp_path / "bad.npz"
    bad.write_text("garbage")
    result = runner.invoke(
        app, ["synth", "sample", "--model", str(bad), "--out", str(tmp_path / "o")]
    )
    assert result.exit_code == 2
    assert "ModelFile" in result.output and "bad.npz" in result.output
    first = read_bvh(clip_files[0])
    short = write_bvh(
        BvhClip(joints=first.joints, values=first.values[:5], frame_time=first.frame_time),
        tmp_path / "short.bvh",
    )
    result = runner.invoke(
        app, ["synth", "train", str(clip_files[0]), str(short), "--model", "m.npz"]
    )
    assert result.exit_code == 2
    assert "ClipTooShort" in result.output and "short.bvh" in result.output
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(b"PK\x03\x04" + b"\0" * 40)  # a zip (npz) cut short
    result = runner.invoke(
        app, ["synth", "sample", "--model", str(truncated), "--out", str(tmp_path / "o")]
    )
    assert result.exit_code == 2
    assert "ModelFile" in result.output and "truncated.npz" in result.output
    broken = tmp_path / "broken.bvh"
    broken.write_text("HIERARCHY\nROOT a\n{\n")
    result = runner.invoke(
        app, ["synth", "train", str(broken), str(clip_files[0]), "--model", "m.npz"]
    )
    assert result.exit_code == 2 and "broken.bvh" in result.output


def test_eval_synthesis_reports_the_realism_measures(
    clip_files: list[Path], tmp_path: Path
) -> None:
    library = tmp_path / "library"
    library.mkdir()
    rows = ["file,label"]
    for i, path in enumerate(clip_files):
        write_bvh(read_bvh(path), library / f"walk_{i}.bvh")
        rows.append(f"walk_{i}.bvh,walk")
    for i in range(2):
        write_bvh(generate_clip("run", np.random.default_rng(50 + i)), library / f"run_{i}.bvh")
        rows.append(f"run_{i}.bvh,run")
    (library / "labels.csv").write_text("\n".join(rows) + "\n")
    out = tmp_path / "eval"
    fast = ["--param", "max_iter=10", "--param", "n_inducing=16", "--param", "max_opt_rows=150"]
    result = CliRunner().invoke(
        app,
        [
            "eval", "synthesis", *map(str, clip_files), "--library", str(library),
            "--labels", str(library / "labels.csv"), "--variants", "4", "--out", str(out),
            "--no-foot-cleanup", *fast,
        ],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    report = json.loads((out / "synthesis.json").read_text())
    assert report["ablation"] == {
        "params": {"max_iter": 10, "n_inducing": 16, "max_opt_rows": 150},
        "foot_cleanup": False,
    }
    r = report["realism"]
    assert len(r["root_speed_cm_s"]["variants"]) == 4
    assert 0.0 <= r["root_speed_cm_s"]["share_in_range"] <= 1.0
    for key in ("pca1_std_ratio", "jerk_ratio", "foot_slide_cm_per_s"):
        assert len(r[key]["variants"]) == 4
        assert r[key]["training"]["min"] <= r[key]["training"]["max"]
    assert np.isclose(np.mean(r["pca1_std_ratio"]["variants"]), report["pca1_std_ratio"])
    assert np.isclose(np.mean(r["jerk_ratio"]["variants"]), report["jerk_ratio"])
    copies = r["longest_copied_stretch"]
    assert copies["max_variants"] == max(copies["variants"]) >= 0
    for key in ("variants", "perlin"):
        assert 0.0 <= r["two_sample"][key]["accuracy"] <= 1.0
    assert r["two_sample"]["takes_vs_takes"]["accuracy"] is None  # one take against two
    assert set(report["realism_targets"]) == {
        "speed_all_in_range_5pc", "pca1_std_ratio_ge_0.95", "jerk_ratio_0.85_1.15",
        "foot_slide_le_training", "variation_ge_1.2x_training", "copied_le_takes_longest",
        "class_kept_1", "two_sample_le_0.65",
    }  # fmt: skip
    assert (out / "realism.png").stat().st_size > 0 and (out / "pca_variants.png").is_file()


def test_eval_synthesis_refuses_an_unknown_parameter(
    clip_files: list[Path], tmp_path: Path
) -> None:
    result = CliRunner().invoke(
        app,
        [
            "eval", "synthesis", *map(str, clip_files), "--library", str(tmp_path),
            "--labels", str(tmp_path / "l.csv"), "--out", str(tmp_path), "--param", "warp=3",
        ],
    )  # fmt: skip
    assert result.exit_code == 2
    assert "warp=3" in result.output
