"""``mocap bench index-build`` at a tiny size: the JSON's shape (no timing is asserted), and the
Bandai-Namco-sized generated clips it measures by default."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motion.clip import POSITION_CHANNELS
from motion.formats.bvh import read_bvh
from worker.jobs.bench_index_build import (
    BANDAI_FRAMES,
    bandai_sized,
    bench_index_build,
    write_bandai_sized,
)


def test_generated_clips_are_bandai_namco_sized(tmp_path: Path) -> None:
    from motion.sample_data import generate_clip

    paths = write_bandai_sized(tmp_path, 6, seed=2)
    assert [p.name for p in paths][:2] == ["walk_0000.bvh", "run_0001.bvh"]
    for path in paths:
        clip = read_bvh(path)
        assert clip.fps == pytest.approx(30.0)
        assert BANDAI_FRAMES[0] <= clip.n_frames <= BANDAI_FRAMES[1]
        assert len(clip.joints) == 22 and clip.values.shape[1] == 22 * 6
        assert all(j.channels[:3] == POSITION_CHANNELS for j in clip.joints)
    # Played back and forth: continuous at the turn, and the joints hold their offsets.
    source = generate_clip("wave", np.random.default_rng(0))
    long = bandai_sized(source, 3 * source.n_frames)
    step = round(source.fps / 30)
    n = len(source.values[::step])
    np.testing.assert_array_equal(long.values[n - 2], long.values[n])
    assert [j.name for j in long.joints] == [j.name for j in source.joints]
    assert np.allclose(long.values[:, 6:9], source.joints[1].offset)  # joint 1's positions


@pytest.mark.slow
def test_the_benchmark_reports_every_figure(tmp_path: Path) -> None:
    result = bench_index_build(workers=(1, 2), clips=6, learn_on=4, shards=2, repeats=1)
    assert result["benchmark"] == "index-build"
    assert result["source"]["clips"] == 6 and result["source"]["fps"] == [30.0]
    assert result["machine"]["cpus"] >= 1 and len(result["machine"]["load_before"]) == 3
    assert result["learning"]["learn_on"] == 4
    assert result["in_process"]["clips_per_s_median"] > 0
    runs = {r["workers"]: r for r in result["worker_runs"]}
    assert sorted(runs) == [1, 2]
    for count, run in runs.items():
        assert run["shards"] == 2 and len(run["wall_s"]) == 1
        assert run["wall_clips_per_s_median"] > 0 and run["per_process_clips_per_s_median"] > 0
        assert run["per_process_clips_per_cpu_s_median"] > 0
        assert 1 <= len(run["per_process"]) <= count
        assert sum(p["clips"] for p in run["per_process"]) == 6
    assert result["speedup_2_vs_1"] > 0 and result["jobs_over_in_process_1_worker"] > 0
    assert set(result["targets"]) >= {"clips_per_s_per_worker_met", "speedup_met"}
