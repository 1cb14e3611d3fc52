"""The DTW retrieval baseline on Bandai-Namco dataset-2 (224 clips, class = content).

Per-clip normalisation with the root velocity (``frame_vectors()`` in clip mode), leave-one-out
and cross-group. The prototype outside this repository measured mAP 0.79; the gate here is 0.70.
Run with ``-s`` to see the measured figures.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from indexer.dtw import dtw_distances, dtw_matrix, motion_sequence
from indexer.evaluation import RetrievalReport, evaluate
from indexer.library import LabelledLibrary, load_labelled
from motion.clip import FloatArray

pytestmark = pytest.mark.data

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
TARGET_FPS = 15.0
MIN_MAP = 0.70
TIMED_QUERIES = 8


@pytest.fixture(scope="module")
def bandai() -> LabelledLibrary:
    assert DATA.is_dir(), f"the data tier needs {DATA.resolve()} (see ../shared/data/README.md)"
    library = load_labelled(
        DATA / "bandai-namco",
        label_column="content",
        group_column="session_group",
        filters={"dataset": "dataset-2"},
        mode="clip",
        progress=False,
    )
    assert len(library) == 224 and len(library.classes) == 10
    return library


def _query_ms(sequences: list[FloatArray]) -> list[float]:
    """Milliseconds of one query against the other clips, for evenly spread queries."""
    times = []
    for i in np.linspace(0, len(sequences) - 1, TIMED_QUERIES).astype(int):
        others = sequences[:i] + sequences[i + 1 :]
        start = time.perf_counter()
        dtw_distances(sequences[i], others)
        times.append((time.perf_counter() - start) * 1e3)
    return times


def _baseline(library: LabelledLibrary, target_fps: float | None) -> tuple[FloatArray, list[float]]:
    sequences = [motion_sequence(m, target_fps=target_fps) for m in library.motions]
    assert all(s.shape[1] == 63 for s in sequences)  # 60 joint coordinates + root velocity
    return dtw_matrix(sequences), _query_ms(sequences)


def _show(name: str, report: RetrievalReport) -> None:
    print(
        f"\n{name}: mAP {report.map:.3f}, P@10 {report.precision_at_10:.3f}, "
        f"P@class {report.precision_at_class:.3f}, tp_top20 {report.tp_top20:.3f}, "
        f"chance {report.chance_map:.3f}, query p50 {report.query_ms_p50:.0f} ms "
        f"(1 vs {report.n_clips - 1})"
    )


@pytest.fixture(scope="module")
def at_15_fps(bandai: LabelledLibrary) -> tuple[FloatArray, list[float]]:
    return _baseline(bandai, TARGET_FPS)


def test_dtw_baseline_leave_one_out_at_15_fps(
    bandai: LabelledLibrary, at_15_fps: tuple[FloatArray, list[float]]
) -> None:
    distances, query_ms = at_15_fps
    report = evaluate(distances, bandai.labels, higher_is_better=False, query_ms=query_ms)
    _show("DTW, 15 fps, leave-one-out", report)
    assert report.n_queries == 224 and report.n_classes == 10
    assert report.chance_map == pytest.approx(0.118, abs=0.005)
    assert report.map >= MIN_MAP
    assert report.precision_at_10 >= MIN_MAP


def test_dtw_baseline_cross_group_at_15_fps(
    bandai: LabelledLibrary, at_15_fps: tuple[FloatArray, list[float]]
) -> None:
    distances, query_ms = at_15_fps
    report = evaluate(
        distances,
        bandai.labels,
        higher_is_better=False,
        groups=bandai.groups,
        query_ms=query_ms,
    )
    _show("DTW, 15 fps, cross-group (session_group)", report)
    assert report.protocol == "cross-group" and report.n_queries == 224
    assert report.map >= MIN_MAP


@pytest.mark.slow
def test_dtw_baseline_leave_one_out_at_native_30_fps(bandai: LabelledLibrary) -> None:
    distances, query_ms = _baseline(bandai, None)
    report = evaluate(distances, bandai.labels, higher_is_better=False, query_ms=query_ms)
    _show("DTW, native 30 fps, leave-one-out", report)
    assert report.map >= MIN_MAP
