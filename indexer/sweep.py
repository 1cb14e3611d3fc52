"""``mocap eval sweep``: the parameter sweep behind the defaults (docs/retrieval.md).

Two families are swept on one labelled library, leave-one-out, labels used only for scoring:

- STPM (the thesis's method): dictionary size q and sparsity m (one K-SVD per pair, shared by
  the rows that use it), TSR gap σ, pyramid levels L and normalisation; with the thesis's
  settings (q 700, m 35, σ 7 frames, L 3) as one row.
- The default pipeline: DTW band width, duration gate, PCA dimensions, candidate count.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from indexer.encoder import PyramidEncoder
from indexer.engine import ClipCode, Ranker, RankingParams
from indexer.evaluation import collect_scores, evaluate
from indexer.ksvd import KSVD
from indexer.library import LabelledLibrary
from indexer.methods import Method
from indexer.pyramid import Normalisation
from indexer.sequences import SequenceEncoder
from mocap_common.progress import progress_bar

THESIS = {
    "q": 700,
    "m": 35,
    "sigma": 7.0,
    "sigma_unit": "frames",
    "levels": 3,
    "normalisation": "none",
}


@dataclass(frozen=True)
class StpmRow:
    q: int
    m: int
    sigma: float
    sigma_unit: str
    levels: int
    normalisation: Normalisation


def stpm_grid(quick: bool = False) -> list[StpmRow]:
    """The STPM rows: the thesis's settings, then a grid around the tuned ones."""
    rows = [StpmRow(700, 35, 7.0, "frames", 3, "none"), StpmRow(700, 35, 7.0, "frames", 3, "level")]
    qs, ms = ((16,), (5,)) if quick else ((16, 64, 128), (3, 5))
    for q, m in itertools.product(qs, ms):
        for levels, norm in itertools.product((1, 3), ("none", "level", "cube")):
            rows.append(StpmRow(q, m, 0.25, "seconds", levels, norm))  # type: ignore[arg-type]
    for sigma in (0.1, 0.5):
        rows.append(StpmRow(16, 5, sigma, "seconds", 3, "level"))
    return rows


STPM_CANDIDATES = 50  # re-ranked by the stpm+band-dtw rows of the sweep


def _score(
    library: LabelledLibrary, ranker: Ranker, codes: list[ClipCode], method: Method
) -> dict[str, Any]:
    scores, times = collect_scores(lambda i: ranker.distances(codes[i], method), len(codes))
    report = evaluate(scores, library.labels, higher_is_better=False, query_ms=times)
    return {
        "map": report.map,
        "precision_at_10": report.precision_at_10,
        "tp_top20": report.tp_top20,
        "query_ms_p50": report.query_ms_p50,
    }


def sweep_stpm(
    library: LabelledLibrary, *, quick: bool = False, progress: bool = True
) -> Iterator[dict[str, Any]]:
    """Yield one result per STPM row (methods ``stpm`` and ``stpm+band-dtw``)."""
    sequences = SequenceEncoder().fit(library.motions)
    base = [sequences.sequence(m) for m in library.motions]
    dictionaries: dict[tuple[int, int], tuple[KSVD, float]] = {}
    for row in progress_bar(stpm_grid(quick), "STPM sweep", enabled=progress):
        encoder = PyramidEncoder(
            n_atoms=row.q,
            n_nonzero=row.m,
            sigma=row.sigma,
            sigma_unit=row.sigma_unit,
            n_levels=row.levels,
            normalisation=row.normalisation,
        )
        if (row.q, row.m) not in dictionaries:
            start = time.perf_counter()
            encoder.fit(library.motions)
            dictionaries[(row.q, row.m)] = (encoder.dictionary_, time.perf_counter() - start)
        encoder.dictionary_, fit_s = dictionaries[(row.q, row.m)]
        codes = []
        for motion, seq in zip(library.motions, base, strict=True):
            codes.append(
                ClipCode(
                    sequence=seq,
                    embedding=sequences.embed(seq),
                    descriptor=encoder.transform_one(motion),
                )
            )
        # 50 of the 224 clips: enough for the first stage's quality to show (the default's
        # exact_up_to would re-rank every clip of so small a library)
        ranker = Ranker(
            codes,
            target_fps=sequences.target_fps,
            params=RankingParams(candidates=STPM_CANDIDATES, candidate_fraction=0.0, exact_up_to=0),
            n_columns=encoder.n_columns,
        )
        nnz = float(np.mean([c.descriptor.keys.size for c in codes if c.descriptor]))
        for method in ("stpm", "stpm+band-dtw"):
            yield {
                "family": "stpm",
                "method": method,
                **row.__dict__,
                "thesis": row.q == 700 and row.normalisation == "none",
                "ksvd_fit_s": round(fit_s, 1),
                "nnz_per_clip": round(nnz),
                **_score(library, ranker, codes, method),
            }


def sweep_pipeline(library: LabelledLibrary, *, progress: bool = True) -> Iterator[dict[str, Any]]:
    """Yield one result per setting of the default pipeline's stages."""
    settings: list[dict[str, Any]] = []
    for window in (0.0, 0.27, 0.4, 0.6, 0.8, 1.2, 10.0):
        settings.append({"window_s": window})
    for ratio in (None, 2.0, 3.0, 5.0):
        settings.append({"max_duration_ratio": ratio})
    for comps in (8, 16, 24, 32, 63):
        settings.append({"n_components": comps})
    settings.append({"squared": False})
    settings.append({"squared": False, "window_s": 0.27, "n_components": 8})  # the old default
    for cand in (20, 50, 100, 200):
        settings.append({"candidates": cand, "exact_up_to": 0})
    encoders: dict[int, tuple[SequenceEncoder, list[ClipCode]]] = {}
    for change in progress_bar(settings, "pipeline sweep", enabled=progress):
        comps = int(change.get("n_components", SequenceEncoder().n_components))
        if comps not in encoders:
            enc = SequenceEncoder(n_components=comps).fit(library.motions)
            seqs = [enc.sequence(m) for m in library.motions]
            encoders[comps] = (enc, [ClipCode(sequence=s, embedding=enc.embed(s)) for s in seqs])
        enc, codes = encoders[comps]
        params = RankingParams(**{k: v for k, v in change.items() if k != "n_components"})
        ranker = Ranker(codes, target_fps=enc.target_fps, params=params)
        method: Method = "embed+band-dtw" if "candidates" in change else "band-dtw"
        yield {
            "family": "pipeline",
            "method": method,
            "n_components": comps,
            "window_s": params.window_s,
            "squared": params.squared,
            "max_duration_ratio": params.max_duration_ratio,
            "candidates": params.candidates,
            **_score(library, ranker, codes, method),
        }
