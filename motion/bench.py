"""``mocap bench mapping``: the structural mapper on a 173-point rig against a table mapping.

The rig is a generated performer (22 joints and 5 End Sites) with what a MakeHuman-style export
adds: five four-joint fingers per hand with End Sites, and a face of short chains and leaves
(jaw, tongue, eyes, lids, brows, lips, cheeks) until it has 173 points; every name is replaced.
The baseline, timed in the same run, is the name table on the untouched 27-point skeleton.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

from motion.clip import FloatArray, PointMotion
from motion.kinematics import forward_kinematics
from motion.mapping import map_to_common
from motion.sample_data import generate_clip

RIG_POINTS = 173
TARGET_MS = 5.0


def _grow(points: PointMotion, parent: int, offsets: FloatArray) -> PointMotion:
    """Append a chain of points below ``parent``, each at a fixed world offset from the last."""
    assert points.parents is not None
    rest = points.meta["rest"]
    assert isinstance(rest, np.ndarray)
    positions, rests, parents = [points.positions], [rest], list(points.parents)
    at, at_rest = points.positions[:, parent], rest[parent]
    for off in offsets:
        at, at_rest = at + off, at_rest + off
        positions.append(at[:, None])
        rests.append(at_rest[None])
        parents.append(parent)
        parent = len(parents) - 1
    names = points.names + [f"x{len(points.names) + k}" for k in range(len(offsets))]
    return PointMotion(
        names=names,
        positions=np.concatenate(positions, axis=1),
        fps=points.fps,
        parents=parents,
        meta={"rest": np.concatenate(rests)},
    )


def big_rig(seed: int = 0) -> tuple[PointMotion, PointMotion]:
    """The untouched performer and its 173-point MakeHuman-style version (names replaced)."""
    base = forward_kinematics(generate_clip("walk", np.random.default_rng(seed)))
    rig = base
    for side, sign in (("l", 1.0), ("r", -1.0)):
        wrist = rig.names.index(f"hand_{side}")
        for spread in (-3.0, -1.5, 0.0, 1.5, 3.0):
            step = np.array([sign * 2.5, 0.0, spread])
            rig = _grow(rig, wrist, np.array([step * 1.6, step, step, step * 0.8]))
    head = rig.names.index("head")
    rng = np.random.default_rng(seed)
    while len(rig.names) < RIG_POINTS:
        length = min(int(rng.integers(1, 4)), RIG_POINTS - len(rig.names))
        offsets = rng.uniform([-4.0, 2.0, 4.0], [4.0, 12.0, 10.0], size=(length, 3)) / length
        rig = _grow(rig, head, offsets)
    rig.names = [f"bone{k:03d}" for k in range(len(rig.names))]
    return base, rig


def _median_ms(run: Any, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        run()
        times.append((time.perf_counter() - began) * 1000.0)
    return statistics.median(times)


def bench_mapping(repeats: int = 20, seed: int = 0) -> dict[str, Any]:
    """Median milliseconds of both mappings over ``repeats`` runs, their ratio, the target."""
    base, rig = big_rig(seed)
    mapped = map_to_common(rig)
    assert mapped.report.table == "structure", mapped.report.table
    structural = _median_ms(lambda: map_to_common(rig), repeats)
    table = _median_ms(lambda: map_to_common(base), repeats)
    return {
        "benchmark": "mapping",
        "rig_points": len(rig.names),
        "frames": rig.n_frames,
        "repeats": repeats,
        "structural_median_ms": round(structural, 3),
        "baseline_table_median_ms": round(table, 3),
        "ratio": round(structural / table, 2),
        "targets": {f"structural_le_{TARGET_MS:g}ms": structural <= TARGET_MS},
    }
