"""Data tier: subsequence search inside long recordings (issue 19), through the console script.

UTKinect s01–s05: every one of the 100 segments searched inside the continuous recordings of
the other four subjects (eight recordings, 0.24 h); a returned stretch is a hit when its IoU
with an interval of the query's action is at least 0.5. Measured 2026-12-22 with each
stretch's stance centred on the stretch, the hits on broad plateaus of near-equal stretches
ranked later (``plateau`` 0.12 within 20 %) and each hit's bounds the median of its near-best
neighbours (``consensus`` 0.02): precision at 5 0.586 (queries of s01–s03, where they were
chosen, 0.580; of s04–s05, the check, 0.595) against plain subsequence DTW's 0.234 in the
same run (0.558 / 0.537 / 0.590 without the plateau and the consensus, 0.522 before the
per-stretch centring). With each stretch's distance weighted up when it moves less than the
query (``stillness`` 0.3, chosen on s01–s03): 0.614 (s01–s03 0.613, s04–s05 0.615). Issue
19's target is 0.6: met; the floor asserted is the target, just under the measured figures,
with the lead over the baseline, on both parts.

Bandai-Namco: dataset-2's clips assembled into 1.08 h of long takes with blended transitions
(``mocap eval assemble-bandai``, in the test's temporary folder), every fourth clip a query
against the takes of the other session groups. Measured 2026-12-22: 0.921 against the
baseline's 0.864 (target ≥ 0.8; 0.914 without the plateau and the consensus; 0.918 with
``stillness`` 0.3).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

pytestmark = [pytest.mark.data, pytest.mark.slow]


def _mocap(*args: str | Path) -> dict[str, Any]:
    command = [sys.executable, "-m", "mocap_cli", *map(str, args)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=3600, check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    out: dict[str, Any] = json.loads(result.stdout)
    return out


def test_utkinect_segments_found_inside_the_other_subjects_recordings(
    shared_data: Path,
) -> None:
    utk = shared_data / "utkinect-action3d"
    result = _mocap(
        "eval", "subsequence", utk / "segments",
        "--queries-labels", utk / "segments" / "labels.csv",
        "--recordings", utk / "continuous",
        "--intervals", utk / "continuous" / "intervals.csv",
    )  # fmt: skip
    ours, base = result["p_at_k"], result["baselines"]["subsequence_dtw"]["p_at_k"]
    groups = result["per_group"]
    development = sum(groups[s] for s in ("s01", "s02", "s03")) / 3
    check = sum(groups[s] for s in ("s04", "s05")) / 2
    print(json.dumps({"p_at_5": ours, "subsequence_dtw": base, "per_class": result["per_class"],
                      "development": development, "check": check}))  # fmt: skip
    assert result["n_queries"] == 100 and len(result["recordings"]) == 10
    assert ours >= base + 0.2
    assert ours >= 0.6  # just under the measured 0.614 (issue 19's target)
    assert development >= 0.6 and check >= 0.6


def test_bandai_namco_clips_found_inside_assembled_long_takes(
    shared_data: Path, tmp_path: Path
) -> None:
    takes = tmp_path / "takes"
    assembled = _mocap("eval", "assemble-bandai", shared_data / "bandai-namco", "--out", takes)
    assert assembled["hours"] >= 1.0
    result = _mocap(
        "eval", "subsequence", takes,
        "--queries-labels", takes / "queries.csv",
        "--recordings", takes / "recordings",
        "--intervals", takes / "recordings" / "intervals.csv",
        "--every", "4",
    )  # fmt: skip
    ours, base = result["p_at_k"], result["baselines"]["subsequence_dtw"]["p_at_k"]
    print(json.dumps({"p_at_5": ours, "subsequence_dtw": base, "hours": result["hours"]}))
    assert result["n_queries"] == 56
    assert ours >= base
    assert ours >= 0.9
