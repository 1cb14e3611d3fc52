"""The synthesis speed targets are judged by the bench, from its medians."""

from __future__ import annotations

from worker.synthesis.bench import timing_targets


def test_timing_targets_are_met_at_or_under_the_bounds_only() -> None:
    assert timing_targets(60.0, 0.02) == {"train_le_60s": True, "sampling_le_0.02": True}
    assert timing_targets(60.5, 0.0201) == {"train_le_60s": False, "sampling_le_0.02": False}
