"""TSR slices and pyramid descriptors against a dense brute-force reading of SPEC §1.3–1.5."""

from __future__ import annotations

import numpy as np
import pytest

from indexer.errors import TooShortError
from indexer.pyramid import (
    DescriptorMatrix,
    encoded_frames,
    histogram_intersection,
    key_space,
    pyramid_descriptor,
    tsr_frames,
)

Q, M = 6, 2


def _codes(n_frames: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    idx = np.stack([rng.choice(Q, size=M, replace=False) for _ in range(n_frames)]).astype(np.int32)
    return idx, rng.normal(size=(n_frames, M))


def _dense(idx: np.ndarray, coef: np.ndarray, sigma: int, levels: int, norm: str) -> list:
    """Cubes as dense arrays: [level][segment] → q×q max of |x_i x_jᵀ|, normalised, weighted."""
    n = idx.shape[0]
    x = np.zeros((n, Q))
    for f in range(n):
        x[f, idx[f]] = coef[f]
    first, second = tsr_frames(n, sigma)
    slices = [np.abs(np.outer(x[i], x[j])) for i, j in zip(first, second, strict=True)]
    out = []
    for level in range(levels):
        segs = np.array_split(np.arange(len(slices)), 2**level)
        bounds = (np.arange(2**level + 1) * len(slices)) // 2**level
        segs = [np.arange(bounds[g], bounds[g + 1]) for g in range(2**level)]
        cubes = [
            np.max([slices[k] for k in s], axis=0) if s.size else np.zeros((Q, Q)) for s in segs
        ]
        if norm == "level":
            total = sum(c.sum() for c in cubes)
            cubes = [c / total for c in cubes]
        elif norm == "cube":
            edges = (np.arange(level + 2) * Q) // (level + 1)
            normed = []
            for c in cubes:
                c = c.copy()
                for a in range(level + 1):
                    for b in range(level + 1):
                        block = c[edges[a] : edges[a + 1], edges[b] : edges[b + 1]]
                        if block.sum() > 0:
                            block /= block.sum()
                normed.append(c)
            cubes = normed
        out.append([c * 2.0**-level for c in cubes])
    return out


def _dense_kernel(a: list, b: list) -> float:
    return float(
        sum(
            np.minimum(x, y).sum()
            for la, lb in zip(a, b, strict=True)
            for x, y in zip(la, lb, strict=True)
        )
    )


def test_tsr_frames_follow_the_spec() -> None:
    first, second = tsr_frames(30, 7)
    assert first.tolist() == [0, 7, 14, 21, 28]
    assert second.tolist() == [7, 14, 21, 28, 29]
    assert encoded_frames(30, 7).tolist() == [0, 7, 14, 21, 28, 29]
    assert tsr_frames(2, 7)[0].tolist() == [0] and tsr_frames(2, 7)[1].tolist() == [1]
    with pytest.raises(TooShortError):
        tsr_frames(1, 7)


@pytest.mark.parametrize("norm", ["none", "level", "cube"])
@pytest.mark.parametrize("levels", [1, 3])
def test_the_sparse_kernel_equals_the_dense_definition(norm: str, levels: int) -> None:
    sigma = 3
    descs, dense = [], []
    for seed, n in ((0, 25), (1, 17), (2, 40)):
        idx, coef = _codes(n, seed)
        rows = np.arange(n)
        descs.append(
            pyramid_descriptor(
                idx, coef, rows, n, n_atoms=Q, sigma=sigma, n_levels=levels, normalisation=norm
            )
        )  # type: ignore[arg-type]
        dense.append(_dense(idx, coef, sigma, levels, norm))
    for a in range(3):
        for b in range(3):
            assert histogram_intersection(descs[a], descs[b]) == pytest.approx(
                _dense_kernel(dense[a], dense[b]), rel=1e-5
            )
    matrix = DescriptorMatrix(descs, key_space(Q, levels))
    np.testing.assert_allclose(
        matrix.kernel(descs[0]), [histogram_intersection(descs[0], d) for d in descs], rtol=1e-5
    )
    assert descs[0].mass == pytest.approx(histogram_intersection(descs[0], descs[0]), rel=1e-6)


def test_level_normalisation_gives_every_clip_the_same_mass() -> None:
    masses = []
    for seed, n in ((3, 12), (4, 90)):
        idx, coef = _codes(n, seed)
        d = pyramid_descriptor(idx, coef, np.arange(n), n, n_atoms=Q, sigma=2, n_levels=3)
        masses.append(d.mass)
    np.testing.assert_allclose(masses, 1 + 0.5 + 0.25, rtol=1e-5)


def test_only_encoded_frames_are_needed() -> None:
    n, sigma = 33, 4
    idx, coef = _codes(n, 5)
    full = pyramid_descriptor(idx, coef, np.arange(n), n, n_atoms=Q, sigma=sigma)
    rows = encoded_frames(n, sigma)
    part = pyramid_descriptor(idx[rows], coef[rows], rows, n, n_atoms=Q, sigma=sigma)
    np.testing.assert_array_equal(full.keys, part.keys)
    np.testing.assert_array_equal(full.values, part.values)


def test_normalised_kernel_of_a_clip_with_itself_is_one() -> None:
    idx, coef = _codes(20, 6)
    d = pyramid_descriptor(idx, coef, np.arange(20), 20, n_atoms=Q, sigma=3, normalisation="none")
    matrix = DescriptorMatrix([d], key_space(Q, 3))
    assert matrix.normalised_kernel(d)[0] == pytest.approx(1.0, rel=1e-6)
