"""A real uvicorn server on a free loopback port, over a generated sample library."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from indexer.library_build import build_index
from indexer.library_index import read_labels
from motion.sample_data import generate_library
from tests.support.servers import (
    LiveServer,
    serving,
)


@pytest.fixture(scope="session")
def sample_library(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Generated clips (4 per class) and an index bundle built over them."""
    root = Path(tmp_path_factory.mktemp("service-lib"))
    generate_library(root / "lib", clips_per_class=4, seed=11)
    labels = read_labels(root / "lib" / "labels.csv", "label")
    build_index([root / "lib"], root / "index", labels=labels, progress=False)
    return root / "lib", root / "index"


@pytest.fixture(scope="module")
def live(
    sample_library: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory
) -> Iterator[LiveServer]:
    """A server over its own copy of the sample index (tests may add and remove clips)."""
    with serving(sample_library, Path(tmp_path_factory.mktemp("server"))) as server:
        yield server
