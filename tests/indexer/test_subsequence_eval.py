"""How `mocap eval subsequence` tells its misses apart (issue 19): the query's action with too
small an IoU, another action, or motion between the labelled intervals."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from indexer.subsequence_eval import Interval, assemble_bandai_takes, miss_kind
from motion.formats.bvh import write_bvh
from motion.sample_data import generate_clip

INTERVALS = [Interval("wave", 10.0, 14.0), Interval("clap", 14.0, 18.0)]


def test_a_span_over_half_of_the_action_is_a_hit() -> None:
    assert miss_kind((10.5, 13.5), "wave", INTERVALS, 0.5) is None


def test_a_span_mostly_on_the_action_but_too_short_is_a_boundary_miss() -> None:
    assert miss_kind((10.0, 11.5), "wave", INTERVALS, 0.5) == "right_action_low_iou"


def test_a_span_mostly_on_another_action_is_a_wrong_action() -> None:
    # overlaps the wave by 0.5 s and the clap by 3 s
    assert miss_kind((13.5, 17.0), "wave", INTERVALS, 0.5) == "wrong_action"


def test_a_span_between_the_intervals_is_unlabelled() -> None:
    assert miss_kind((2.0, 6.0), "wave", INTERVALS, 0.5) == "unlabelled"
    assert miss_kind((2.0, 6.0), "wave", [], 0.5) == "unlabelled"


def test_assembled_takes_list_their_queries_by_paths_that_resolve(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A relative Bandai-Namco folder (as in docs/BENCHMARKS.md) still gives a queries.csv
    whose files are found: the CSV's relative paths would be read from its own folder."""
    root = tmp_path / "bandai"
    data = root / "dataset-2" / "data"
    data.mkdir(parents=True)
    rows = ["file,dataset,content,session_group"]
    for i, label in enumerate(("walk", "wave", "jump", "kick")):
        name = f"dataset-2/data/{label}_{i}.bvh"
        write_bvh(generate_clip(label, np.random.default_rng(i)), root / name)
        rows.append(f"{name},dataset-2,{label},g{i % 2}")
    (root / "labels.csv").write_text("\n".join(rows) + "\n", encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "takes"
    summary = assemble_bandai_takes(Path("bandai"), out, clips_per_take=2)
    assert summary["takes"] == 6 and summary["clips_placed"] == 12
    with (out / "queries.csv").open(newline="", encoding="utf-8") as fh:
        listed = [Path(r["file"]) for r in csv.DictReader(fh)]
    assert len(listed) == 4
    assert all(p.is_absolute() and p.is_file() for p in listed)
