"""``mocap eval subsequence``: labelled queries searched inside long recordings (issue 19).

Every query is searched, by subsequence search (:mod:`indexer.subsequence`), in the long
recordings it is allowed to see (by default those whose file name does not begin with the
query's group, e.g. its subject); a returned stretch is a hit when its interval has an IoU of
at least ``min_iou`` with an interval of the query's label in that recording (``intervals.csv``:
``recording,label,start_s,end_s``). Reported: precision at k (mean over the queries), per class
and overall, for the default and — in the same run, on the same recordings — the baseline,
plain subsequence DTW (:func:`indexer.band_dtw.open_end_dtw`, open begin and end, on the fixed
baseline features :data:`indexer.features.BASELINE_FEATURES`, the hits merged as the default's).

The recordings' PCA basis is learned from the recordings themselves (as ``mocap index build``
would learn it; no labels), and their stretches are compared exactly as
``LibraryIndex.search(..., subsequence=True)`` compares them (:func:`query_stretches`).
Interval times are on the recording's clock: a Kinect JSON-lines recording whose first frame has
``timestamp`` t0 has its frames at t − t0 seconds from the start.

Every returned stretch that is not a hit is also told apart (:func:`miss_kind`, ``misses`` in
the result, for the default and the baseline): the query's action with too small an IoU (the
boundaries), another action (the interval it overlaps most is of another label), or no labelled
interval at all (motion between the annotated actions).
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from numpy.typing import NDArray

from indexer.band_dtw import SequenceStore
from indexer.features import BASELINE_FEATURES
from indexer.library import LabelledLibrary
from indexer.sequences import SequenceEncoder, resample
from indexer.subsequence import (
    StretchHit,
    StretchSearch,
    SubsequenceParams,
    open_end_hits,
    stance_centre,
)
from indexer.subsequence_search import query_stretches
from motion.errors import MotionError
from motion.normalise import NormalisedMotion

FloatArray = NDArray[np.float64]
SUBSEQUENCE_JSON = "subsequence.json"
SUBSEQUENCE_PNG = "subsequence.png"
_MAX_INTERVAL_ROWS = 100_000
_TIMESTAMP_LINES = 50


@dataclass(frozen=True)
class Interval:
    label: str
    start_s: float
    end_s: float


def read_intervals(path: Path) -> dict[str, list[Interval]]:
    """``recording → intervals`` from a CSV with ``recording,label,start_s,end_s`` columns.

    Raises :class:`motion.errors.MotionError` naming the file and line of a bad row.
    """
    out: dict[str, list[Interval]] = {}
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            missing = {"recording", "label", "start_s", "end_s"} - set(reader.fieldnames or [])
            if missing:
                raise MotionError(f"{path}:1: missing column(s) {', '.join(sorted(missing))}")
            for line, row in enumerate(reader, start=2):
                if line > _MAX_INTERVAL_ROWS:
                    raise MotionError(f"{path}:{line}: more than {_MAX_INTERVAL_ROWS} rows")
                try:
                    start, end = float(row["start_s"]), float(row["end_s"])
                except (TypeError, ValueError) as exc:
                    raise MotionError(f"{path}:{line}: start_s/end_s are not numbers") from exc
                if not (np.isfinite(start) and np.isfinite(end) and end > start):
                    raise MotionError(f"{path}:{line}: needs finite start_s < end_s")
                out.setdefault(row["recording"], []).append(Interval(row["label"], start, end))
    except OSError as exc:
        raise MotionError(f"{path}: {exc.strerror or exc}") from exc
    return out


def first_timestamp(path: Path) -> float:
    """The clock time of a recording's first frame: a Kinect JSON-lines file's first
    ``timestamp`` (looked for in its first lines), 0 for every other format."""
    if path.suffix.lower() != ".jsonl":
        return 0.0
    with path.open(encoding="utf-8") as fh:
        for _, text in zip(range(_TIMESTAMP_LINES), fh, strict=False):
            try:
                record = json.loads(text)
            except ValueError:
                continue
            if isinstance(record, dict) and isinstance(record.get("timestamp"), int | float):
                return float(record["timestamp"])
    return 0.0


def iou(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Intersection over union of two time intervals."""
    inter = max(0.0, min(a[1], b[1]) - max(a[0], b[0]))
    union = max(a[1], b[1]) - min(a[0], b[0])
    return inter / union if union > 0 else 0.0


@dataclass
class Recording:
    """A long recording: its name, motion, clock offset and labelled intervals."""

    name: str
    motion: NormalisedMotion
    intervals: list[Interval]
    offset_s: float = 0.0

    @property
    def duration_s(self) -> float:
        return (self.motion.n_frames - 1) / self.motion.fps


def _seconds(hit: StretchHit, frames: int, duration_s: float) -> tuple[float, float]:
    step = duration_s / max(frames - 1, 1)
    return hit.start * step, min((hit.start + hit.length - 1) * step, duration_s)


MISS_KINDS = ("right_action_low_iou", "wrong_action", "unlabelled")
"""What a returned stretch that is not a hit overlaps most (:func:`miss_kind`)."""


def miss_kind(
    span: tuple[float, float], label: str, intervals: Sequence[Interval], min_iou: float
) -> str | None:
    """None for a hit (IoU ≥ ``min_iou`` with an interval of ``label``), else one of
    :data:`MISS_KINDS`: the label of the interval the span overlaps longest, or none."""
    if any(iou(span, (iv.start_s, iv.end_s)) >= min_iou for iv in intervals if iv.label == label):
        return None
    overlap, most = max(
        ((min(span[1], iv.end_s) - max(span[0], iv.start_s), iv) for iv in intervals),
        key=lambda t: t[0],
        default=(0.0, None),
    )
    if most is None or overlap <= 0.0:
        return "unlabelled"
    return "right_action_low_iou" if most.label == label else "wrong_action"


def _score(
    hits: Sequence[StretchHit],
    label: str,
    recordings: Sequence[Recording],
    frames: Sequence[int],
    min_iou: float,
    misses: dict[str, int] | None = None,
) -> tuple[float, list[dict[str, Any]]]:
    """Precision of ``hits`` and how each is shown; ``misses`` counts the kinds of miss."""
    shown = []
    good = 0
    for h in hits:
        rec = recordings[h.row]
        a, b = _seconds(h, frames[h.row], rec.duration_s)
        a, b = a + rec.offset_s, b + rec.offset_s
        best = max(
            (iou((a, b), (iv.start_s, iv.end_s)) for iv in rec.intervals if iv.label == label),
            default=0.0,
        )
        good += best >= min_iou
        kind = miss_kind((a, b), label, rec.intervals, min_iou)
        if kind is not None and misses is not None:
            misses[kind] = misses.get(kind, 0) + 1
        shown.append(
            {
                "recording": rec.name,
                "start_s": round(a, 2),
                "end_s": round(b, 2),
                "iou": round(best, 3),
                **({"miss": kind} if kind is not None else {}),
            }
        )
    return good / max(len(hits), 1) if hits else 0.0, shown


def _summary(
    labels: Sequence[str], precision: Sequence[float], groups: Sequence[str] | None = None
) -> dict[str, Any]:
    per: dict[str, list[float]] = {}
    for lab, p in zip(labels, precision, strict=True):
        per.setdefault(lab, []).append(p)
    out: dict[str, Any] = {
        "p_at_k": round(float(np.mean(precision)), 4) if precision else None,
        "per_class": {c: round(float(np.mean(v)), 4) for c, v in sorted(per.items())},
    }
    if groups is not None:
        by: dict[str, list[float]] = {}
        for g, p in zip(groups, precision, strict=True):
            by.setdefault(g, []).append(p)
        out["per_group"] = {g: round(float(np.mean(v)), 4) for g, v in sorted(by.items())}
    return out


def run_subsequence_eval(
    queries: LabelledLibrary,
    recordings: Sequence[Recording],
    *,
    allowed: Callable[[int], Sequence[int]],
    k: int = 5,
    min_iou: float = 0.5,
    params: SubsequenceParams | None = None,
    encoder: SequenceEncoder | None = None,
    baselines: bool = True,
    out_dir: Path | None = None,
) -> dict[str, Any]:
    """Precision at ``k`` of subsequence search for every query, the baseline beside it.

    ``allowed(q)``: the rows of ``recordings`` query ``q`` is searched in.
    """
    if not recordings or len(queries) == 0:
        raise MotionError("subsequence evaluation needs recordings and queries")
    params = params or SubsequenceParams()
    t0 = time.perf_counter()
    encoder = (encoder or SequenceEncoder()).fit([r.motion for r in recordings])
    sequences = [encoder.sequence(r.motion) for r in recordings]
    frames = [int(s.shape[0]) for s in sequences]
    searcher = StretchSearch(
        SequenceStore(sequences),
        encoder.target_fps,
        params,
        decode=(encoder.mean_, encoder.components_),
        centre=stance_centre(encoder),
    )
    base_seqs = [
        resample(BASELINE_FEATURES(r.motion), r.motion.fps, encoder.target_fps) for r in recordings
    ]
    fit_s = time.perf_counter() - t0
    ours: list[float] = []
    theirs: list[float] = []
    per_query: list[dict[str, Any]] = []
    query_ms: list[float] = []
    baseline_ms: list[float] = []
    misses: dict[str, int] = dict.fromkeys(MISS_KINDS, 0)
    baseline_misses: dict[str, int] = dict.fromkeys(MISS_KINDS, 0)
    for q, (motion, label, path) in enumerate(
        zip(queries.motions, queries.labels, queries.paths, strict=True)
    ):
        rows = np.asarray(sorted(allowed(q)), dtype=np.int64)
        t = time.perf_counter()
        hits = query_stretches(searcher, encoder, motion, k, rows=rows) if rows.size else []
        query_ms.append((time.perf_counter() - t) * 1e3)
        p, shown = _score(hits, label, recordings, frames, min_iou, misses)
        ours.append(p)
        entry: dict[str, Any] = {"query": path.name, "label": label, "p_at_k": p, "hits": shown}
        if baselines:
            t = time.perf_counter()
            qb = resample(BASELINE_FEATURES(motion), motion.fps, encoder.target_fps)
            found = open_end_hits(qb, [base_seqs[r] for r in rows.tolist()], k)
            base = [
                StretchHit(int(rows[h.row]), h.start, h.length, h.score, h.whole, h.merged)
                for h in found
            ]
            baseline_ms.append((time.perf_counter() - t) * 1e3)
            pb, shown_b = _score(base, label, recordings, frames, min_iou, baseline_misses)
            theirs.append(pb)
            entry["baseline"] = {"p_at_k": pb, "hits": shown_b}
        per_query.append(entry)
    result: dict[str, Any] = {
        "k": k,
        "min_iou": min_iou,
        "n_queries": len(queries),
        "recordings": [
            {"name": r.name, "duration_s": round(r.duration_s, 2), "intervals": len(r.intervals)}
            for r in recordings
        ],
        "hours": round(sum(r.duration_s for r in recordings) / 3600.0, 3),
        "method": "subsequence (banded DTW over stretches, facing-aligned)",
        "parameters": {**asdict(params), "scales": list(params.scales)},
        **_summary(queries.labels, ours, queries.groups),
        "misses": misses,
        "timings": {
            "fit_s": round(fit_s, 2),
            "query_ms_p50": round(float(np.median(query_ms)), 1),
        },
        "per_query": per_query,
    }
    if baselines:
        result["baselines"] = {
            "subsequence_dtw": {
                **_summary(queries.labels, theirs, queries.groups),
                "misses": baseline_misses,
                "query_ms_p50": round(float(np.median(baseline_ms)), 1),
            }
        }
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / SUBSEQUENCE_JSON).write_text(json.dumps(result, indent=2) + "\n")
        write_subsequence_png(result, out_dir / SUBSEQUENCE_PNG)
    return result


def load_recordings(
    folder: Path, intervals: Mapping[str, list[Interval]], read: Callable[[Path], NormalisedMotion]
) -> list[Recording]:
    """The recordings named in ``intervals`` that are in ``folder``, read in name order."""
    out = []
    for name in sorted(intervals):
        path = folder / name
        if not path.is_file():
            raise MotionError(f"{path}: named in the intervals but not found")
        out.append(Recording(name, read(path), intervals[name], first_timestamp(path)))
    return out


def by_group_prefix(
    queries: LabelledLibrary, recordings: Sequence[Recording]
) -> Callable[[int], list[int]]:
    """Query q sees the recordings whose names do not begin with its group (its subject)."""
    groups = queries.groups

    def allowed(q: int) -> list[int]:
        if groups is None:
            return list(range(len(recordings)))
        return [i for i, r in enumerate(recordings) if not r.name.startswith(groups[q])]

    return allowed


def write_subsequence_png(result: Mapping[str, Any], path: Path) -> Path:
    """Bars of precision at k per class and overall, the default beside the baseline."""
    classes = list(result["per_class"])
    names = [*classes, "all"]
    series = [("default", [result["per_class"][c] for c in classes] + [result["p_at_k"]])]
    base = result.get("baselines", {}).get("subsequence_dtw")
    if base is not None:
        series.append(
            ("subsequence DTW", [base["per_class"].get(c, 0.0) for c in classes] + [base["p_at_k"]])
        )
    fig = Figure(figsize=(max(6.0, 0.9 * len(names) + 2.0), 4.0), dpi=100, layout="constrained")
    ax = fig.add_subplot()
    width = 0.8 / len(series)
    for i, (label, values) in enumerate(series):
        x = np.arange(len(names)) + (i - (len(series) - 1) / 2) * width
        ax.bar(x, [float(v or 0.0) for v in values], width, label=label, alpha=1.0 - 0.45 * i)
    ax.set_xticks(np.arange(len(names)), names, rotation=30, ha="right")
    ax.set_ylim(0.0, 1.1)
    ax.set_ylabel(f"precision at {result['k']} (IoU ≥ {result['min_iou']})")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(
        f"subsequence search: {result['n_queries']} queries, {result['hours']:.2f} h of recordings"
    )
    fig.savefig(path)
    return path


SPEEDS = (1.0, 0.9, 1.12)
"""Each clip goes into the long takes once per speed (a slower and a faster copy besides the
clip itself), so that the takes hold different performances of every clip."""


def assemble_bandai_takes(
    bandai_root: Path,
    out_dir: Path,
    *,
    dataset: str = "dataset-2",
    clips_per_take: int = 25,
    blend_s: float = 0.5,
    seed: int = 0,
    read: Callable[[Path], NormalisedMotion] | None = None,
) -> dict[str, Any]:
    """Long takes of Bandai-Namco clips, concatenated with blended transitions (issue 19).

    The clips of each ``session_group`` are shuffled and concatenated into takes of
    ``clips_per_take`` clips, once per speed of :data:`SPEEDS` (resampled in time), each
    clip's path continuing where the previous one ended and a transition of ``blend_s``
    seconds interpolating between the two poses. Written to ``out_dir``: ``recordings/``
    (``GROUP_take_NN.jsonl``, Kinect JSON lines in metres at 30 fps), ``recordings/
    intervals.csv`` (where each clip is, by its ``content``) and ``queries.csv`` (every clip
    of the dataset as a query, its group as ``subject``, so that a query sees only the other
    groups' takes). Nothing is written into the repository: pass a folder under /tmp.
    """
    from indexer.library_index import load_clip
    from motion import skeleton
    from motion.clip import PointMotion
    from motion.formats.kinect_jsonl import write_kinect_jsonl

    reader = read or (lambda p: load_clip(p).motion)
    with (bandai_root / "labels.csv").open(newline="", encoding="utf-8") as fh:
        rows = [r for r in csv.DictReader(fh) if r["dataset"] == dataset]
    if not rows:
        raise MotionError(f"{bandai_root / 'labels.csv'}: no clip of {dataset!r}")
    recordings = out_dir / "recordings"
    recordings.mkdir(parents=True, exist_ok=True)
    fps = 30.0
    rng = np.random.default_rng(seed)
    groups: dict[str, list[dict[str, str]]] = {}
    for r in rows:
        groups.setdefault(r["session_group"], []).append(r)
    table: list[tuple[str, str, float, float, str]] = []
    seconds = 0.0
    for group, members in sorted(groups.items()):
        motions = {r["file"]: reader(bandai_root / r["file"]) for r in members}
        take_no = 0
        for speed in SPEEDS:
            order = [members[i] for i in rng.permutation(len(members))]
            for first in range(0, len(order), clips_per_take):
                take_no += 1
                name = f"{group}_take_{take_no:02d}.jsonl"
                frames: list[FloatArray] = []
                at = 0
                for r in order[first : first + clips_per_take]:
                    world = _at_rate(motions[r["file"]], fps / speed, fps)
                    if frames:
                        prev = frames[-1][-1]
                        world = world + (prev[0] - world[0, 0]) * np.array([1.0, 0.0, 1.0])
                        blend = _transition(prev, world[0], max(1, round(blend_s * fps)))
                        frames.append(blend)
                        at += blend.shape[0]
                    table.append(
                        (name, r["content"], at / fps, (at + world.shape[0] - 1) / fps, r["file"])
                    )
                    frames.append(world)
                    at += world.shape[0]
                positions = np.concatenate(frames) / 100.0
                seconds += (positions.shape[0] - 1) / fps
                write_kinect_jsonl(
                    PointMotion(
                        names=list(skeleton.JOINTS),
                        positions=positions,
                        fps=fps,
                        tracking=None,
                        skeleton="kinect_v1",
                        units="m",
                    ),
                    recordings / name,
                )
    with (recordings / "intervals.csv").open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["recording", "label", "start_s", "end_s", "clip"])
        w.writerows([(n, lab, f"{a:.4f}", f"{b:.4f}", clip) for n, lab, a, b, clip in table])
    with (out_dir / "queries.csv").open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["file", "label", "subject"])
        w.writerows(
            # absolute: the CSV's relative paths would be read from its own folder
            [
                (str((bandai_root / r["file"]).absolute()), r["content"], r["session_group"])
                for r in rows
            ]
        )
    return {
        "recordings": str(recordings),
        "takes": len({t[0] for t in table}),
        "clips_placed": len(table),
        "hours": round(seconds / 3600.0, 3),
        "queries": str(out_dir / "queries.csv"),
        "intervals": str(recordings / "intervals.csv"),
    }


def _at_rate(motion: NormalisedMotion, source_fps: float, fps: float) -> FloatArray:
    """World joint positions (cm) of a motion, played as if recorded at ``source_fps``,
    resampled to ``fps``."""
    world = motion.world_positions
    n = world.shape[0]
    duration = (n - 1) / source_fps
    count = max(2, round(duration * fps) + 1)
    src = np.linspace(0.0, n - 1, count)
    lo = np.floor(src).astype(np.int64)
    hi = np.minimum(lo + 1, n - 1)
    w = (src - lo)[:, None, None]
    out: FloatArray = world[lo] * (1.0 - w) + world[hi] * w
    return out


def _transition(a: FloatArray, b: FloatArray, frames: int) -> FloatArray:
    """``frames`` poses easing from pose ``a`` to pose ``b`` (smoothstep), both excluded."""
    t = np.arange(1, frames + 1) / (frames + 1)
    ease = (t * t * (3.0 - 2.0 * t))[:, None, None]
    out: FloatArray = a[None] * (1.0 - ease) + b[None] * ease
    return out
