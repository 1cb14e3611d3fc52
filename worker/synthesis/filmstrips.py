"""Filmstrips (common skeleton) of a take and of variants, one PNG each and all of them stacked."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from motion.clip import BvhClip
from motion.kinematics import forward_kinematics
from motion.mapping import map_to_common
from motion.normalise import normalise
from motion.plot import plot_filmstrip


def filmstrip(clip: BvhClip, path: Path, title: str, panels: int = 8) -> Path:
    """Write the filmstrip of one clip (its common-skeleton motion, the pelvis height kept)."""
    motion = normalise(map_to_common(forward_kinematics(clip)), mode="clip")
    lifted = motion.positions.copy()
    lifted[..., 1] += motion.root_trajectory[:, None, 1]
    return plot_filmstrip(lifted, path, fps=motion.fps, title=title, n_panels=panels)


def stack_pngs(paths: Sequence[Path], out: Path) -> Path:
    """One PNG with the given PNGs one under the other (left-aligned, white padding)."""
    import matplotlib.image as mpimg

    images = [np.asarray(mpimg.imread(p), dtype=np.float32) for p in paths]
    images = [im if im.shape[2] == 4 else np.dstack([im, np.ones(im.shape[:2])]) for im in images]
    width = max(im.shape[1] for im in images)
    rows = [
        np.pad(im, ((0, 0), (0, width - im.shape[1]), (0, 0)), constant_values=1.0) for im in images
    ]
    mpimg.imsave(out, np.clip(np.concatenate(rows, axis=0), 0.0, 1.0))
    return out


def write_filmstrips(
    take: BvhClip,
    take_name: str,
    variants: Sequence[BvhClip],
    out_dir: Path,
    *,
    seed: int = 0,
    panels: int = 8,
) -> list[Path]:
    """``training.png``, ``variant_000.png`` … and ``comparison.png`` (all of them stacked, the
    take on top) in ``out_dir``.

    Parameters
    ----------
    take : BvhClip
        A training take.
    take_name : str
        Its name, for the title.
    variants : sequence of BvhClip
    out_dir : Path
    seed : int
        For the titles.
    panels : int
        Poses per filmstrip.

    Returns
    -------
    list of Path
        The take's and the variants' PNGs, then ``comparison.png``.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    pngs = [filmstrip(take, out_dir / "training.png", f"training clip {take_name}", panels)]
    for i, variant in enumerate(variants):
        title = f"variant {i} (seed {seed})"
        pngs.append(filmstrip(variant, out_dir / f"variant_{i:03d}.png", title, panels))
    return [*pngs, stack_pngs(pngs, out_dir / "comparison.png")]
