"""Subsequence search (issue 19): stretches of long generated takes, merging, the sidecar."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from indexer.band_dtw import SequenceStore, band_dtw, open_end_dtw, stretch_distances
from indexer.errors import BundleError
from indexer.library_build import add_to_index
from indexer.library_index import LibraryIndex, load_clip
from indexer.sequences import SequenceEncoder
from indexer.subsequence import (
    SIDECAR_JSON,
    StretchHit,
    StretchSearch,
    SubsequenceParams,
    consensus_bounds,
    merge_hits,
    plateau_share,
    read_sidecar,
    rotate_motion,
    stance_centre,
)
from indexer.subsequence_eval import iou
from indexer.subsequence_search import SubsequenceMethodError, query_stretches, record_windows
from motion.formats.bvh import write_bvh
from motion.normalise import NormalisedMotion
from motion.sample_data import generate_clip


def _motion(folder: Path, label: str, seed: int) -> NormalisedMotion:
    path = write_bvh(generate_clip(label, np.random.default_rng(seed)), folder / f"{label}.bvh")
    return load_clip(path).motion


def _concat(motions: list[NormalisedMotion]) -> NormalisedMotion:
    """One long take: the clips one after the other, each path continuing the previous."""
    roots, last = [], np.zeros(3)
    for m in motions:
        r = m.root_trajectory - m.root_trajectory[0] + last
        roots.append(r)
        last = r[-1]
    return dataclasses.replace(
        motions[0],
        positions=np.concatenate([m.positions for m in motions]),
        root_trajectory=np.concatenate(roots),
        tracking=np.concatenate([m.tracking for m in motions]),
        filled=np.concatenate([m.filled for m in motions]),
        valid=np.concatenate([m.valid for m in motions]),
    )


@dataclasses.dataclass(frozen=True)
class Take:
    encoder: SequenceEncoder
    store: SequenceStore
    frames: int
    duration: float
    wave: tuple[float, float]
    inserted: NormalisedMotion
    other_wave: NormalisedMotion


@pytest.fixture(scope="module")
def take(tmp_path_factory: pytest.TempPathFactory) -> Take:
    folder = Path(tmp_path_factory.mktemp("take"))
    parts = [_motion(folder, lab, seed) for lab, seed in (("walk", 1), ("jump", 2), ("wave", 3))]
    parts += [_motion(folder, lab, seed) for lab, seed in (("squat", 4), ("kick", 5))]
    long = _concat(parts)
    encoder = SequenceEncoder().fit(parts)
    sequence = encoder.sequence(long)
    fps = parts[0].fps
    start = sum(p.n_frames for p in parts[:2]) / fps
    return Take(
        encoder=encoder,
        store=SequenceStore([sequence]),
        frames=int(sequence.shape[0]),
        duration=(long.n_frames - 1) / fps,
        wave=(start, start + (parts[2].n_frames - 1) / fps),
        inserted=parts[2],
        other_wave=_motion(folder, "wave", 11),
    )


def _seconds(take: Take, start: int, length: int) -> tuple[float, float]:
    step = take.duration / (take.frames - 1)
    return start * step, (start + length - 1) * step


def _searcher(take: Take, params: SubsequenceParams | None = None) -> StretchSearch:
    encoder = take.encoder
    return StretchSearch(
        take.store,
        encoder.target_fps,
        params or SubsequenceParams(),
        decode=(encoder.mean_, encoder.components_),
        centre=stance_centre(encoder),
    )


@pytest.mark.parametrize("which", ["inserted", "other_wave"])
def test_a_wave_inside_a_long_take_is_found_where_it_was_put(take: Take, which: str) -> None:
    query = take.inserted if which == "inserted" else take.other_wave
    hits = query_stretches(_searcher(take), take.encoder, query, 3)
    assert len(hits) == 3
    best = hits[0]
    found = _seconds(take, best.start, best.length)
    assert iou(found, take.wave) >= 0.6, (found, take.wave)
    assert not best.whole
    # the next hits are other moments of the take, worse and apart from the first
    assert best.score < 0.5 * hits[1].score
    for h in hits[1:]:
        assert h.start + h.length <= best.start or h.start >= best.start + best.length


def test_a_turned_query_is_found_by_turning_it_back(take: Take) -> None:
    """The same wave facing 60° away: found, and the facing alignment is what finds it well."""
    query = rotate_motion(take.other_wave, float(np.radians(60.0)))
    aligned = query_stretches(_searcher(take), take.encoder, query, 1)[0]
    unturned = SubsequenceParams(facing_bin_deg=None)
    plain = query_stretches(_searcher(take, unturned), take.encoder, query, 1)[0]
    assert iou(_seconds(take, aligned.start, aligned.length), take.wave) >= 0.5
    assert aligned.score < 0.7 * plain.score


def test_a_clip_not_much_longer_than_the_query_is_matched_whole(take: Take) -> None:
    encoder = take.encoder
    seq = encoder.sequence(take.inserted)
    searcher = StretchSearch(SequenceStore([seq]), encoder.target_fps)
    (hit,) = searcher.search(seq, 5)
    assert hit.whole and hit.start == 0 and hit.length == seq.shape[0]
    assert hit.score == pytest.approx(0.0, abs=1e-6)


def test_stretch_distances_are_banded_dtw_of_the_slices() -> None:
    rng = np.random.default_rng(0)
    seqs = [rng.normal(size=(40, 3)), rng.normal(size=(25, 3))]
    store = SequenceStore(seqs)
    query = rng.normal(size=(10, 3))
    tasks = np.array([[0, 12, 0, 28, 4], [1, 9, 3, 16, 1]])
    dist, offsets = stretch_distances(store, query, tasks, 2, squared=True)
    expected = [
        band_dtw(query, seqs[r][s : s + length], 2, squared=True)
        for r, length, first, last, hop in tasks.tolist()
        for s in range(first, last + 1, hop)
    ]
    assert offsets.tolist() == [0, 8, 22]
    np.testing.assert_allclose(dist, expected, rtol=1e-9)
    with pytest.raises(ValueError, match="outside"):
        stretch_distances(store, query, np.array([[1, 9, 0, 17, 1]]), 2)


def test_open_end_dtw_finds_an_exact_copy() -> None:
    rng = np.random.default_rng(1)
    long = rng.normal(size=(80, 4))
    query = long[30:45].copy()
    cost, start = open_end_dtw(query, long)
    end = int(np.argmin(cost))
    assert (int(start[end]), end) == (30, 44)
    assert cost[end] == pytest.approx(0.0, abs=1e-12)


def test_overlapping_stretches_merge_into_the_best() -> None:
    rows = np.array([0, 0, 0, 1, 0])
    starts = np.array([10, 14, 40, 12, 30])
    lengths = np.array([10, 10, 10, 10, 10])
    scores = np.array([1.0, 0.5, 2.0, 0.7, 3.0])
    hits = merge_hits(rows, starts, lengths, scores, np.zeros(5, dtype=bool), 3)
    assert [(h.row, h.start, h.score) for h in hits] == [(0, 14, 0.5), (1, 12, 0.7), (0, 40, 2.0)]
    assert hits[0].merged == 1  # the stretch at 10 overlaps the one at 14
    # 30–40 touches nothing kept before it but is beyond k
    assert len(merge_hits(rows, starts, lengths, scores, np.zeros(5, dtype=bool), 10)) == 4


def test_library_search_inside_clips(built: tuple[Path, Path], tmp_path: Path) -> None:
    """Short clips keep whole-clip matching (start 0, end = duration); the sidecar records
    the windows, is refused when damaged and ignored once the bundle changes."""
    lib, index = built
    query = load_clip(sorted(lib.glob("wave_*.bvh"))[0]).motion
    with LibraryIndex(index) as library:
        whole, _ = library.search(query, k=3)
        hits, timings = library.search(query, k=3, subsequence=True)
        with pytest.raises(SubsequenceMethodError):
            library.search(query, k=3, subsequence=True, method="stpm")
    assert "start_s" not in whole[0].as_dict()
    assert hits[0].id == whole[0].id and hits[0].score == pytest.approx(0.0, abs=1e-6)
    for h in hits:
        d = h.as_dict()
        assert d["start_s"] == 0.0 and d["end_s"] == pytest.approx(h.duration_s, abs=0.01)
    assert timings["total_ms"] > 0
    report = record_windows(index)
    meta = json.loads((index / SIDECAR_JSON).read_text())
    assert meta["windows"] == report["windows"] > 0
    assert meta["windowing"]["lengths_s"][0] == 1.0
    with LibraryIndex(index) as library:
        windows = read_sidecar(index, library.bundle.manifest)
        assert windows is not None and len(windows) == meta["windows"]
        (index / "subsequence.npz").write_bytes(b"damaged")
        with pytest.raises(BundleError, match="subsequence"):
            read_sidecar(index, library.bundle.manifest)
    record_windows(index)
    extra = write_bvh(generate_clip("walk", np.random.default_rng(99)), tmp_path / "w.bvh")
    add_to_index([extra], index, progress=False)
    with LibraryIndex(index) as library:
        assert not (index / SIDECAR_JSON).exists() or (
            read_sidecar(index, library.bundle.manifest) is None
        )


def test_the_kernel_is_banded_dtw_of_each_stretch_to_its_query() -> None:
    """One call, two queries: each stretch against the query it names, offsets included."""
    from indexer.subsequence_kernels import running_sums, stretch_dtw

    rng = np.random.default_rng(2)
    seqs = [rng.normal(size=(40, 3)), rng.normal(size=(25, 3)).astype(np.float32)]
    store = SequenceStore(seqs)
    queries = rng.normal(size=(2, 10, 3))
    rows = np.array([0, 0, 1, 1])
    starts = np.array([0, 17, 3, 10])
    lengths = np.array([12, 20, 9, 15])
    which = np.array([0, 1, 1, 0])
    dist = stretch_dtw(queries, which, store.flat, store.offsets, 3, rows, starts, lengths, 2)
    expected = [
        band_dtw(queries[w], np.asarray(seqs[r][s : s + n], float), 2, squared=True)
        for r, s, n, w in zip(rows, starts, lengths, which, strict=True)
    ]
    np.testing.assert_allclose(dist, expected, rtol=1e-9)
    # centring: the stretch minus (its mean − its row's mean) @ centre
    centre = rng.normal(size=(3, 3))
    sums = running_sums(store.flat, store.offsets, 3)
    got = stretch_dtw(
        queries, which, store.flat, store.offsets, 3, rows, starts, lengths, 2,
        centring=(*sums, centre),
    )  # fmt: skip
    shifted = []
    for r, s, n, w in zip(rows, starts, lengths, which, strict=True):
        part = np.asarray(seqs[r][s : s + n], float)
        delta = (part.mean(axis=0) - np.asarray(seqs[r], float).mean(axis=0)) @ centre
        shifted.append(band_dtw(queries[w], part - delta, 2, squared=True))
    np.testing.assert_allclose(got, shifted, rtol=1e-6)
    with pytest.raises(ValueError, match="outside"):
        stretch_dtw(queries, which, store.flat, store.offsets, 3, rows, starts + 20, lengths, 2)


def test_a_turnable_query_is_the_turned_motion_encoded(take: Take) -> None:
    from indexer.subsequence import TurnableQuery

    turnable = TurnableQuery(take.encoder, take.other_wave)
    for degrees in (0.0, 45.0, -120.0):
        angle = float(np.radians(degrees))
        np.testing.assert_allclose(
            turnable.sequence(angle),
            take.encoder.sequence(rotate_motion(take.other_wave, angle)),
            atol=1e-3,
        )


def test_the_first_stages_find_a_turned_wave(take: Take) -> None:
    """Forced on (no frame limit) with small pools: the segment costs (of the whole body, and
    of a body part's transform) compare the query turned to each stretch's facing and centred
    on its stance, so the turned wave is still found, with the score of the exhaustive scan,
    after DTW of a few stretches only."""
    from indexer.subsequence import FacingQuery, TurnableQuery, mean_facing

    query = rotate_motion(take.other_wave, float(np.radians(60.0)))
    staged = SubsequenceParams(exact_up_to_frames=0, coarse_pool=60, pool=20)
    searcher = _searcher(take, staged)
    exhaustive = query_stretches(searcher, take.encoder, query, 1, exhaustive=True)[0]
    timings: dict[str, float] = {}
    hit = query_stretches(searcher, take.encoder, query, 1, timings=timings)[0]
    assert iou(_seconds(take, hit.start, hit.length), take.wave) >= 0.5
    assert hit.score == pytest.approx(exhaustive.score, rel=1e-6)
    assert timings["stretches_compared"] == 20
    # a body part's first stage: the segment costs of the codes @ root
    facing = FacingQuery(mean_facing(query), TurnableQuery(take.encoder, query).sequence)
    sequence = take.encoder.sequence(query)
    root = np.eye(sequence.shape[1])
    pooled: dict[str, float] = {}
    (part,) = searcher.search(sequence, 1, root=root, facing=facing, timings=pooled)
    assert iou(_seconds(take, part.start, part.length), take.wave) >= 0.5
    # a body part's distances are not weighted by stillness
    still = _searcher(take, dataclasses.replace(staged, stillness=0.0))
    plain = query_stretches(still, take.encoder, query, 1, exhaustive=True)[0]
    assert part.score == pytest.approx(plain.score, rel=1e-6)
    assert pooled["stretches_compared"] == 20


def test_segment_costs_are_those_of_the_stretches_segment_means() -> None:
    """The coarse (every stretch of tasks) and fine (listed stretches) costs: Σ over
    segments of ‖segment mean − δ − the query's, turned to the stretch's facing bin‖²."""
    from indexer.subsequence_kernels import (
        COARSE_DIMS,
        COARSE_SEGMENTS,
        SegmentStage,
        running_sums,
        segment_means,
    )

    rng = np.random.default_rng(3)
    dims, n, bin_rad, yaw = 10, 12, np.radians(15.0), 0.4
    seqs = [rng.normal(size=(60, dims)), rng.normal(size=(45, dims))]
    store = SequenceStore(seqs)
    sums, sum_offsets, means = running_sums(store.flat, store.offsets, dims)
    centre = rng.normal(size=(dims, dims)) * 0.3
    facings = [rng.uniform(-np.pi, np.pi, size=s.shape[0]) for s in seqs]
    cos_sums, sin_sums = np.zeros(sums.shape[0]), np.zeros(sums.shape[0])
    for r, f in enumerate(facings):
        at = sum_offsets[r]
        cos_sums[at + 1 : at + 1 + f.size] = np.cumsum(np.cos(f))
        sin_sums[at + 1 : at + 1 + f.size] = np.cumsum(np.sin(f))
    fine = SegmentStage(sums, sum_offsets, sums @ centre, means @ centre, cos_sums, sin_sums)
    half = 12
    queries = rng.normal(size=(2 * half + 1, n, dims))

    def expected(r: int, s: int, m: int, segments: int, d: int) -> float:
        part = seqs[r][s : s + m]
        delta = (part.mean(axis=0) - seqs[r].mean(axis=0)) @ centre
        f = facings[r][s : s + m]
        turn = np.angle(np.exp(1j * (np.angle(np.exp(1j * f).sum()) - yaw)))
        b = int(np.clip(np.round(turn / bin_rad), -half, half)) + half
        got = segment_means(part - delta, segments)[:, :d]
        want = segment_means(queries[b], segments)[:, :d]
        return float(((got - want) ** 2).sum() * max(n, m) / (n + m))

    rows, starts, lengths = np.array([0, 0, 1]), np.array([0, 17, 5]), np.array([12, 30, 40])
    q_fine = np.stack([segment_means(q, 6) for q in queries])
    got = fine.scores(q_fine, yaw, bin_rad, n, dims, stretches=(rows, starts, lengths))
    want = [expected(r, s, m, 6, dims) for r, s, m in zip(rows, starts, lengths, strict=True)]
    np.testing.assert_allclose(got, want, rtol=1e-4)
    coarse = fine.leading(COARSE_DIMS)
    tasks = np.array([[0, 14, 0, 46, 3], [1, 20, 2, 25, 1]])
    counts = (tasks[:, 3] - tasks[:, 2]) // tasks[:, 4] + 1
    offsets = np.concatenate([[0], np.cumsum(counts)])
    q_coarse = np.stack([segment_means(q, COARSE_SEGMENTS)[:, :COARSE_DIMS] for q in queries])
    got = coarse.scores(q_coarse, yaw, bin_rad, n, COARSE_DIMS, tasks=tasks, task_offsets=offsets)
    want = [
        expected(r, s, m, COARSE_SEGMENTS, COARSE_DIMS)
        for r, m, first, last, hop in tasks.tolist()
        for s in range(first, last + 1, hop)
    ]
    assert got.shape == (int(offsets[-1]),)
    np.testing.assert_allclose(got, want, rtol=1e-3)


def test_a_hit_widens_over_the_stretches_that_match_nearly_as_well() -> None:
    rows = np.zeros(5, dtype=np.int64)
    starts = np.array([10, 14, 30, 5, 36])
    lengths = np.full(5, 10)
    scores = np.array([1.0, 1.04, 2.0, 1.5, 2.1])
    whole = np.zeros(5, dtype=bool)
    plain = merge_hits(rows, starts, lengths, scores, whole, 2)
    assert [(h.start, h.length) for h in plain] == [(10, 10), (30, 10)]
    wide = merge_hits(rows, starts, lengths, scores, whole, 2, extend=0.1)
    # 14–24 scores within 10 % of 10–20: the hit spans 10–24; 5–15 (1.5) is merged, not
    # covered; 36–46 (2.1, within 10 % of 2.0) widens the second hit after k were found
    assert [(h.start, h.length) for h in wide] == [(10, 14), (30, 16)]
    assert [h.merged for h in wide] == [2, 1]


def test_the_plateau_share_and_the_boundary_consensus() -> None:
    hit = StretchHit(0, 10, 10, 1.0)
    starts = np.array([10, 7, 13, 16, 4, 10])
    lengths = np.array([10, 10, 10, 10, 10, 14])
    scores = np.array([1.0, 1.01, 1.15, 1.5, 1.0, 1.02])
    # the hit's own stretch left out: 7, 13 (1.15 ≤ 1.2), 4 and 10+14 within 20 %, 16 not
    assert plateau_share(hit, starts, lengths, scores, 0.2) == pytest.approx(80.0)
    assert plateau_share(hit, starts, lengths, scores, 0.1) == pytest.approx(60.0)
    assert plateau_share(hit, starts[:1], lengths[:1], scores[:1], 0.2) == 0.0
    # within 2 % and IoU ≥ 0.3: 10–20, 7–17, 10–24 (4–14 has IoU 0.25): median 10 and 20
    moved = consensus_bounds(hit, starts, lengths, scores, 0.02, 0.3)
    assert (moved.start, moved.length, moved.score) == (10, 10, 1.0)
    # within 20 %: 13–23 joins: starts 7, 10, 10, 13 → 10; ends 17, 20, 23, 24 → 21.5 → 22
    moved = consensus_bounds(hit, starts, lengths, scores, 0.2, 0.3)
    assert (moved.start, moved.length) == (10, 12)
    # nothing qualifies but the hit: unchanged
    assert consensus_bounds(hit, starts[3:4], lengths[3:4], scores[3:4], 0.02, 0.3) == hit


def _grid(searcher: StretchSearch, n: int) -> tuple[np.ndarray, ...]:
    tasks, _ = searcher.tasks(n, np.arange(len(searcher.store), dtype=np.int64))
    rows, starts, lengths = [], [], []
    for r, m, first, last, hop in tasks.tolist():
        for s in range(first, last + 1, hop):
            rows.append(r)
            starts.append(s)
            lengths.append(m)
    return np.array(rows), np.array(starts), np.array(lengths)


def test_a_hit_on_a_broad_plateau_ranks_after_a_sharp_one() -> None:
    """Row 0's best stretch (1.0) has its neighbours all within 20 %, row 1's (1.1) none: with
    the plateau weight row 1 ranks first (1.0 · (1 + 0.12 ln 101) ≈ 1.55 > 1.1), without it
    row 0; the scores are those given (every grid stretch known: no DTW)."""
    store = SequenceStore([np.zeros((120, 3), np.float32), np.zeros((120, 3), np.float32)])
    query = np.zeros((20, 3))
    searcher = StretchSearch(store, 15.0, SubsequenceParams(consensus=0.0))
    rows, starts, lengths = _grid(searcher, 20)
    plateau = (rows == 0) & (starts < 50) & (starts + lengths > 30)
    scores = np.where(plateau, 1.05, 3.0)
    best0 = np.flatnonzero((rows == 0) & (starts == 30) & (lengths == 20))[0]
    best1 = np.flatnonzero((rows == 1) & (starts == 60) & (lengths == 20))[0]
    scores[best0], scores[best1] = 1.0, 1.1
    whole = np.zeros(rows.shape[0], dtype=bool)
    hits = merge_hits(rows, starts, lengths, scores, whole, 12)
    assert [h.row for h in hits[:2]] == [0, 1]
    known = (rows, starts, lengths, scores)
    out = searcher.settle(query, hits, 2, known, None, None)
    assert [(h.row, h.start, h.length, h.score) for h in out] == [
        (1, 60, 20, 1.1),
        (0, 30, 20, 1.0),
    ]
    off = StretchSearch(store, 15.0, SubsequenceParams(plateau=0.0, consensus=0.0))
    assert [h.row for h in off.settle(query, hits, 2, known, None, None)] == [0, 1]


def test_a_stretch_that_moves_less_than_the_query_ranks_later() -> None:
    """Row 0 is still (its squared DTW cost to the wave, |q|² = 3 a frame, is the lower),
    row 1 the wave off by 1.4 in every code (5.9 a frame): stillness weights row 0's distance by
    (σ_q / σ_s)^0.3, so row 1 ranks first; without it row 0. σ² is the stretch's total
    variance about its own mean."""
    t = np.arange(120)
    wave = np.stack([np.sin(t / 3.0 + p) for p in (0.0, 1.0, 2.0)], axis=1) * np.sqrt(2.0)
    seqs = [np.zeros((120, 3), np.float32), (wave + 1.4).astype(np.float32)]
    store = SequenceStore(seqs)
    query = wave[:20]
    flat = SubsequenceParams(plateau=0.0, consensus=0.0, stillness=0.0)
    assert StretchSearch(store, 15.0, flat).search(query, 1)[0].row == 0
    still = StretchSearch(store, 15.0, dataclasses.replace(flat, stillness=0.3))
    (hit,) = still.search(query, 1)
    assert hit.row == 1
    rows = np.array([0, 1, 1], dtype=np.int64)
    starts = np.array([5, 7, 40], dtype=np.int64)
    lengths = np.array([20, 24, 30], dtype=np.int64)
    expected = [np.var(np.asarray(seqs[r], float)[a : a + n], axis=0).sum()
                for r, a, n in zip(rows, starts, lengths, strict=True)]  # fmt: skip
    np.testing.assert_allclose(still.spread(rows, starts, lengths), expected, atol=1e-9)
    weights = still.stillness_weights(query, rows, starts, lengths)
    assert weights[0] > 10.0 and weights[1] == pytest.approx(1.0, abs=0.05)
    off = StretchSearch(store, 15.0, flat).stillness_weights(query, rows, starts, lengths)
    assert off.tolist() == [1.0, 1.0, 1.0]
    with pytest.raises(ValueError, match="stillness"):
        SubsequenceParams(stillness=-1.0).validate()


def test_a_neighbourhood_is_the_same_from_a_scan_or_from_a_pool(take: Take) -> None:
    """The stretches around a hit and their scores do not depend on which ones the first
    stage kept: missing ones are compared by DTW, with the scan's scores; and the staged
    search (small pools) returns the exhaustive scan's best hit, plateau and consensus on."""
    from indexer.subsequence import FacingQuery, TurnableQuery, mean_facing

    searcher = _searcher(take)
    query = take.other_wave
    q = np.ascontiguousarray(take.encoder.sequence(query), dtype=np.float64)
    facing = FacingQuery(mean_facing(query), TurnableQuery(take.encoder, query).sequence)
    rows, starts, lengths = _grid(searcher, q.shape[0])
    bins = searcher.facing_bins(rows, starts, lengths, facing)
    scores = searcher.distances(q, rows, starts, lengths, bins, None, facing)
    i = int(np.argmin(scores))
    hit = StretchHit(int(rows[i]), int(starts[i]), int(lengths[i]), float(scores[i]))
    (full,) = searcher.neighbourhoods(q, [hit], (rows, starts, lengths, scores), None, facing)
    empty = np.zeros(0, dtype=np.int64)
    nothing = (empty, empty, empty, np.zeros(0))
    (none, again) = searcher.neighbourhoods(q, [hit, hit], nothing, None, facing)
    assert full[0].size > 10
    for a, b, c in zip(full[:2], none[:2], again[:2], strict=True):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)
    # scores within the plateau's and the consensus's reach are the scan's; DTW may stop early
    # above it, and what comes back is still above it
    p = searcher.params
    reach = (1.0 + max(p.plateau_within, p.consensus)) * hit.score
    near = full[2] <= reach
    assert near.sum() > 1 and (~near).sum() > 0
    for other in (none[2], again[2]):
        np.testing.assert_allclose(other[near], full[2][near], rtol=1e-6)
        assert (other[~near] > reach).all()
        assert (other[~near] <= full[2][~near] * (1 + 1e-9)).all()
    ends = full[0] + full[1]
    assert ((full[0] < hit.start + hit.length) & (ends > hit.start)).all()
    assert ((full[0] == hit.start) & (full[1] == hit.length)).sum() == 1
    staged = SubsequenceParams(exact_up_to_frames=0, coarse_pool=60, pool=20)
    exhaustive = query_stretches(searcher, take.encoder, query, 1, exhaustive=True)[0]
    pooled = query_stretches(_searcher(take, staged), take.encoder, query, 1)[0]
    # (the merge counts differ: the pool merged fewer stretches)
    assert dataclasses.replace(pooled, merged=0) == dataclasses.replace(exhaustive, merged=0)
    assert iou(_seconds(take, pooled.start, pooled.length), take.wave) >= 0.6


@pytest.fixture(scope="module")
def swapped_arms(tmp_path_factory: pytest.TempPathFactory) -> tuple[SequenceEncoder, SequenceStore]:
    """Four takes where a wave's arms move over other legs (walking, running, …) and other
    arms over a wave's legs: the arms and the whole body rank the takes' moments apart."""
    from motion import skeleton

    folder = Path(tmp_path_factory.mktemp("swapped"))
    arms = [skeleton.INDEX[j + s] for s in ("Left", "Right") for j in ("Elbow", "Wrist", "Hand")]
    seeds = iter(range(101, 200))

    def clip(label: str) -> NormalisedMotion:
        return _motion(folder, label, next(seeds))

    def swap(body: NormalisedMotion, limbs: NormalisedMotion) -> NormalisedMotion:
        n = min(body.n_frames, limbs.n_frames)
        positions = body.positions[:n].copy()
        positions[:, arms] = limbs.positions[:n, arms]
        return dataclasses.replace(
            body, positions=positions, root_trajectory=body.root_trajectory[:n],
            tracking=body.tracking[:n], filled=body.filled[:n], valid=body.valid[:n],
        )  # fmt: skip

    takes, clips = [], []
    plan = (("walk", "clap", "punch"), ("squat", "run", "clap"), ("punch", "kick", "squat"),
            ("clap", "jump", "punch"))  # fmt: skip
    for labels in plan:
        parts = [clip(label) for label in labels]
        parts[1] = swap(parts[1], clip("wave"))
        parts[2] = swap(clip("wave"), parts[2])
        clips += parts
        takes.append(_concat(parts))
    encoder = SequenceEncoder().fit(clips)
    return encoder, SequenceStore([encoder.sequence(m) for m in takes])


@pytest.mark.parametrize("name", ["arms", "right-arm"])
def test_a_body_parts_first_stage_keeps_what_the_scan_on_the_part_finds(
    swapped_arms: tuple[SequenceEncoder, SequenceStore], name: str, tmp_path: Path
) -> None:
    """Above the frame limit (forced: 0), a body part's segment costs are of the part's codes
    (the DTW's metric on the part): the stretches of the exhaustive scan's best hits on the
    part are in the pool, and the search returns the scan's hits; the whole body's segment
    costs with the same pools miss some."""
    from indexer.body import parse_body
    from indexer.engine import BodyQuery
    from indexer.subsequence import FacingQuery, TurnableQuery, mean_facing

    encoder, store = swapped_arms
    query = rotate_motion(_motion(tmp_path, "wave", 999), float(np.radians(30.0)))
    part = BodyQuery.of(encoder, query, parse_body(name))
    staged = SubsequenceParams(exact_up_to_frames=0, coarse_pool=160, pool=40)
    searcher = StretchSearch(
        store,
        encoder.target_fps,
        staged,
        decode=(encoder.mean_, encoder.components_),
        centre=stance_centre(encoder),
    )
    every: dict[str, float] = {}
    scan = query_stretches(searcher, encoder, query, 3, part=part, exhaustive=True, timings=every)
    timings: dict[str, float] = {}
    found = query_stretches(searcher, encoder, query, 3, part=part, timings=timings)
    assert timings["stretches_compared"] < 0.15 * every["stretches_compared"]
    assert [(h.row, h.start, h.length) for h in found] == [(h.row, h.start, h.length) for h in scan]
    np.testing.assert_allclose([h.score for h in found], [h.score for h in scan], rtol=1e-6)
    facing = FacingQuery(mean_facing(query), TurnableQuery(encoder, query).sequence)
    sequence = encoder.sequence(query)
    rows = np.arange(len(store), dtype=np.int64)

    def pooled(root: np.ndarray | None) -> set[tuple[int, int, int]]:
        r, s, m, _ = searcher.candidates(sequence, rows, facing, root)
        return set(zip(r.tolist(), s.tolist(), m.tolist(), strict=True))

    best = {(h.row, h.start, h.length) for h in scan}
    assert best <= pooled(part.root)
    assert not best <= pooled(None)
