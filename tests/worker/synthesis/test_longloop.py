"""Long and looping variants on generated walks: pieces, pace, drift, seams, bookkeeping."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from motion.clip import BvhClip
from motion.formats.bvh import read_bvh, write_bvh
from worker.synthesis.api import sample_variants
from worker.synthesis.errors import SynthesisError
from worker.synthesis.longloop import (
    frame_steps,
    long_measures,
    pace_by_part,
    redraws_by_part,
    seam_jumps,
    seam_measures,
)
from worker.synthesis.model import MotionSynthesisModel, SampleReport, Segment
from worker.synthesis.realism import root_speed

SMALL: dict[str, Any] = {"max_iter": 15, "max_opt_rows": 200, "n_inducing": 20, "exact_max": 60}


@pytest.fixture(scope="module")
def model(walk_clips: list[BvhClip]) -> MotionSynthesisModel:
    return MotionSynthesisModel(**SMALL).fit(walk_clips)


@pytest.fixture(scope="module")
def long_reports(
    model: MotionSynthesisModel, walk_clips: list[BvhClip]
) -> tuple[int, list[SampleReport]]:
    n = round(10 * np.mean([c.n_frames for c in walk_clips]))
    return n, [model.sample_report(n, np.random.default_rng([1, i])) for i in range(2)]


def _contiguous(segments: list[Segment], n_frames: int) -> bool:
    ends = [s.end for s in segments[:-1]]
    return (
        segments[0].begin == 0
        and segments[-1].end == n_frames
        and [s.begin for s in segments[1:]] == ends
    )


def test_a_10x_variant_is_drawn_in_pieces_and_keeps_the_takes_pace(
    model: MotionSynthesisModel,
    walk_clips: list[BvhClip],
    long_reports: tuple[int, list[SampleReport]],
) -> None:
    n, reports = long_reports
    s = model.structure_
    speeds = [root_speed(c, s) for c in walk_clips]
    lo, hi = min(speeds), max(speeds)
    for report in reports:
        assert report.clip.n_frames == n
        # about a take long each: ten pieces for ten takes' lengths
        assert 8 <= len(report.segments) <= 12
        assert _contiguous(report.segments, n)
        pace = pace_by_part(report.clip, s)
        assert len(pace) == 10
        # every tenth near the takes' range (the foot clean-up moves a tenth by up to ~25 %
        # on these small models), and no decay from the first half to the second
        assert all(0.75 * lo <= p <= 1.25 * hi for p in pace), (pace, lo, hi)
        assert 0.8 <= np.mean(pace[5:]) / np.mean(pace[:5]) <= 1.25, pace
    result = long_measures(walk_clips, reports, s)
    assert result["pace_cm_s"]["share_in_range"] >= 0.9  # of the tenths, within ±5 %
    assert result["pace_cm_s"]["training"] == {"min": lo, "max": hi, "mean": np.mean(speeds)}
    assert result["redraws"]["pieces"] == sum(len(r.segments) for r in reports)
    assert sum(result["redraws"]["by_part"]) == sum(r.rejected for r in reports)


def test_a_10x_variant_does_not_drift_in_heading_or_height(
    model: MotionSynthesisModel,
    walk_clips: list[BvhClip],
    long_reports: tuple[int, list[SampleReport]],
) -> None:
    _, reports = long_reports
    result = long_measures(walk_clips, reports, model.structure_)
    head, height = result["heading_drift_deg"], result["height_drift_cm"]
    assert head["max_abs_training"] > 0 and height["max_abs_training"] > 0
    # the takes' own first-to-last-tenth change, plus 5° and 2 cm (longloop.long_targets)
    assert head["max_abs_variants"] <= head["max_abs_training"] + 5.0, head
    assert height["max_abs_variants"] <= height["max_abs_training"] + 2.0, height


def test_the_drift_measure_sees_a_turn(
    walk_clips: list[BvhClip], model: MotionSynthesisModel
) -> None:
    # the measure itself is not blind: a take with its heading turned by 30° over its length
    from worker.synthesis.longloop import heading_drift_deg

    take = walk_clips[0]
    turned = _turned(take, 30.0)
    s = model.structure_
    assert abs(heading_drift_deg(turned, s) - heading_drift_deg(take, s)) > 20.0


def _turned(clip: BvhClip, degrees: float) -> BvhClip:
    """``clip`` with its root's yaw channel ramped by ``degrees`` over its length."""
    column = clip.joints[0].channels.index("Yrotation")  # the root's channels come first
    values = clip.values.copy()
    values[:, column] += np.linspace(0.0, degrees, clip.n_frames)
    return BvhClip(joints=clip.joints, values=values, frame_time=clip.frame_time)


def test_loop_seams_are_within_the_takes_p99_step(
    model: MotionSynthesisModel, walk_clips: list[BvhClip]
) -> None:
    s = model.structure_
    n = walk_clips[0].n_frames
    loops = [model.sample_report(n, np.random.default_rng([2, i]), loop=True) for i in range(3)]
    assert all(r.loop and r.clip.n_frames == n and _contiguous(r.segments, n) for r in loops)
    seams = seam_measures(walk_clips, [r.clip for r in loops], s)
    for key in ("pose", "velocity", "root_velocity"):
        assert len(seams[key]["ratios"]) == 3
        assert seams[key]["max"] <= seams[key]["takes_p99"], (key, seams[key])
    # not vacuous: the same clip cut open (its second half first) has a seam far above it
    clip = loops[0].clip
    half = n // 2
    cut = BvhClip(
        joints=clip.joints,
        values=np.concatenate([clip.values[half:], clip.values[: half - n // 4]]),
        frame_time=clip.frame_time,
    )
    steps = frame_steps(walk_clips, s)
    jump = seam_jumps(cut, s)["pose"] / float(np.median(steps["pose"]))
    assert jump > seams["pose"]["takes_p99"]


def test_sample_report_bookkeeping(model: MotionSynthesisModel) -> None:
    n = 3 * model.segment_frames()
    report = model.sample_report(n, np.random.default_rng(7))
    assert len(report.segments) == 3 and _contiguous(report.segments, n)
    assert report.rejected == sum(s.rejected for s in report.segments)
    assert report.accepted == all(s.accepted for s in report.segments)
    assert all(s.rejected >= 0 and s.rejected <= model.accept_retries for s in report.segments)
    assert redraws_by_part(report, n) == [
        sum(s.rejected for s in report.segments if s.begin * 10 // n == part) for part in range(10)
    ]
    clip, rejected, accepted = model.sample_checked(n, np.random.default_rng(7))
    np.testing.assert_array_equal(clip.values, report.clip.values)
    assert (rejected, accepted) == (report.rejected, report.accepted)
    # a short variant is one piece; with the test off nothing is rejected
    short = model.sample_report(model.segment_frames(), np.random.default_rng(7))
    assert len(short.segments) == 1 and short.segments[0].begin == 0
    untested = clone_with(model, accept_retries=0).sample_report(n, np.random.default_rng(7))
    assert untested.rejected == 0 and untested.accepted


def test_sample_report_counts_rejections(walk_clips: list[BvhClip]) -> None:
    report = SampleReport(
        clip=walk_clips[0],
        segments=[Segment(0, 10, 2, True), Segment(10, 20, 5, False)],
    )
    assert report.rejected == 7 and not report.accepted
    assert redraws_by_part(report, 20, parts=2) == [2, 5]


def clone_with(model: MotionSynthesisModel, **params: Any) -> MotionSynthesisModel:
    """The fitted ``model`` with sampling parameters changed (a copy)."""
    import copy

    other = copy.deepcopy(model)
    other.set_params(**params)
    return other


def test_sample_variants_refuses_a_loop_too_short(
    model: MotionSynthesisModel, tmp_path: Path
) -> None:
    fps = 1.0 / model.structure_.frame_time
    seconds = 6 / fps  # 6 frames: enough for a variant, not for a loop
    written = sample_variants(
        model=model, variants=1, seconds=seconds, seed=0, out_dir=tmp_path / "plain"
    )
    assert read_bvh(written[0].path).n_frames == 6
    with pytest.raises(SynthesisError, match="looping variant needs at least 8"):
        sample_variants(
            model=model, variants=1, seconds=seconds, seed=0, out_dir=tmp_path / "l", loop=True
        )
    with pytest.raises(ValueError, match="at least 8"):
        model.sample_report(6, np.random.default_rng(0), loop=True)


def test_synthesis_job_passes_loop(
    model: MotionSynthesisModel,
    walk_clips: list[BvhClip],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import worker.synthesis.api as api
    from worker.jobs.registry import REGISTRY
    from worker.jobs.tasks.synthesis import SynthesisParameters

    spec = REGISTRY.get("synthesis")
    synthesis = spec.func
    assert spec.validate({"uploads": ["a.bvh", "b.bvh"], "loop": True})["loop"] is True
    assert not SynthesisParameters(uploads=["a.bvh", "b.bvh"]).loop
    uploads = tmp_path / "data" / "uploads"
    uploads.mkdir(parents=True)
    for i, clip in enumerate(walk_clips[:2]):
        write_bvh(clip, uploads / f"walk_{i}.bvh")
    monkeypatch.setattr(api, "train", lambda **kwargs: model)  # the fitted small model
    out = tmp_path / "out"
    out.mkdir()
    ctx: Any = SimpleNamespace(
        output_dir=out,
        uploads_dir=uploads,
        index_dir=tmp_path,
        progress=lambda fraction, message=None: None,
    )
    seconds = 2.0
    params = SynthesisParameters(
        uploads=["walk_0.bvh", "walk_1.bvh"], variants=2, seconds=seconds, seed=3, loop=True
    )
    assert synthesis(ctx, params) == {"variants": 2}
    report = json.loads((out / "report.json").read_text())
    assert report["loop"] is True
    n = round(seconds / model.structure_.frame_time)
    looped = model.sample_report(n, np.random.default_rng([3, 0]), loop=True).clip
    np.testing.assert_allclose(read_bvh(out / "variant_000.bvh").values, looped.values, atol=1e-4)
    from worker.jobs.errors import PermanentTaskError

    short = SynthesisParameters(uploads=["walk_0.bvh", "walk_1.bvh"], seconds=0.1, loop=True)
    with pytest.raises(PermanentTaskError, match="looping variant"):
        synthesis(ctx, short)


def test_loop_lengths_and_tempo_keep_whole_cycles(model: MotionSynthesisModel) -> None:
    speeds = np.abs(model.phase_tempo_)
    rate = float(np.mean(speeds))
    period = 2.0 * np.pi / rate
    for n in (round(f * period) for f in (0.8, 2.3, 3.6)):
        frames = model.loop_frames(n)
        cycles = frames * rate / (2.0 * np.pi)
        assert abs(cycles - round(cycles)) <= 0.5 * rate / (2.0 * np.pi) + 1e-9  # half a frame
        assert round(cycles) >= 1 and abs(frames - n) <= np.pi / rate + 1
        # at that length the loop's tempo is the takes' mean tempo, up to the rounding
        assert abs(model._loop_rate(rate, frames) - rate) <= rate / frames + 1e-9
    # a length between whole cycles: of the two tempos, the one nearer the takes' range
    n = round(2.5 * period)
    got = model._loop_rate(rate, n)
    assert got * n / (2.0 * np.pi) == pytest.approx(round(got * n / (2.0 * np.pi)))
    lo, hi = speeds.min(), speeds.max()
    both = [2.0 * np.pi * k / n for k in (2, 3)]
    outside = [max(0.0, lo - r, r - hi) for r in both]
    assert max(0.0, lo - got, got - hi) == min(outside)


def test_the_heading_band_is_the_takes_slow_heading_from_their_start(
    model: MotionSynthesisModel, walk_clips: list[BvhClip], tmp_path: Path
) -> None:
    from scipy.ndimage import gaussian_filter1d

    from worker.synthesis.model import HEADING_SLOW_S

    s, _, _, starts, frames = MotionSynthesisModel(**SMALL).training_frames(walk_clips)
    col = 6 * s.n_modelled + 7  # the heading relative to the aligned start
    sigma = round(HEADING_SLOW_S / s.frame_time)
    slow = [
        gaussian_filter1d(f[:, col], sigma, mode="nearest")[st:]
        for f, st in zip(frames, starts, strict=True)
    ]
    lo, hi = model.heading_band_
    assert lo == pytest.approx(min(0.0, *[float((h - h[0]).min()) for h in slow]))
    assert hi == pytest.approx(max(0.0, *[float((h - h[0]).max()) for h in slow]))
    # the largest heading of any frame from the start (not the tempo of the clock, the last column)
    largest = max(float(np.abs(f[st:, col]).max()) for f, st in zip(frames, starts, strict=True))
    assert model.heading_range_ == pytest.approx(largest)
    assert hi - lo < 2 * model.heading_range_  # the stride's sway is not in the band
    assert model.heading_limits() == (lo, hi)
    assert clone_with(model, heading_band="abs").heading_limits() == (
        -model.heading_range_,
        model.heading_range_,
    )
    with pytest.raises(ValueError, match="heading_band"):
        clone_with(model, heading_band="wide").heading_limits()
    loaded = MotionSynthesisModel.load(model.save(tmp_path / "m.npz"))
    assert loaded.heading_band_ == pytest.approx(model.heading_band_)


def test_the_envelope_keeps_a_drifting_heading_in_the_band(model: MotionSynthesisModel) -> None:
    from scipy.ndimage import gaussian_filter1d

    from worker.synthesis.model import HEADING_SLOW_S

    n = 900  # 30 s: a heading drifting by 60° with a stride's sway on top
    t = np.arange(n)
    yaw = np.radians(60.0) * t / n + np.radians(8.0) * np.sin(2 * np.pi * t / 33)
    out = model._enveloped_heading(np.diff(yaw))
    assert out.shape == yaw.shape and out[0] == 0.0
    sigma = HEADING_SLOW_S / model.structure_.frame_time
    lo, hi = model.heading_limits()
    # the heading averaged over each sway period, from the slow heading at the start (as the
    # takes' band is): within the band (it drifted to 60°)
    start = gaussian_filter1d(yaw, sigma, mode="nearest")[0]
    means = out[: n // 33 * 33].reshape(-1, 33).mean(axis=1) - start
    assert means.min() >= lo - np.radians(1.0) and means.max() <= hi + np.radians(1.0), means
    # the sway is kept: away from the ends, the fast part of the heading is the input's
    fast_in = yaw - gaussian_filter1d(yaw, sigma, mode="nearest")
    fast_out = out - gaussian_filter1d(out, sigma, mode="nearest")
    np.testing.assert_allclose(fast_out[100:-100], fast_in[100:-100], atol=np.radians(1.0))


def test_backtracking_redraws_the_piece_before_a_piece_that_fails(
    model: MotionSynthesisModel,
) -> None:
    n = 3 * model.segment_frames()
    draws = model.accept_retries + 1
    for backtrack in (0, 2):
        hopeless = clone_with(model, accept_backtrack=backtrack)
        hopeless.speed_range_ = (1e6, 2e6)  # every draw fails the test
        report = hopeless.sample_report(n, np.random.default_rng(3))
        assert len(report.segments) == 3 and _contiguous(report.segments, n)
        assert not any(s.accepted for s in report.segments)
        # each backtrack draws the failed piece and the one before it again: (3 + 2 B) pieces'
        # draws in all, of which the three kept ones are not counted as rejected
        assert report.rejected == (3 + 2 * backtrack) * draws - 3, report.segments
    # with pieces that pass, backtracking changes nothing
    rng = np.random.default_rng(7)
    plain = model.sample_report(n, rng)
    if plain.accepted:
        again = clone_with(model, accept_backtrack=2).sample_report(n, np.random.default_rng(7))
        np.testing.assert_array_equal(again.clip.values, plain.clip.values)
