"""The two-sample diagnosis on generated walks: its features, spectra and CLI errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from motion.clip import BvhClip
from motion.formats.bvh import write_bvh
from worker.synthesis import diagnose
from worker.synthesis.model import MotionSynthesisModel

FAST = {"max_iter": 15, "max_opt_rows": 200, "n_inducing": 20, "exact_max": 60}


def test_window_summaries_and_spectrum_find_a_known_difference() -> None:
    t = np.arange(200) / 15.0
    base = np.zeros((200, 63))
    fast = base.copy()
    base[:, 37] = np.sin(2 * np.pi * 1.0 * t)
    fast[:, 37] = np.sin(2 * np.pi * 1.0 * t) + 0.5 * np.sin(2 * np.pi * 3.0 * t)
    assert diagnose.window_summaries(base).shape[1] == 4 * 63
    top = diagnose.telling_features([base, base + 0.01], [fast, fast - 0.01], top=3)
    assert all(f["feature"].endswith(":HipLeft.y") for f in top)
    assert {f["feature"].split(":")[0] for f in top} >= {"absvel", "velstd"}
    hz = np.fft.rfftfreq(diagnose.SPECTRUM_WINDOW, 1 / 15.0)
    three = int(np.argmin(np.abs(hz - 3.0)))
    assert diagnose.spectrum([fast], 37)[three] > 50 * diagnose.spectrum([base], 37)[three]


def test_diagnose_reports_and_the_cli_prints_json(
    walk_clips: list[BvhClip], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = MotionSynthesisModel(**FAST).fit(walk_clips)
    path = model.save(tmp_path / "m.npz")
    clips = []
    for i, c in enumerate(walk_clips):
        write_bvh(c, tmp_path / f"w{i}.bvh")
        clips.append(str(tmp_path / f"w{i}.bvh"))
    assert diagnose.main([*clips, "--model", str(path), "--variants", "3"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["variants"] == 3 and len(report["telling_features"]) == 15
    assert set(report["spectra"]) == set(diagnose.SPECTRA)
    spread = report["velocity_spread_over_takes"]["KneeLeft.y"]
    assert spread["raw"] > 0 and spread["cleaned"] > 0
    assert diagnose.main([*clips, "--model", str(tmp_path / "none.npz")]) == 2
    assert "model file not found" in capsys.readouterr().err
