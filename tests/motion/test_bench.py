"""``mocap bench mapping``'s rig and report (the timing itself is judged in docs/BENCHMARKS.md)."""

from __future__ import annotations

import numpy as np

from motion import skeleton
from motion.bench import RIG_POINTS, bench_mapping, big_rig
from motion.mapping import map_to_common


def test_the_big_rig_maps_by_structure_onto_the_untouched_skeletons_joints() -> None:
    base, rig = big_rig(seed=3)
    assert len(rig.names) == RIG_POINTS and all(n.startswith("bone") for n in rig.names)
    mapped, truth = map_to_common(rig), map_to_common(base)
    assert mapped.report.table == "structure" and truth.report.table == "unreal"
    # The hands may be taken at the bench's fingers (fixed offsets, not a real hand); the rest
    # is the same joint.
    body = [i for i, name in enumerate(skeleton.JOINTS) if not name.startswith("Hand")]
    np.testing.assert_allclose(mapped.positions[:, body], truth.positions[:, body], atol=1e-9)


def test_the_report_has_medians_ratio_and_target() -> None:
    report = bench_mapping(repeats=2)
    assert report["rig_points"] == RIG_POINTS
    assert report["structural_median_ms"] > 0 and report["baseline_table_median_ms"] > 0
    assert report["ratio"] > 0 and set(report["targets"]) == {"structural_le_5ms"}
