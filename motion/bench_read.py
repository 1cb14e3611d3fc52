"""``mocap bench read``: reading + forward kinematics + mapping + normalisation of BVH files.

The fast chain (the frame block parsed by one ``np.loadtxt`` call, Euler angles turned into
matrices by numpy) is timed against the baseline in the same run: the line-by-line parser and
scipy's ``from_euler``, which is what every read did before issue 19. Mapping and normalisation
are the same code in both. Each file is read from memory (its bytes), so the disk is not timed;
both chains must give the same normalised frames.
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
    """Normalised motion of one file and each stage's seconds."""
    t0 = time.perf_counter()
    clip = read_bvh(data, vectorised=vectorised)
    t1 = time.perf_counter()
    points = forward_kinematics(clip, euler=euler)
    t2 = time.perf_counter()
    common = map_to_common(points)
    t3 = time.perf_counter()
    normalised = normalise(common, mode="clip")
    t4 = time.perf_counter()
    return normalised, [t1 - t0, t2 - t1, t3 - t2, t4 - t3]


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
    """Median milliseconds per file of each stage, for the fast chain and the baseline.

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
    for key, rows in times.items():
        per_stage = np.array(rows) * 1e3
        report[f"{key}_ms"] = {
            s: round(statistics.median(per_stage[:, i]), 3) for i, s in enumerate(STAGES)
        }
        report[f"{key}_ms"]["total"] = round(statistics.median(per_stage.sum(axis=1)), 3)
        report[f"{key}_ms"]["read_kinematics"] = round(
            statistics.median(per_stage[:, :2].sum(axis=1)), 3
        )
    fast, base = report["fast_ms"], report["baseline_ms"]
    report["ratio_total"] = round(base["total"] / fast["total"], 2)
    report["ratio_read_kinematics"] = round(base["read_kinematics"] / fast["read_kinematics"], 2)
    report["max_abs_difference"] = worst
    report["frames_per_file_median"] = int(
        statistics.median(read_bvh(d).n_frames for _, d in named)
    )
    report["targets"] = {"read_normalise_ge_3x": bool(report["ratio_total"] >= TARGET_RATIO)}
    return report
