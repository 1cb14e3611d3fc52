"""Temporal Sparse Representation and Spatial Temporal Pyramid Matching (SPEC §1.3–1.5).

A clip's TSR is the stack of slices ``s_k = x_i x_jᵀ`` (q × q) of sparse codes σ frames apart.
Its pyramid descriptor, at level l = 0 … L−1, splits the slices into 2^l contiguous segments and
the q × q plane into (l+1)² blocks; each cube keeps the element-wise max of |s_k| over its
segment. The STPM kernel is Σ_l 2^{−l} Σ_h HI(Z_lh, Z'_lh), HI the histogram intersection.

Descriptors are sparse: one sorted key per non-zero cube entry,
``key = (2^l − 1 + segment) · q² + a · q + b``, and values that already carry the level weight
2^{−l}, so the kernel is a plain histogram intersection of two key/value lists.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy import sparse

from indexer.errors import TooShortError

Normalisation = Literal["none", "level", "cube"]
NORMALISATIONS: tuple[Normalisation, ...] = ("none", "level", "cube")
IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Descriptor:
    """A sparse pyramid descriptor.

    Attributes
    ----------
    keys : ndarray of shape (nnz,) of int64, sorted, unique
    values : ndarray of shape (nnz,) of float32, weighted by 2^{−l}, non-negative
    n_slices : int
    """

    keys: IntArray
    values: NDArray[np.float32]
    n_slices: int

    @property
    def mass(self) -> float:
        """K(Z, Z): the kernel of the descriptor with itself (its weighted L1 norm)."""
        return float(self.values.sum(dtype=np.float64))


def tsr_frames(n_frames: int, sigma: int) -> tuple[IntArray, IntArray]:
    """Frame pairs (i_k, j_k) of the TSR slices, 0-based.

    i_k = 0, σ, 2σ, … while i_k < n_frames − 1; j_k = min(i_k + σ, n_frames − 1).
    """
    if n_frames < 2:
        raise TooShortError(f"a TSR needs at least 2 frames, the motion has {n_frames}")
    if sigma < 1:
        raise ValueError(f"sigma must be at least one frame, not {sigma}")
    first = np.arange(0, n_frames - 1, sigma, dtype=np.int64)
    return first, np.minimum(first + sigma, n_frames - 1)


def encoded_frames(n_frames: int, sigma: int) -> IntArray:
    """The only frames whose codes a TSR needs: every σ-th frame and the last."""
    first, second = tsr_frames(n_frames, sigma)
    return np.unique(np.concatenate([first, second]))


def _slice_entries(
    idx_a: NDArray[np.int32],
    coef_a: FloatArray,
    idx_b: NDArray[np.int32],
    coef_b: FloatArray,
    n_atoms: int,
) -> tuple[IntArray, FloatArray]:
    """Keys a·q + b and |x_a x_b| of one slice's non-zeros."""
    ok_a, ok_b = idx_a >= 0, idx_b >= 0
    a, va = idx_a[ok_a].astype(np.int64), np.abs(coef_a[ok_a])
    b, vb = idx_b[ok_b].astype(np.int64), np.abs(coef_b[ok_b])
    keys = (a[:, None] * n_atoms + b[None, :]).ravel()
    return keys, np.outer(va, vb).ravel()


def _group_max(keys: IntArray, values: FloatArray) -> tuple[IntArray, FloatArray]:
    if keys.size == 0:
        return keys, values
    order = np.argsort(keys, kind="stable")
    keys, values = keys[order], values[order]
    starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
    return keys[starts], np.maximum.reduceat(values, starts)


def _segment_bounds(n_slices: int, n_segments: int) -> IntArray:
    return (np.arange(n_segments + 1) * n_slices) // n_segments


def _block_of(keys: IntArray, n_atoms: int, n_blocks: int) -> IntArray:
    """Block index h of plane entries a·q + b, with (l+1) contiguous atom ranges per axis."""
    a, b = keys // n_atoms, keys % n_atoms
    return (a * n_blocks // n_atoms) * n_blocks + (b * n_blocks // n_atoms)


def _normalise_by(groups: IntArray, values: FloatArray) -> FloatArray:
    sums = np.bincount(groups, weights=values)
    out: FloatArray = values / np.where(sums[groups] > 0, sums[groups], 1.0)
    return out


def pyramid_descriptor(
    indices: NDArray[np.int32],
    coefs: FloatArray,
    frame_of_row: IntArray,
    n_frames: int,
    *,
    n_atoms: int,
    sigma: int,
    n_levels: int = 3,
    normalisation: Normalisation = "level",
) -> Descriptor:
    """The pyramid descriptor of one clip from the sparse codes of its encoded frames.

    Parameters
    ----------
    indices, coefs : ndarray of shape (n_encoded, m)
        Atom indices (−1 unused) and coefficients of the frames listed in ``frame_of_row``.
    frame_of_row : ndarray of shape (n_encoded,)
        The clip frame each row codes; must include :func:`encoded_frames`.
    n_frames : int
        Frames of the clip.
    n_atoms : int
        q.
    sigma : int
        Gap between the two frames of a slice, in frames.
    n_levels : int
        L (levels 0 … L−1); 1 means no pyramid.
    normalisation : {"none", "level", "cube"}
        L1-normalise nothing, each level, or each cube (segment × block) before weighting.
    """
    if normalisation not in NORMALISATIONS:
        raise ValueError(f"normalisation must be one of {NORMALISATIONS}, not {normalisation!r}")
    row_of = {int(f): r for r, f in enumerate(frame_of_row)}
    first, second = tsr_frames(n_frames, sigma)
    n_slices = first.size
    finest = 2 ** (n_levels - 1)
    bounds = _segment_bounds(n_slices, finest)
    plane = n_atoms * n_atoms
    # Cubes of the finest level, then each coarser level as the max over the finer segments.
    seg_keys: list[IntArray] = []
    seg_vals: list[FloatArray] = []
    for g in range(finest):
        parts = [
            _slice_entries(
                indices[row_of[int(i)]],
                coefs[row_of[int(i)]],
                indices[row_of[int(j)]],
                coefs[row_of[int(j)]],
                n_atoms,
            )
            for i, j in zip(
                first[bounds[g] : bounds[g + 1]], second[bounds[g] : bounds[g + 1]], strict=True
            )
        ]
        keys = np.concatenate([p[0] for p in parts]) if parts else np.zeros(0, np.int64)
        vals = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0)
        k, v = _group_max(keys, vals)
        seg_keys.append(k)
        seg_vals.append(v)
    out_keys: list[IntArray] = []
    out_vals: list[FloatArray] = []
    for level in range(n_levels - 1, -1, -1):
        n_seg = 2**level
        if level < n_levels - 1:
            merged_k, merged_v = [], []
            for g in range(n_seg):
                k, v = _group_max(
                    np.concatenate(seg_keys[2 * g : 2 * g + 2]),
                    np.concatenate(seg_vals[2 * g : 2 * g + 2]),
                )
                merged_k.append(k)
                merged_v.append(v)
            seg_keys, seg_vals = merged_k, merged_v
        level_keys = np.concatenate([k + (n_seg - 1 + g) * plane for g, k in enumerate(seg_keys)])
        level_vals = np.concatenate(seg_vals)
        if normalisation == "level":
            total = level_vals.sum()
            level_vals = level_vals / total if total > 0 else level_vals
        elif normalisation == "cube":
            segment = level_keys // plane
            block = _block_of(level_keys % plane, n_atoms, level + 1)
            level_vals = _normalise_by(
                segment * (level + 1) ** 2 + block - (n_seg - 1) * (level + 1) ** 2, level_vals
            )
        out_keys.append(level_keys)
        out_vals.append(level_vals * 2.0**-level)
    keys = np.concatenate(out_keys[::-1])
    vals = np.concatenate(out_vals[::-1])
    order = np.argsort(keys, kind="stable")
    return Descriptor(keys=keys[order], values=vals[order].astype(np.float32), n_slices=n_slices)


def key_space(n_atoms: int, n_levels: int) -> int:
    """Number of possible keys: (2^L − 1) segments × q²."""
    return int((2**n_levels - 1) * n_atoms * n_atoms)


def histogram_intersection(a: Descriptor, b: Descriptor) -> float:
    """STPM kernel K(a, b) = Σ min over common keys (level weights are in the values)."""
    common, ia, ib = np.intersect1d(a.keys, b.keys, assume_unique=True, return_indices=True)
    if common.size == 0:
        return 0.0
    return float(np.minimum(a.values[ia], b.values[ib]).sum(dtype=np.float64))


class DescriptorMatrix:
    """Many descriptors as one sparse matrix, for exact kernels of a query against all of them.

    Parameters
    ----------
    descriptors : list of Descriptor
    n_columns : int
        The key space (:func:`key_space`).
    """

    def __init__(self, descriptors: list[Descriptor], n_columns: int) -> None:
        rows = np.repeat(np.arange(len(descriptors)), [d.keys.size for d in descriptors])
        cols = np.concatenate([d.keys for d in descriptors]) if descriptors else np.zeros(0)
        vals = np.concatenate([d.values for d in descriptors]) if descriptors else np.zeros(0)
        self.matrix = sparse.csc_matrix(
            (vals.astype(np.float32), (rows, cols.astype(np.int64))),
            shape=(len(descriptors), n_columns),
        )
        self.masses = np.array([d.mass for d in descriptors], dtype=np.float64)

    def __len__(self) -> int:
        return int(self.matrix.shape[0])

    def kernel(self, query: Descriptor) -> FloatArray:
        """K(query, row) for every row, shape (n_rows,)."""
        sub = self.matrix[:, query.keys]
        counts = np.diff(sub.indptr)
        q_vals = np.repeat(query.values, counts)
        contrib = np.minimum(sub.data, q_vals)
        return np.bincount(sub.indices, weights=contrib, minlength=len(self)).astype(np.float64)

    def normalised_kernel(self, query: Descriptor) -> FloatArray:
        """K / √(K(q, q) K(row, row)): insensitive to how much motion a clip holds."""
        denom = np.sqrt(np.maximum(query.mass * self.masses, 1e-30))
        out: FloatArray = self.kernel(query) / denom
        return out
