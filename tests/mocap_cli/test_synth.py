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
    looped = tmp_path / "looped"
    result = runner.invoke(app, [*args, "--seed", "7", "--out", str(looped), "--loop"])
    assert result.exit_code == 0, result.output
    loop = read_bvh(looped / "variant_000.bvh")
    assert loop.n_frames == clip.n_frames and not np.array_equal(loop.values, clip.values)
    strips = tmp_path / "strips"
    result = runner.invoke(
        app,
        ["synth", "filmstrips", "--model", str(model), "--clip", str(clip_files[0]),
         "--out", str(strips), "--variants", "1", "--loop"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert (strips / "comparison.png").stat().st_size > 0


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


def _library(clip_files: list[Path], folder: Path) -> Path:
    """A labelled library: the training walks and two generated runs (``labels.csv``)."""
    folder.mkdir()
    rows = ["file,label"]
    for i, path in enumerate(clip_files):
        write_bvh(read_bvh(path), folder / f"walk_{i}.bvh")
        rows.append(f"walk_{i}.bvh,walk")
    for i in range(2):
        write_bvh(generate_clip("run", np.random.default_rng(50 + i)), folder / f"run_{i}.bvh")
        rows.append(f"run_{i}.bvh,run")
    (folder / "labels.csv").write_text("\n".join(rows) + "\n")
    return folder


FAST = ["--param", "max_iter=10", "--param", "n_inducing=16", "--param", "max_opt_rows=150"]


def test_eval_synthesis_reports_the_realism_measures(
    clip_files: list[Path], tmp_path: Path
) -> None:
    library = _library(clip_files, tmp_path / "library")
    out = tmp_path / "eval"
    result = CliRunner().invoke(
        app,
        [
            "eval", "synthesis", *map(str, clip_files), "--library", str(library),
            "--labels", str(library / "labels.csv"), "--variants", "4", "--out", str(out),
            "--no-foot-cleanup", *FAST,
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
    assert "long" not in report and "loop" not in report  # only when asked for
    assert not (out / "long_pace.png").exists()


TOP_KEYS = {
    "training_clips", "class", "variants", "seconds", "seed", "variation", "variation_training",
    "variation_perlin", "jerk_cm_s3", "jerk_ratio", "jerk_ratio_perlin", "foot_slide_cm_per_s",
    "class_kept", "library_clips", "min_dtw_to_training", "mean_nearest_dtw_to_training",
    "copy_threshold", "train_s", "s_per_synth_second", "acceptance", "targets", "timing_targets",
    "pca1_std_ratio", "realism", "realism_targets",
}  # fmt: skip
"""``mocap eval synthesis``'s keys before ``--long-factor`` and ``--loop``."""

ISSUE_TARGETS = {
    "pca1_std_ratio_ge_0.95", "jerk_ratio_0.85_1.15", "foot_slide_le_training",
    "variation_ge_1.2x_training", "copied_le_takes_longest", "class_kept_1",
    "two_sample_le_0.65",
}  # fmt: skip


def test_eval_synthesis_long_and_loop(clip_files: list[Path], tmp_path: Path) -> None:
    library = _library(clip_files, tmp_path / "library")
    out = tmp_path / "eval"
    result = CliRunner().invoke(
        app,
        [
            "eval", "synthesis", *map(str, clip_files), "--library", str(library),
            "--labels", str(library / "labels.csv"), "--variants", "3", "--out", str(out),
            "--long-factor", "3", "--long-variants", "2", "--loop", *FAST,
        ],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    report = json.loads((out / "synthesis.json").read_text())
    assert set(report) == TOP_KEYS | {"long", "loop", "ablation"}
    takes = [read_bvh(p) for p in clip_files]
    mean_frames = np.mean([c.n_frames for c in takes])
    long = report["long"]
    assert long["factor"] == 3.0 and long["variants"] == 2 and long["parts"] == 10
    files = sorted((out / "long").glob("*.bvh"))
    assert len(files) == 2
    assert read_bvh(files[0]).n_frames == round(3 * mean_frames)
    assert long["seconds"] == pytest.approx(3 * mean_frames / takes[0].fps, abs=0.05)
    assert long["redraws"]["pieces"] >= 2 * 2  # drawn piece by piece
    assert len(long["pace_cm_s"]["by_part"]) == 10
    assert len(long["pace_cm_s"]["variants"]) == 2
    assert all(p > 20.0 for v in long["pace_cm_s"]["variants"] for p in v)  # they walk
    assert len(long["heading_drift_deg"]["training"]) == len(clip_files)
    assert len(long["realism"]["root_speed_cm_s"]["variants"]) == 2
    assert 0.0 <= long["class_kept"] <= 1.0 and long["variation"] > 0
    assert set(long["targets"]) == ISSUE_TARGETS | {
        "pace_all_parts_in_range_5pc", "heading_drift_le_takes_plus_5deg",
        "height_drift_le_takes_plus_2cm", "redraws_not_growing",
    }  # fmt: skip
    # the takes' two-sample figures are the main set's (computed once)
    assert long["realism"]["two_sample"]["perlin"] == report["realism"]["two_sample"]["perlin"]
    loop = report["loop"]
    assert loop["variants"] == 3
    loops = sorted((out / "loop").glob("*.bvh"))
    assert len(loops) == 3 and read_bvh(loops[0]).n_frames == loop["frames"]
    # whole cycles near the evaluation's length (MotionSynthesisModel.loop_frames, tested apart)
    assert loop["seconds"] == pytest.approx(loop["frames"] / takes[0].fps)
    for key in ("pose", "velocity", "root_velocity"):
        seam = loop["seam"][key]
        assert len(seam["ratios"]) == 3 and seam["max"] == max(seam["ratios"]) > 0
        assert 0 < seam["takes_p95"] <= seam["takes_p99"]
    assert set(loop["targets"]) == ISSUE_TARGETS | {
        "seam_pose_le_takes_p99", "seam_velocity_le_takes_p99",
        "seam_root_velocity_le_takes_p99", "speed_all_in_range_5pc",
    }  # fmt: skip
    assert loop["targets"]["seam_pose_le_takes_p99"] == (
        loop["seam"]["pose"]["max"] <= loop["seam"]["pose"]["takes_p99"]
    )
    assert (out / "long_pace.png").stat().st_size > 0


def test_bench_synthesis_against_a_folder(clip_files: list[Path], tmp_path: Path) -> None:
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    for path in clip_files:  # "their variants": the takes themselves, copied outright
        write_bvh(read_bvh(path), theirs / path.name)
    result = CliRunner().invoke(
        app, ["bench", "synthesis", *map(str, clip_files), "--against", str(theirs), *FAST]
    )
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert report["against"] == str(theirs)
    ours, other = report["ours"], report["theirs"]
    assert other["files"] == sorted(p.name for p in clip_files)
    assert ours["variants"] == other["variants"] == len(clip_files)
    assert ours["seconds"] == other["seconds"]  # as many and as long
    assert ours["s_per_synth_second"] > 0 and ours["train_s"] > 0
    assert "s_per_synth_second" not in other
    for side in (ours, other):
        assert set(side["realism"]) >= {"root_speed_cm_s", "two_sample", "longest_copied_stretch"}
    # the takes copied outright: every frame copied, speeds exactly the takes'
    copies = other["realism"]["longest_copied_stretch"]
    assert min(copies["variants"]) >= 0.9 * min(s * 15 for s in other["seconds"])
    assert not other["targets"]["copied_le_takes_longest"]
    assert other["summary"]["share_in_range"] == 1.0
    assert ours["targets"]["copied_le_takes_longest"]


def test_bench_synthesis_against_bad_folders(clip_files: list[Path], tmp_path: Path) -> None:
    runner = CliRunner()

    def bench(folder: Path) -> tuple[int, str]:
        got = runner.invoke(
            app, ["bench", "synthesis", *map(str, clip_files), "--against", str(folder)]
        )
        return got.exit_code, got.output

    empty = tmp_path / "empty"
    empty.mkdir()
    code, output = bench(empty)
    assert code == 2 and "empty" in output and "no .bvh file" in output
    code, output = bench(tmp_path / "missing")
    assert code == 2 and "missing" in output
    broken = tmp_path / "broken"
    broken.mkdir()
    write_bvh(read_bvh(clip_files[0]), broken / "a_good.bvh")
    (broken / "b_cut.bvh").write_text("HIERARCHY\nROOT a\n{\n")
    code, output = bench(broken)
    assert code == 2 and "b_cut.bvh" in output and "Traceback" not in output
    other = tmp_path / "other"
    other.mkdir()
    write_bvh(generate_clip("walk", np.random.default_rng(99)), other / "someone.bvh")
    code, output = bench(other)
    assert code == 2 and "someone.bvh" in output and "SkeletonMismatch" in output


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
