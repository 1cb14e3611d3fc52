"""The partial-body targets of issue 19, measured on real data (MSR Action3D, Bandai-Namco)."""

from __future__ import annotations

import csv
import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from indexer.library_build import build_index
from indexer.library_index import LibraryIndex, load_clip, read_labels
from motion import skeleton
from motion.normalise import NormalisedMotion

pytestmark = [pytest.mark.data, pytest.mark.slow]

ARM_ACTIONS = [f"a{i:02d}" for i in range(1, 13)]
RIGHT_ARM = [skeleton.INDEX[j + "Right"] for j in ("Shoulder", "Elbow", "Wrist", "Hand")]
RIGHT_ARM_WAVES = ("wave-right-hand", "wave-both-hands")
"""Clips in which the right arm waves: what ``body=right-arm`` is right to return."""


def _msr(shared_data: Path, *extra: str) -> dict[str, Any]:
    command = [
        sys.executable,
        "-m",
        "mocap_cli",
        "eval",
        "retrieval",
        str(shared_data / "msr-action3d" / "skeleton_real3d"),
        "--label-column",
        "action",
        "--cross-group",
        "subject",
        "--no-baselines",
        "--json",
        *extra,
    ]
    result = subprocess.run(command, capture_output=True, text=True, timeout=1800, check=False)
    assert result.returncode == 0, result.stderr[-2000:]
    data: dict[str, Any] = json.loads(result.stdout)
    return data


def _arm_map(report: dict[str, Any]) -> float:
    return float(np.mean([report["per_class_ap"][a] for a in ARM_ACTIONS]))


def test_msr_arms_beat_the_whole_body_on_the_arm_actions(shared_data: Path) -> None:
    """Cross-subject, the mean AP of a01–a12 queries over the whole library: the target,
    arms ≥ whole + 0.03. Issue 13's centred stance lifted the whole body (0.456 → 0.483) and
    not the arms (0.499 → 0.498); comparing the arm joints about their shoulders too
    (:attr:`indexer.body.Body.shoulder_relative`, chosen on the queries of subjects 1–5)
    measured 0.526 arms (+0.044; subjects 1–5 +0.041, 6–10 +0.047)."""
    whole = _msr(shared_data)
    arms = _msr(shared_data, "--body", "arms")
    assert whole["body"] == "whole" and arms["body"] == "arms"
    assert arms["n_clips"] == whole["n_clips"] == 566
    assert _arm_map(arms) >= _arm_map(whole) + 0.03, (_arm_map(arms), _arm_map(whole))


def _with_right_arm(arm: NormalisedMotion, rest: NormalisedMotion) -> NormalisedMotion:
    """``rest`` (a walk: its legs, torso, left arm and path) with the right arm of ``arm``."""
    n = min(arm.n_frames, rest.n_frames)
    fields = {
        f.name: getattr(rest, f.name)[:n].copy()
        for f in dataclasses.fields(rest)
        if isinstance(getattr(rest, f.name), np.ndarray)
        and getattr(rest, f.name).shape[:1] == (rest.n_frames,)
    }
    out = dataclasses.replace(rest, **fields)
    out.positions[:, RIGHT_ARM] = arm.positions[:n, RIGHT_ARM]
    return out


def test_bandai_right_arm_waves_are_found_whatever_the_legs_do(
    shared_data: Path, tmp_path: Path
) -> None:
    """Every dataset-2 ``wave-right-hand`` take, its right arm grafted onto a walk (the labels
    have no walking wave), queried against the dataset-2 index with the take itself left out.

    Measured: right-arm top-1 ``wave-right-hand`` 19/21 (the two others ``wave-both-hands``),
    10 nearest 0.81 right-arm waves; whole body 14/21 and 0.70.
    """
    root = shared_data / "bandai-namco"
    rows = list(csv.DictReader((root / "labels.csv").open()))
    take = {r["content"]: [] for r in rows}
    for r in rows:
        if r["dataset"] == "dataset-2":
            take[r["content"]].append(root / r["file"])
    labels = read_labels(root / "labels.csv", "content")
    build_index([root / "dataset-2" / "data"], tmp_path / "index", labels=labels, progress=False)
    waves, walks = take["wave-right-hand"], take["walk"]
    assert len(waves) == 21
    top1 = {"whole": 0, "right-arm": 0}
    found = {"whole": [], "right-arm": []}
    with LibraryIndex(tmp_path / "index") as library:
        by_path = {Path(r.source_path).resolve(): r.id for r in library.bundle.clips()}
        for i, wave in enumerate(waves):
            query = _with_right_arm(load_clip(wave).motion, load_clip(walks[i % len(walks)]).motion)
            for body in top1:
                hits, _ = library.search(query, k=10, body=body, exclude=[by_path[wave.resolve()]])
                top1[body] += hits[0].label == "wave-right-hand"
                found[body].append(np.mean([h.label in RIGHT_ARM_WAVES for h in hits]))
    assert top1["right-arm"] >= 18 and top1["right-arm"] > top1["whole"], top1
    assert np.mean(found["right-arm"]) >= 0.75 > np.mean(found["whole"]), found
