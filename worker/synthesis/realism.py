"""Realism measures of ``mocap eval synthesis``: each against the training takes' own range.

Every measure is computed per clip, for the training takes and for the variants, so that a
variant can be placed inside or outside the range the takes themselves span:

- :func:`root_speed`: mean horizontal pelvis speed (cm/s);
- :func:`longest_copied_stretch`: the longest run of consecutive 15-fps frames of one motion that
  follows consecutive frames of one take, frame for frame, within a tolerance;
- :func:`two_sample_accuracy`: a classifier two-sample test, real windows against synthetic ones
  (cross-validated, windows of a clip never on both sides of a fold); 0.5 means the classifier
  cannot tell them apart.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocap_common.threads import one_blas_thread
from motion.clip import BvhClip, FloatArray
from motion.kinematics import global_transforms
from worker.synthesis.representation import Structure

COPY_TOLERANCE = 0.5
"""A frame is a copy of a take's frame when closer than this share of the takes' median step."""
WINDOW_S = 1.0
"""Length of the two-sample test's windows (seconds); consecutive windows overlap by half."""


def root_speed(clip: BvhClip, s: Structure) -> float:
    """Mean horizontal speed of the pelvis over a clip, cm/s.

    Parameters
    ----------
    clip : BvhClip
        A clip on the skeleton of ``s``.
    s : Structure
        Gives the pelvis, the up axis and the unit.
    """
    _, wp = global_transforms(clip)
    p = wp[:, s.pelvis] @ s.up.T * s.cm_per_unit
    step = np.linalg.norm(np.diff(p[:, [0, 2]], axis=0), axis=1)
    return float(step.mean() * clip.fps) if step.size else 0.0


def within(values: Sequence[float], lo: float, hi: float, margin: float = 0.05) -> float:
    """Share of ``values`` inside ``[lo·(1 − margin), hi·(1 + margin)]``."""
    v = np.asarray(values, dtype=np.float64)
    return float(np.mean((v >= lo * (1.0 - margin)) & (v <= hi * (1.0 + margin))))


def spread_range(values: Sequence[float]) -> dict[str, float]:
    """``{"min", "max", "mean"}`` of per-clip values."""
    v = np.asarray(values, dtype=np.float64)
    return {"min": float(v.min()), "max": float(v.max()), "mean": float(v.mean())}


def median_step(seqs: Sequence[FloatArray]) -> float:
    """Median distance between consecutive frames over sequences (n_frames, d)."""
    steps = np.concatenate([np.linalg.norm(np.diff(q, axis=0), axis=1) for q in seqs])
    return float(np.median(steps))


def _longest_diagonal(match: NDArray[np.bool_]) -> int:
    """Longest run of True along any diagonal (i, j), (i + 1, j + 1), ... of a matrix."""
    run = np.zeros(match.shape[1], dtype=np.int64)
    best = 0
    for row in match:
        new = np.zeros_like(run)
        new[1:] = run[:-1] + 1
        new[0] = 1
        run = np.where(row, new, 0)
        best = max(best, int(run.max(initial=0)))
    return best


def longest_copied_stretch(query: FloatArray, takes: Sequence[FloatArray], tolerance: float) -> int:
    """Longest stretch of ``query`` copied frame for frame from one of ``takes``.

    Parameters
    ----------
    query : ndarray of shape (n, d)
        A motion's frames (15 fps, normalised).
    takes : sequence of ndarray of shape (m_k, d)
    tolerance : float
        Frames closer than this are the same frame.

    Returns
    -------
    int
        Frames of the longest run ``query[i : i + L]`` within ``tolerance`` of
        ``take[j : j + L]`` frame by frame, over every take (0 if no frame matches).
    """
    best = 0
    for take in takes:
        d2 = (query * query).sum(1)[:, None] + (take * take).sum(1)[None, :] - 2.0 * query @ take.T
        best = max(best, _longest_diagonal(d2 < tolerance**2))
    return best


def copied_stretches(
    variants: Sequence[FloatArray], takes: Sequence[FloatArray], tolerance: float
) -> tuple[list[int], list[int]]:
    """Longest copied stretch of every variant against the takes, and of every take against the
    other takes (the takes' own figure)."""
    of_variants = [longest_copied_stretch(q, takes, tolerance) for q in variants]
    of_takes = [
        longest_copied_stretch(q, [t for j, t in enumerate(takes) if j != k], tolerance)
        for k, q in enumerate(takes)
    ]
    return of_variants, of_takes


def windows(seq: FloatArray, fps: float, seconds: float = WINDOW_S) -> FloatArray:
    """Fixed-length windows of poses and velocities, half overlapping.

    Parameters
    ----------
    seq : ndarray of shape (n, d)
        Normalised frames (the evaluation's 15-fps sequences).
    fps : float
    seconds : float

    Returns
    -------
    ndarray of shape (n_windows, w · 2d)
        Each row: the window's ``w`` poses and their ``w`` frame-to-frame velocities (per second),
        flattened; none if the sequence is shorter than a window plus one frame.
    """
    w = max(2, round(seconds * fps))
    vel = np.diff(seq, axis=0) * fps
    pose = seq[1:]
    n = pose.shape[0]
    if n < w:
        return np.zeros((0, 2 * w * seq.shape[1]))
    begins = np.arange(0, n - w + 1, max(1, w // 2))
    rows = [np.concatenate([pose[b : b + w].ravel(), vel[b : b + w].ravel()]) for b in begins]
    return np.asarray(rows)


def _classifiers(random_state: int, n_components: int = 20) -> dict[str, Any]:
    """Both classifiers see the windows standardised and reduced by PCA (the windows have
    ~1,900 values and the folds a few hundred rows), and weight the two classes equally in
    training (``class_weight="balanced"``): the score is a balanced accuracy, and trained
    unweighted on a majority of one class's windows (a 10× variant gives ten times a take's
    windows) both classifiers lean towards that class and the score towards 0.5 however
    different the sets are (docs/synthesis.md, "The two-sample test's class balance")."""
    from sklearn.decomposition import PCA
    from sklearn.ensemble import RandomForestClassifier
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    def reduce() -> list[Any]:
        return [StandardScaler(), PCA(n_components=n_components, random_state=random_state)]

    return {
        "logistic": make_pipeline(
            *reduce(), LogisticRegression(C=1.0, max_iter=2000, class_weight="balanced")
        ),
        "forest": make_pipeline(
            *reduce(),
            RandomForestClassifier(
                n_estimators=100,
                min_samples_leaf=2,
                class_weight="balanced",
                random_state=random_state,
                n_jobs=1,
            ),
        ),
    }


def two_sample_accuracy(
    real: Sequence[FloatArray],
    other: Sequence[FloatArray],
    fps: float,
    *,
    seconds: float = WINDOW_S,
    folds: int = 5,
    random_state: int = 0,
) -> dict[str, float]:
    """Classifier two-sample test: can windows of ``real`` be told from windows of ``other``?

    Two classifiers on the windows standardised and reduced to 20 PCA dimensions (logistic
    regression; a random forest of 100 trees) are cross-validated with grouped folds (every
    window of a clip in the same fold, so a clip's windows are never recognised by their
    overlap) and scored by balanced accuracy (the two classes may have different numbers of
    windows); both are trained with the classes weighted equally, so that the larger set's
    share of the windows does not pull the score towards 0.5.

    Parameters
    ----------
    real, other : sequence of ndarray of shape (n_k, d)
        Normalised frame sequences at ``fps``.
    fps : float
    seconds : float
        Window length.
    folds : int
        At most this many folds (fewer if a side has fewer clips).
    random_state : int

    Returns
    -------
    dict
        ``accuracy`` (the higher of the two classifiers: the stronger test), ``logistic``,
        ``forest``, ``windows_real`` and ``windows_other``. 0.5 = indistinguishable.
    """
    with one_blas_thread():
        return _two_sample(real, other, fps, seconds, folds, random_state)


def _two_sample(
    real: Sequence[FloatArray],
    other: Sequence[FloatArray],
    fps: float,
    seconds: float,
    folds: int,
    random_state: int,
) -> dict[str, float]:
    """:func:`two_sample_accuracy` (with the BLAS threads already limited)."""
    from sklearn.model_selection import GroupKFold, cross_val_score

    xs: list[FloatArray] = []
    ys: list[NDArray[np.int64]] = []
    groups: list[NDArray[np.int64]] = []
    for label, seqs in ((0, real), (1, other)):
        for seq in seqs:
            w = windows(seq, fps, seconds)
            xs.append(w)
            ys.append(np.full(w.shape[0], label))
            groups.append(np.full(w.shape[0], len(groups)))
    x, y, g = np.concatenate(xs), np.concatenate(ys), np.concatenate(groups)
    n_real, n_other = int((y == 0).sum()), int((y == 1).sum())
    k = min(folds, len(real), len(other))
    out: dict[str, float] = {"windows_real": n_real, "windows_other": n_other}
    if k < 2 or n_real < k or n_other < k:
        out.update(accuracy=float("nan"), logistic=float("nan"), forest=float("nan"))
        return out
    # Groups are dealt to folds so that both classes are in every fold.
    order = np.concatenate(
        [np.unique(g[y == 0]), np.unique(g[y == 1])]
    )  # real clips first, then the others
    fold_of = {int(grp): i % k for i, grp in enumerate(order)}
    fold = np.array([fold_of[int(v)] for v in g])
    smallest_fit = len(y) - int(np.bincount(fold).max())
    n_components = max(1, min(20, smallest_fit - 1, x.shape[1]))
    for name, clf in _classifiers(random_state, n_components).items():
        scores = cross_val_score(
            clf, x, y, groups=fold, cv=GroupKFold(n_splits=k), scoring="balanced_accuracy"
        )
        out[name] = float(scores.mean())
    out["accuracy"] = max(out["logistic"], out["forest"])
    return out


def takes_vs_takes(
    takes: Sequence[FloatArray], fps: float, *, random_state: int = 0
) -> dict[str, float]:
    """:func:`two_sample_accuracy` of the first half of the takes against the second half."""
    half = len(takes) // 2
    return two_sample_accuracy(takes[:half], takes[half:], fps, random_state=random_state)
