"""The two-sample diagnosis on generated walks: its features, spectra and CLI errors."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from motion.clip import BvhClip
from motion.formats.bvh import write_bvh
from worker.synthesis import diagnose
from worker.synthesis.model import MotionSynthesisModel

FAST: dict[str, Any] = {"max_iter": 15, "max_opt_rows": 200, "n_inducing": 20, "exact_max": 60}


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


def test_amplitude_by_part_follows_a_decaying_swing() -> None:
    t = np.arange(315) / 15.0
    take = np.zeros((315, 63))
    take[:, :60] = np.sin(2 * np.pi * t)[:, None] * np.linspace(1.0, 2.0, 60)
    decaying = take.copy()
    decaying[:, :60] *= np.linspace(1.0, 0.5, 315)[:, None]
    same, damped = diagnose.amplitude_by_part([take], [take, decaying], parts=10)
    np.testing.assert_allclose(same, 1.0, atol=0.02)
    assert damped[0] > 0.9 and damped[-1] < 0.6
    assert all(a > b for a, b in itertools.pairwise(damped))
    with pytest.raises(ValueError, match="too short"):
        diagnose.amplitude_by_part([take], [take[:30]], parts=10)


def test_diagnose_reports_and_the_cli_prints_json(
    walk_clips: list[BvhClip], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = MotionSynthesisModel(**FAST).fit(walk_clips)
    path = model.save(tmp_path / "m.npz")
    clips = []
    for i, c in enumerate(walk_clips):
        write_bvh(c, tmp_path / f"w{i}.bvh")
        clips.append(str(tmp_path / f"w{i}.bvh"))
    argv = [*clips, "--model", str(path), "--variants", "3", "--long-factor", "3"]
    assert diagnose.main([*argv, "--long-variants", "2"]) == 0
    report = json.loads(capsys.readouterr().out)
    amplitude = report["amplitude"]
    assert amplitude["raw"] > 0 and amplitude["cleaned"] > 0
    assert len(amplitude["long"]["by_tenth"]) == 10 and len(amplitude["long"]["per_variant"]) == 2
    assert report["variants"] == 3 and len(report["telling_features"]) == 15
    assert set(report["spectra"]) == set(diagnose.SPECTRA)
    spread = report["velocity_spread_over_takes"]["KneeLeft.y"]
    assert spread["raw"] > 0 and spread["cleaned"] > 0
    assert diagnose.main([*clips, "--model", str(tmp_path / "none.npz")]) == 2
    assert "model file not found" in capsys.readouterr().err
