"""``mocap bench read``'s report (the timing itself is judged in docs/BENCHMARKS.md)."""

from __future__ import annotations

from motion.bench_read import STAGES, bench_read


def test_the_report_has_both_chains_stages_ratio_and_target() -> None:
    report = bench_read(n_sample=2, repeats=1)
    assert report["files"] == 2 and report["frames_per_file_median"] > 0
    for chain in ("fast_ms", "baseline_ms"):
        assert set(report[chain]) == {*STAGES, "total", "read_kinematics"}
        assert all(v > 0 for v in report[chain].values())
    assert report["ratio_total"] > 0 and report["ratio_read_kinematics"] > 0
    best = report["best_of_repeats_total_ms"]
    assert set(best) == {"fast", "baseline"} and all(v > 0 for v in best.values())
    ratio = best["baseline"] / best["fast"]  # of the rounded figures: equal to 0.01
    assert abs(report["ratio_total_best_of_repeats"] - ratio) < 0.011
    assert set(report["cpu_total_ms"]) == {"fast", "baseline"}
    assert all(v > 0 for v in report["cpu_total_ms"].values()) and report["ratio_total_cpu"] > 0
    # Both chains normalise to the same frames.
    assert report["max_abs_difference"] < 1e-9
    assert set(report["targets"]) == {"read_normalise_ge_3x"}
