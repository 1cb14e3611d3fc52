"""Shared fixtures. The real-data tier finds ../shared/data beside the project root."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.support.paths import SHARED_DATA

pytest_plugins = ["tests.support.databases"]


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The real data folder; its absence fails the data tier rather than skipping it."""
    assert SHARED_DATA.is_dir(), f"the data tier needs {SHARED_DATA} (see ../shared/data/README.md)"
    return SHARED_DATA


# The longest test files, longest first, by `pytest --durations` on the 2-core machine
# (2026-12-22): they start before everything else so that none of them runs alone at the end.
LONGEST_FILES = (
    "tests/service/test_openapi_schemathesis.py",  # 546 s
    "tests/worker/correction/test_real_data.py",  # data tier: the training fixture
    "tests/worker/synthesis/test_synthesis_real_data.py",  # 367 s
    "tests/indexer/test_retrieval_real_data.py",  # 340 s
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The longest files first, then files with a ``slow`` test, then the rest in their order:
    ``make test`` hands files to its two workers in this order (``--no-loadscope-reorder``)."""
    root = Path(__file__).resolve().parent.parent
    slow_files = {item.path for item in items if item.get_closest_marker("slow") is not None}

    def rank(item: pytest.Item) -> tuple[int, int]:
        relative = item.path.relative_to(root).as_posix()
        if relative in LONGEST_FILES:
            return 0, LONGEST_FILES.index(relative)
        return (1, 0) if item.path in slow_files else (2, 0)

    items.sort(key=rank)  # stable: the order within each rank is kept
