"""``mocap eval retrieval``: leave-one-out (or cross-group) evaluation of a method and baselines.

The models are fitted on the library itself without its labels (as an index build would be);
labels only score the rankings. Baselines run on the same clips in the same process: DTW on the
same per-frame features with dtaidistance (unconstrained, length-normalised), and the order-less
bag of sparse codes.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from indexer.body import parse_body
from indexer.dtw import dtw_distances
from indexer.encoder import PyramidEncoder
from indexer.engine import BodyQuery, Ranker, RankingParams, RetrievalModel, check_body_method
from indexer.evaluation import (
    RetrievalReport,
    collect_scores,
    evaluate,
    write_confusion_json,
    write_confusion_png,
    write_pr_png,
)
from indexer.features import BASELINE_FEATURES, FrameFeatures, VelocityFrame
from indexer.library import LabelledLibrary
from indexer.methods import DEFAULT_METHOD, Method
from indexer.pyramid import Normalisation
from indexer.sequences import SequenceEncoder, resample
from mocap_common.progress import progress_bar

PRINTED_KEYS = (
    "n_clips",
    "n_classes",
    "method",
    "map",
    "precision_at_10",
    "tp_top20",
    "query_ms_p50",
)
"""What ``mocap eval retrieval`` prints without ``--json`` (besides the baselines)."""
SUMMARY_KEYS = (
    "map",
    "precision_at_10",
    "precision_at_class",
    "tp_top20",
    "query_ms_p50",
    "query_ms_p99",
)


@dataclass(frozen=True)
class EvalSettings:
    """The method under test and its parameters (defaults: the shipped pipeline)."""

    method: Method = DEFAULT_METHOD
    n_atoms: int = 16
    n_nonzero: int = 5
    sigma: float = 0.25
    sigma_unit: str = "seconds"
    n_levels: int = 3
    normalisation: Normalisation = "level"
    ksvd_iter: int = 10
    ksvd_frames: int = 20_000
    n_components: int = 24
    candidates: int = 200
    exact_up_to: int = 1000
    window_s: float = 0.8
    max_duration_ratio: float | None = 3.0
    subsequence_ratio: float | None = 2.0
    subsequence_reduce: Literal["min", "mean"] = "mean"
    subsequence_most: int = 4
    squared: bool = True
    weigh_reliability: bool = True
    velocity_frame: VelocityFrame = "travel"
    velocity_smooth_s: float = 0.25
    velocity_cap_cm: float | None = 80.0
    velocity_saturation_cm_s: float = 30.0
    joint_velocity_s: float = 0.3
    joint_velocity_cap_cm: float | None = None
    stance_centring: float = 1.0
    baselines: bool = True
    seed: int = 0
    body: str = "whole"
    """The part of the body queries are matched on (:mod:`indexer.body`); the baselines
    always compare whole bodies."""
    learn_on: int | None = None
    """Fit the models on this many clips drawn with ``learn_seed`` (as ``mocap index build
    --learn-on N --seed S``), then encode and query every clip; None: fit on all."""
    learn_seed: int = 0

    @property
    def features(self) -> FrameFeatures:
        """The per-frame features of both encoders (their root-velocity settings)."""
        return FrameFeatures.from_params(asdict(self))

    @property
    def needs_pyramid(self) -> bool:
        return self.baselines or "stpm" in self.method or self.method == "bag-of-codes"


def learning_sample(n_clips: int, learn_on: int | None, seed: int) -> list[int]:
    """The clips the models are fitted on: all, or ``learn_on`` of them in a random order drawn
    from ``seed`` (the rule of :func:`indexer.library_build.learn_models` when every clip reads),
    returned in the library's order."""
    if learn_on is not None and learn_on < 1:
        raise ValueError(f"learn_on must be at least 1, got {learn_on}")
    if learn_on is None or learn_on >= n_clips:
        return list(range(n_clips))
    order = np.random.default_rng(seed).permutation(n_clips)
    return sorted(int(i) for i in order[:learn_on])


def _summary(report: RetrievalReport) -> dict[str, Any]:
    full = report.as_dict()
    return {k: full[k] for k in SUMMARY_KEYS if k in full}


def _dtw_baseline(
    library: LabelledLibrary, groups: list[str] | None, fps: float, progress: bool
) -> RetrievalReport:
    features = BASELINE_FEATURES
    seqs = [resample(features(m), m.fps, fps) for m in library.motions]
    bar = progress_bar(range(len(seqs)), "DTW baseline", enabled=progress)
    it = iter(bar)

    def query(i: int) -> np.ndarray:
        next(it, None)
        return dtw_distances(seqs[i], seqs)

    scores, times = collect_scores(query, len(seqs))
    return evaluate(scores, library.labels, higher_is_better=False, groups=groups, query_ms=times)


def run_retrieval_eval(
    library: LabelledLibrary,
    *,
    settings: EvalSettings,
    cross_group: bool = False,
    out_dir: Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Fit, encode, query every clip, score; return the JSON-able result (and write plots).

    Parameters
    ----------
    library : LabelledLibrary
        With ``groups`` when ``cross_group`` is set.
    settings : EvalSettings
    cross_group : bool
        Each query ranks only the clips of other groups.
    out_dir : Path, optional
        Where ``confusion.png``, ``confusion.json`` and ``pr.png`` go.
    """
    if cross_group and library.groups is None:
        raise ValueError("cross-group evaluation needs a group column")
    groups = library.groups if cross_group else None
    start = time.perf_counter()
    velocity = settings.features
    sequences = SequenceEncoder(
        n_components=settings.n_components,
        weigh_reliability=settings.weigh_reliability,
        velocity_frame=velocity.velocity_frame,
        velocity_smooth_s=velocity.velocity_smooth_s,
        velocity_cap_cm=velocity.velocity_cap_cm,
        velocity_saturation_cm_s=velocity.velocity_saturation_cm_s,
        joint_velocity_s=velocity.joint_velocity_s,
        joint_velocity_cap_cm=velocity.joint_velocity_cap_cm,
        stance_centring=velocity.stance_centring,
    )
    pyramid = (
        PyramidEncoder(
            n_atoms=settings.n_atoms,
            n_nonzero=settings.n_nonzero,
            sigma=settings.sigma,
            sigma_unit=settings.sigma_unit,  # type: ignore[arg-type]
            n_levels=settings.n_levels,
            normalisation=settings.normalisation,
            n_iter=settings.ksvd_iter,
            max_frames=settings.ksvd_frames,
            random_state=settings.seed,
            progress=progress,
            velocity_frame=velocity.velocity_frame,
            velocity_smooth_s=velocity.velocity_smooth_s,
            velocity_cap_cm=velocity.velocity_cap_cm,
            velocity_saturation_cm_s=velocity.velocity_saturation_cm_s,
        )
        if settings.needs_pyramid
        else None
    )
    fitted_on = learning_sample(len(library.motions), settings.learn_on, settings.learn_seed)
    model = RetrievalModel.fit(
        [library.motions[i] for i in fitted_on], sequences=sequences, pyramid=pyramid
    )
    bar = progress_bar(library.motions, "encoding", enabled=progress)
    codes = [model.encode(m) for m in bar]
    train_s = time.perf_counter() - start
    ranker = Ranker(
        codes,
        target_fps=sequences.target_fps,
        params=RankingParams(
            window_s=settings.window_s,
            max_duration_ratio=settings.max_duration_ratio,
            subsequence_ratio=settings.subsequence_ratio,
            subsequence_reduce=settings.subsequence_reduce,
            subsequence_most=settings.subsequence_most,
            candidates=settings.candidates,
            exact_up_to=settings.exact_up_to,
            squared=settings.squared,
        ),
        n_columns=pyramid.n_columns if pyramid else None,
    )

    body = parse_body(settings.body)
    if not body.is_whole:
        check_body_method(settings.method)

    def query(i: int) -> np.ndarray:
        motion = library.motions[i]
        if body.is_whole:
            return ranker.distances(model.encode(motion), settings.method)
        part = BodyQuery.of(model.sequences, motion, body)
        return ranker.distances(model.encode(motion), settings.method, part=part)

    query(0)  # compile the numba kernels outside the timings
    scores, times = collect_scores(query, len(codes))
    report = evaluate(scores, library.labels, higher_is_better=False, groups=groups, query_ms=times)
    result: dict[str, Any] = {
        "n_clips": report.n_clips,
        "n_classes": report.n_classes,
        "protocol": report.protocol,
        "method": settings.method,
        "body": body.name,
        **_summary(report),
        "chance_map": report.chance_map,
        "per_class_ap": report.as_dict()["per_class_ap"],
        "train_s": round(train_s, 2),
        "learned_on_clips": len(fitted_on),
        "settings": asdict(settings),
    }
    reports: dict[str, RetrievalReport] = {settings.method: report}
    if settings.baselines:
        dtw = _dtw_baseline(library, groups, sequences.target_fps, progress)
        bag_scores, bag_times = collect_scores(
            lambda i: ranker.distances(model.encode(library.motions[i]), "bag-of-codes"), len(codes)
        )
        bag = evaluate(
            bag_scores, library.labels, higher_is_better=False, groups=groups, query_ms=bag_times
        )
        result["baselines"] = {"dtw": _summary(dtw), "bag_of_codes": _summary(bag)}
        reports.update({"dtw": dtw, "bag_of_codes": bag})
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        write_confusion_png(
            report,
            out_dir / "confusion.png",
            title=f"{settings.method}: top-1 result per query class",
        )
        write_confusion_json(report, out_dir / "confusion.json")
        write_pr_png(reports, out_dir / "pr.png")
        result["files"] = [str(out_dir / n) for n in ("confusion.png", "confusion.json", "pr.png")]
    return result
