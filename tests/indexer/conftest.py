"""A small generated library and its index, built once per test module (tests may change it)."""

from __future__ import annotations

from pathlib import Path

import pytest

from indexer.library_build import build_index
from indexer.library_index import read_labels
from motion.sample_data import generate_library


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Three generated clips per class (24) in ``lib`` and their index bundle in ``index``."""
    root = Path(tmp_path_factory.mktemp("lib"))
    generate_library(root / "lib", clips_per_class=3, seed=4)
    labels = read_labels(root / "lib" / "labels.csv", "label")
    report = build_index([root / "lib"], root / "index", labels=labels, progress=False)
    assert len(report.added) == 24 and not report.skipped
    return root / "lib", root / "index"
