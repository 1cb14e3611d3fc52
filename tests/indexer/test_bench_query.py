"""``mocap bench query`` end to end on a small generated index: flat and IVF side by side."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from indexer.bench_query import bench_query, perturb_sequence
from mocap_cli.app import app


def test_sequence_perturbation_warps_scales_and_stays_finite() -> None:
    rng = np.random.default_rng(0)
    seq = np.cumsum(rng.normal(size=(60, 5)), axis=0).astype(np.float32)
    copies = [perturb_sequence(seq, rng) for _ in range(20)]
    lengths = {len(c) for c in copies}
    assert len(lengths) > 1 and min(lengths) >= 60 / 1.25 - 1 and max(lengths) <= 60 / 0.8 + 1
    assert all(c.dtype == np.float32 and np.isfinite(c).all() for c in copies)
    assert all(c.shape[1] == 5 for c in copies)
    assert not any(len(c) == 60 and np.allclose(c, seq) for c in copies)


@pytest.mark.parametrize("grow", ["sequence", "motion"])
def test_bench_reports_flat_and_ivf_on_the_same_library(
    built: tuple[Path, Path], grow: str
) -> None:
    _, index = built
    result = bench_query(
        index,
        n_clips=60 if grow == "motion" else 120,
        n_queries=2,
        grow="sequence" if grow == "sequence" else "motion",
        nprobe_sweep=(1, 64),
        progress=False,
    )
    json.dumps(result)  # printable
    n = 60 if grow == "motion" else 120
    assert result["clips"] == n and result["queries"] == 2 and result["grow"] == grow
    assert result["ivf"]["kind"] == "ivf-flat" and result["ivf"]["trained_on"] == n
    assert result["default_first_stage"] == "flat"  # 60 or 120 clips: under the policy's threshold
    assert 0.0 <= result["recall_at_20"] <= 1.0
    recall = result["candidate_recall_by_nprobe"]
    assert recall["64"] == 1.0  # 64 lists at most: every list scanned, the flat answer
    assert recall["1"] <= recall["64"]
    for side in ("flat", "ivf_timing"):
        assert result[side]["p50_ms"] <= result[side]["p99_ms"]
        assert result[side]["search_p50_ms"] > 0
    assert result["exhaustive"]["recall_at_20_flat"] <= 1.0
    memory = result["memory"]
    assert memory["disk_bundle_bytes"] > 0 and memory["vectors_faiss_bytes"]["ivf"] > 0
    assert result["build_s"]["grow_flat"] >= 0 and result["cores"] >= 1
    # the target's figures in one place, the default first stage against the flat reference
    target = result["target"]
    assert target["p50_ms"] <= target["p99_ms"] and 0.0 <= target["recall_at_20"] <= 1.0
    assert target["read_p50_ms"] > 0 and target["peak_rss_mb"] > 0
    assert result["reference_candidates"] == n  # 1,000 asked, the library is smaller
    assert set(result["candidate_sweep"]) == ({"100"} if n == 120 else set())
    # early abandoning changes nothing in the top 20
    assert result["early_abandoning"]["same_top_k"] == 1.0


def test_a_kept_growth_is_reused(built: tuple[Path, Path], tmp_path: Path) -> None:
    _, index = built
    kw = {"n_clips": 70, "n_queries": 1, "grow": "sequence", "nprobe_sweep": (1,)}
    first = bench_query(index, keep_grown=tmp_path / "grown", progress=False, **kw)  # type: ignore[arg-type]
    again = bench_query(index, keep_grown=tmp_path / "grown", progress=False, **kw)  # type: ignore[arg-type]
    assert not first["build_s"]["reused"] and again["build_s"]["reused"]
    assert (tmp_path / "grown" / "flat").is_dir()
    other = bench_query(
        index, keep_grown=tmp_path / "grown", progress=False, **{**kw, "n_clips": 80}
    )  # type: ignore[arg-type]
    assert not other["build_s"]["reused"] and other["clips"] == 80


def test_cli_prints_json_and_refuses_an_unknown_growth(built: tuple[Path, Path]) -> None:
    _, index = built
    runner = CliRunner()
    bad = runner.invoke(app, ["bench", "query", "--index", str(index), "--grow", "shuffle"])
    assert bad.exit_code == 2
    ok = runner.invoke(
        app,
        ["bench", "query", "--index", str(index), "--clips", "60", "--queries", "2",
         "--grow", "sequence", "--nlist", "8", "--nprobe", "2", "--exhaustive-up-to", "0"],
    )  # fmt: skip
    assert ok.exit_code == 0, ok.output
    result = json.loads(ok.stdout)
    assert result["ivf"]["nlist"] == 8 and result["ivf"]["nprobe"] == 2
    assert "exhaustive" not in result
    bad_sweep = runner.invoke(
        app, ["bench", "query", "--index", str(index), "--candidate-sweep", "100,many"]
    )
    assert bad_sweep.exit_code == 2
