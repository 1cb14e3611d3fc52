"""Entry points a job task (or the CLI) calls: train, sample, and both in one go."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from motion.formats.bvh import read_bvh, write_bvh
from worker.synthesis.errors import SynthesisError
from worker.synthesis.model import MotionSynthesisModel

Progress = Callable[[str, float], None]


@dataclass(frozen=True)
class Variant:
    """One written variant and how the acceptance test went.

    Attributes
    ----------
    path : Path
        The BVH file.
    rejected : int
        Draws the acceptance test discarded before this one.
    accepted : bool
        False if every allowed draw failed the test (the closest one was written).
    """

    path: Path
    rejected: int
    accepted: bool


def acceptance_summary(variants: list[Variant]) -> dict[str, int]:
    """Counts for a report: variants, draws rejected in all, variants that never passed."""
    return {
        "variants": len(variants),
        "rejected_draws": sum(v.rejected for v in variants),
        "unaccepted_variants": sum(not v.accepted for v in variants),
    }


def train(
    *,
    clips: list[Path],
    model_out: Path | None = None,
    seed: int = 0,
    progress: Progress | None = None,
    params: dict[str, Any] | None = None,
) -> MotionSynthesisModel:
    """Read the clips, fit a model (``params``: constructor overrides), optionally save it.

    Raises
    ------
    MotionError
        Unreadable clips (with file and line), fewer than two clips, short clips, clips on
        different skeletons.
    """
    read = [read_bvh(path) for path in clips]
    model = MotionSynthesisModel(**{"random_state": seed, **(params or {})}).fit(
        read, [str(p) for p in clips], progress=progress
    )
    if model_out is not None:
        model.save(model_out)
    return model


def sample_variants(
    *,
    model: MotionSynthesisModel,
    variants: int,
    seconds: float,
    seed: int,
    out_dir: Path,
    progress: Progress | None = None,
    compact: bool = False,
    loop: bool = False,
) -> list[Variant]:
    """Write ``variants`` BVH files of ``seconds`` each to ``out_dir``; variant i is a function
    of ``(seed, i)`` only. With ``loop``, each variant's end joins its start
    (:meth:`MotionSynthesisModel.sample_report`)."""
    if variants < 1:
        raise SynthesisError(f"variants must be at least 1, got {variants}")
    fps = 1.0 / model.structure_.frame_time
    n_frames = round(seconds * fps)
    least = 8 if loop else 4
    if n_frames < least:
        kind = "a looping variant" if loop else "a variant"
        raise SynthesisError(f"{seconds} s is {n_frames} frames; {kind} needs at least {least}")
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for i in range(variants):
        rng = np.random.default_rng([seed, i])
        clip, rejected, accepted = model.sample_checked(n_frames, rng, compact=compact, loop=loop)
        path = write_bvh(clip, out_dir / f"variant_{i:03d}.bvh")
        written.append(Variant(path, rejected, accepted))
        if progress is not None:
            progress("sampling", (i + 1) / variants)
    return written


def synthesise(
    *,
    clips: list[Path],
    variants: int,
    seconds: float,
    seed: int,
    out_dir: Path,
    progress: Progress | None = None,
    params: dict[str, Any] | None = None,
    loop: bool = False,
) -> list[Variant]:
    """Train on ``clips`` and write ``variants`` variants of ``seconds`` seconds to ``out_dir``.

    Parameters
    ----------
    clips : list of Path
        At least two BVH files on one skeleton.
    variants : int
    seconds : float
    seed : int
    out_dir : Path
    progress : callable, optional
        ``progress(stage, fraction)``; training reports ``fitting <unit>``, then ``sampling``.
    params : dict, optional
        Overrides of :class:`MotionSynthesisModel`'s constructor parameters.
    loop : bool
        Each variant's end joins its start (cyclic motions).

    Returns
    -------
    list of Variant
        The written BVH files, ``variant_000.bvh`` onwards, with their acceptance results.
    """
    model = train(clips=clips, seed=seed, progress=progress, params=params)
    return sample_variants(
        model=model,
        variants=variants,
        seconds=seconds,
        seed=seed,
        out_dir=out_dir,
        progress=progress,
        loop=loop,
    )
