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


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Files with a ``slow`` test first, the rest in their order: ``make test`` hands files to
    its two workers in this order, and a long file started last would finish alone."""
    slow_files = {item.path for item in items if item.get_closest_marker("slow") is not None}
    items.sort(key=lambda item: item.path not in slow_files)  # stable: order kept within each
