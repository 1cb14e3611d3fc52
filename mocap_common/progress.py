"""Progress bars for long offline work (tqdm), switched off in quiet contexts."""

from __future__ import annotations

from collections.abc import Iterable
from typing import TypeVar

from tqdm.auto import tqdm

T = TypeVar("T")


def progress_bar(
    items: Iterable[T], description: str, *, enabled: bool = True, total: int | None = None
) -> tqdm[T]:
    """A tqdm bar over ``items`` (a no-op display when ``enabled`` is False)."""
    return tqdm(
        items, desc=description, disable=not enabled, total=total, leave=False, dynamic_ncols=True
    )
