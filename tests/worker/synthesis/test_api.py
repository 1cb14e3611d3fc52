"""``worker.synthesis.api.synthesise``: train and sample in one call, with progress."""

from __future__ import annotations

from pathlib import Path

import pytest

from motion.clip import BvhClip
from motion.formats.bvh import write_bvh
from worker.synthesis.api import synthesise


@pytest.fixture(scope="module")
def clip_files(walk_clips: list[BvhClip], tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    folder = tmp_path_factory.mktemp("train")
    return [write_bvh(c, folder / f"walk_{i}.bvh") for i, c in enumerate(walk_clips[:3])]


def test_synthesise_entry_point(clip_files: list[Path], tmp_path: Path) -> None:
    stages: list[str] = []
    written = synthesise(
        clips=clip_files,
        variants=2,
        seconds=1.0,
        seed=3,
        out_dir=tmp_path,
        progress=lambda stage, frac: stages.append(stage),
        params={"max_iter": 10, "n_inducing": 16, "max_opt_rows": 150},
    )
    assert [v.path.name for v in written] == ["variant_000.bvh", "variant_001.bvh"]
    assert all(v.rejected >= 0 and (v.accepted or v.rejected > 0) for v in written)
    assert any(s.startswith("fitting") for s in stages) and stages[-1] == "sampling"
