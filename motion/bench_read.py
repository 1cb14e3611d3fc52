"""``mocap bench read``: reading + forward kinematics + mapping + normalisation of BVH files.

The fast chain (the hierarchy in one pass over its lines, the frame block parsed by a numba
kernel with ``np.loadtxt`` behind it, one numba kernel from channel values to world positions)
is timed against the baseline in the same run: the token-by-token hierarchy parser, the
line-by-line frame parser and scipy's ``from_euler``, which is what every read did before
issue 19. Mapping and normalisation are the same code in both. Each file is read from memory
(its bytes), so the disk is not timed; both chains must give the same normalised frames.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from motion.formats.bvh import read_bvh
from motion.kinematics import Euler, forward_kinematics
from motion.mapping import map_to_common
from motion.normalise import NormalisedMotion, normalise

TARGET_RATIO = 3.0
STAGES = ("read", "kinematics", "mapping", "normalise")


def _chain(data: bytes, *, vectorised: bool, euler: Euler) -> tuple[NormalisedMotion, list[float]]:
    """Normalised motion of one file, each stage's seconds, and the whole chain's CPU seconds
    (this thread's: time the machine gave to other processes is not in it)."""
    c0 = time.thread_time()
    t0 = time.perf_counter()
    clip = read_bvh(data, vectorised=vectorised)
    t1 = time.perf_counter()
    points = forward_kinematics(clip, euler=euler)
    t2 = time.perf_counter()
    common = map_to_common(points)
    t3 = time.perf_counter()
    normalised = normalise(common, mode="clip")
    t4 = time.perf_counter()
    cpu = time.thread_time() - c0
    return normalised, [t1 - t0, t2 - t1, t3 - t2, t4 - t3, cpu]


def _sample_files(n: int) -> list[tuple[str, bytes]]:
    """Generated clips (the sample library's performer: 22 joints, a few seconds each)."""
    import tempfile

    from motion.formats.bvh import write_bvh
    from motion.sample_data import CLASSES, generate_clip

    rng = np.random.default_rng(0)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(n):
            clip = generate_clip(CLASSES[i % len(CLASSES)], rng)
            path = write_bvh(clip, Path(tmp) / f"clip_{i}.bvh")
            out.append((path.name, path.read_bytes()))
    return out


def bench_read(
    files: Sequence[Path] = (), *, n_sample: int = 12, repeats: int = 5
) -> dict[str, Any]:
    """Median milliseconds per file of each stage, for the fast chain and the baseline; the
    median over files of each file's fastest pass (``best_of_repeats_total_ms``); the median
    CPU time of the thread per chain (``cpu_total_ms``). On a loaded machine the wall-clock
    medians carry the time other processes took; the other two figures much less of it.

    Parameters
    ----------
    files : sequence of Path
        BVH files to read (empty: ``n_sample`` generated clips).
    repeats : int
        Passes over the files; the two chains alternate file by file so that both see the same
        machine load.
    """
    named = [(p.name, p.read_bytes()) for p in files] if files else _sample_files(n_sample)
    chains: dict[str, Callable[[bytes], tuple[NormalisedMotion, list[float]]]] = {
        "fast": lambda d: _chain(d, vectorised=True, euler="numba"),
        "baseline": lambda d: _chain(d, vectorised=False, euler="scipy"),
    }
    times: dict[str, list[list[float]]] = {k: [] for k in chains}
    for run in chains.values():  # load numba's cached kernels before timing
        run(named[0][1])
    worst = 0.0
    for _ in range(repeats):
        for _name, data in named:
            results = {}
            for key, run in chains.items():
                results[key], stage_s = run(data)
                times[key].append(stage_s)
            worst = max(
                worst,
                float(np.abs(results["fast"].positions - results["baseline"].positions).max()),
            )
    report: dict[str, Any] = {"files": len(named), "repeats": repeats}
    cpu = {key: np.array(rows)[:, len(STAGES)] * 1e3 for key, rows in times.items()}
    times = {key: [row[: len(STAGES)] for row in rows] for key, rows in times.items()}
    for key, rows in times.items():
        per_stage = np.array(rows) * 1e3
        report[f"{key}_ms"] = {
            s: round(statistics.median(per_stage[:, i]), 3) for i, s in enumerate(STAGES)
        }
        report[f"{key}_ms"]["total"] = round(statistics.median(per_stage.sum(axis=1)), 3)
        report[f"{key}_ms"]["read_kinematics"] = round(
            statistics.median(per_stage[:, :2].sum(axis=1)), 3
        )
    # Each file's fastest pass (a pass preempted by another process only ever adds time), then
    # the median over files: steadier than the median of every pass on a loaded machine.
    best = {
        key: float(
            np.median((np.array(rows) * 1e3).sum(axis=1).reshape(repeats, len(named)).min(axis=0))
        )
        for key, rows in times.items()
    }
    report["best_of_repeats_total_ms"] = {key: round(v, 3) for key, v in best.items()}
    report["ratio_total_best_of_repeats"] = round(best["baseline"] / best["fast"], 2)
    # The thread's CPU time of the whole chain, median of every pass.
    cpu_ms = {key: float(np.median(v)) for key, v in cpu.items()}
    report["cpu_total_ms"] = {key: round(v, 3) for key, v in cpu_ms.items()}
    report["ratio_total_cpu"] = round(cpu_ms["baseline"] / cpu_ms["fast"], 2)
    fast, base = report["fast_ms"], report["baseline_ms"]
    report["ratio_total"] = round(base["total"] / fast["total"], 2)
    report["ratio_read_kinematics"] = round(base["read_kinematics"] / fast["read_kinematics"], 2)
    report["max_abs_difference"] = worst
    report["frames_per_file_median"] = int(
        statistics.median(read_bvh(d).n_frames for _, d in named)
    )
    report["targets"] = {"read_normalise_ge_3x": bool(report["ratio_total"] >= TARGET_RATIO)}
    return report
