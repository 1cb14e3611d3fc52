"""Subsequence search on an opened index bundle (``LibraryIndex.search(..., subsequence=True)``).

The windows of the first stage are read from the bundle's ``subsequence.json`` sidecar when
it matches the bundle, else computed from the stored sequences on first use (and kept for the
index's lifetime). See :mod:`indexer.subsequence` for the method.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from indexer.body import Body
from indexer.catalog import ClipFilter
from indexer.engine import BodyQuery, ClipCode
from indexer.sequences import SequenceEncoder
from indexer.subsequence import (
    FacingQuery,
    StretchHit,
    StretchSearch,
    SubsequenceParams,
    TurnableQuery,
    WindowIndex,
    Windowing,
    mean_facing,
    stance_centre,
    write_sidecar,
)
from motion.errors import MotionError
from motion.normalise import NormalisedMotion

if TYPE_CHECKING:
    from indexer.library_index import Hit, LibraryIndex

SUBSEQUENCE_METHODS = ("embed+band-dtw", "band-dtw")
"""Methods that can search inside clips: the first searches windows first on large libraries,
the second scans every stretch of every clip."""


class SubsequenceMethodError(MotionError):
    """Subsequence search asked of a method that compares whole-clip codes (HTTP 422)."""


def check_subsequence_method(method: str) -> None:
    if method not in SUBSEQUENCE_METHODS:
        raise SubsequenceMethodError(
            f"method {method!r} compares whole clips only; subsequence search needs "
            f"{' or '.join(SUBSEQUENCE_METHODS)}"
        )


def _searcher(library: LibraryIndex) -> StretchSearch:
    cached = getattr(library, "_stretch_search", None)
    if isinstance(cached, StretchSearch):
        return cached
    fps = library.model.sequences.target_fps
    searcher = StretchSearch(
        library._sequence_store(),
        fps,
        SubsequenceParams(),
        squared=library.params.squared,
        decode=(library.model.sequences.mean_, library.model.sequences.components_),
        centre=stance_centre(library.model.sequences),
    )
    library._stretch_search = searcher  # type: ignore[attr-defined]
    return searcher


def record_windows(index_dir: Path, windowing: Windowing | None = None) -> dict[str, Any]:
    """Compute the first-stage windows of a bundle and write its ``subsequence.json`` sidecar."""
    from indexer.library_index import LibraryIndex

    with LibraryIndex(index_dir) as library:
        fps = library.model.sequences.target_fps
        windows = WindowIndex.build(library._sequence_store(), windowing or Windowing(fps=fps))
        path = write_sidecar(library.bundle.path, windows, library.bundle.manifest)
    return {"file": str(path), "windows": len(windows), "windowing": windows.windowing.as_dict()}


def query_stretches(
    searcher: StretchSearch,
    encoder: SequenceEncoder,
    motion: NormalisedMotion,
    k: int,
    *,
    rows: NDArray[np.int64] | None = None,
    code: ClipCode | None = None,
    part: BodyQuery | None = None,
    exhaustive: bool = False,
    timings: dict[str, float] | None = None,
) -> list[StretchHit]:
    """The ``k`` best stretches for a query motion, its sequence turned to each stretch's
    facing; ``code``: the query already encoded by ``encoder``; ``part``: a body part."""
    if code is None:
        sequence = encoder.sequence(motion)
        reliability = encoder.reliability(motion)
    else:
        sequence, reliability = code.sequence, code.reliability
    return searcher.search(
        sequence,
        k,
        rows=rows,
        steps=part.steps if part is not None else reliability,
        root=part.root if part is not None else None,
        facing=FacingQuery(yaw=mean_facing(motion), encode=TurnableQuery(encoder, motion).sequence),
        exhaustive=exhaustive,
        timings=timings,
    )


def search_stretches(
    library: LibraryIndex,
    motion: NormalisedMotion,
    *,
    k: int,
    method: str,
    filters: ClipFilter | None,
    exclude: Iterable[int],
    body: Body,
) -> tuple[list[Hit], dict[str, float]]:
    """The ``k`` best stretches of the library's clips for ``motion``, merged per clip."""
    from indexer.library_index import Hit

    check_subsequence_method(method)
    t0 = time.perf_counter()
    code = library.encode(motion)
    part = None if body.is_whole else BodyQuery.of(library.model.sequences, motion, body)
    t1 = time.perf_counter()
    ids = library.bundle.ids
    allowed = library.bundle.ids_matching(filters) if filters is not None else ids
    excluded = np.fromiter(exclude, dtype=np.int64)
    if excluded.size:
        allowed = np.setdiff1d(allowed, excluded)
    if allowed.size == 0:
        return [], {"encode_ms": (t1 - t0) * 1e3}
    searcher = _searcher(library)
    rows = np.searchsorted(ids, allowed).astype(np.int64)
    stages: dict[str, float] = {}
    found = query_stretches(
        searcher,
        library.model.sequences,
        motion,
        k,
        rows=rows,
        code=code,
        part=part,
        exhaustive=method == "band-dtw",
        timings=stages,
    )
    t2 = time.perf_counter()
    records = {r.id: r for r in library.bundle.records([int(ids[h.row]) for h in found])}
    sizes = searcher.sizes
    hits = []
    for h in found:
        record = records[int(ids[h.row])]
        # sequence frame i is at i · duration / (frames − 1) seconds
        step = record.duration_s / max(int(sizes[h.row]) - 1, 1)
        hits.append(
            Hit(
                id=record.id,
                score=h.score,
                label=record.label,
                source_path=record.source_path,
                duration_s=record.duration_s,
                tags=tuple(record.tags),
                start_s=round(h.start * step, 3),
                end_s=round(min((h.start + h.length - 1) * step, record.duration_s), 3),
            )
        )
    timings = {
        "encode_ms": (t1 - t0) * 1e3,
        "stretch_ms": (t2 - t1) * 1e3,
        **{f"stretch_{n}": v for n, v in stages.items() if n.endswith("_ms")},
        "stretches_compared": stages.get("stretches_compared", 0.0),
        "total_ms": (time.perf_counter() - t0) * 1e3,
    }
    return hits, timings
