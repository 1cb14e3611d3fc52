"""``mocap synth train|sample`` on generated clips, and the CLI's typed errors (exit code 2)."""

from __future__ import annotations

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
