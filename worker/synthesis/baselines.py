"""Baselines of the synthesis evaluation: Perlin noise on a training clip's joint angles (thesis
§4.5.3, after Perlin 1985/2002) and the training clips themselves (used as they are).

Perlin parameters (the thesis gives none): independent 1-D gradient noise per rotation channel of
every non-root joint, 3 octaves from 1 Hz (1, 2, 4 Hz, persistence 0.5), peak amplitude 5°.
"""

from __future__ import annotations

import numpy as np

from motion.clip import BvhClip, FloatArray

PERLIN_AMPLITUDE_DEG = 5.0
PERLIN_BASE_HZ = 1.0
PERLIN_OCTAVES = 3
PERLIN_PERSISTENCE = 0.5


def perlin_1d(x: FloatArray, rng: np.random.Generator) -> FloatArray:
    """Classic 1-D gradient noise at positions ``x`` (≥ 0), values in about [−0.5, 0.5]."""
    cells = int(np.floor(x.max())) + 2
    grad = rng.uniform(-1.0, 1.0, cells)
    i = np.floor(x).astype(np.int64)
    f = x - i
    fade = f * f * f * (f * (f * 6.0 - 15.0) + 10.0)
    a = grad[i] * f
    b = grad[i + 1] * (f - 1.0)
    out: FloatArray = a + fade * (b - a)
    return out


def fractal_noise(
    t: FloatArray,
    rng: np.random.Generator,
    *,
    base_hz: float = PERLIN_BASE_HZ,
    octaves: int = PERLIN_OCTAVES,
    persistence: float = PERLIN_PERSISTENCE,
) -> FloatArray:
    """Sum of Perlin octaves at times ``t`` (seconds), normalised to a peak of about 1."""
    total = np.zeros_like(t)
    norm = 0.0
    for k in range(octaves):
        amp = persistence**k
        total += amp * perlin_1d(t * base_hz * 2**k + rng.uniform(0, 100), rng)
        norm += amp
    out: FloatArray = total / (0.5 * norm)
    return out


def perlin_variant(
    clip: BvhClip, rng: np.random.Generator, *, amplitude_deg: float = PERLIN_AMPLITUDE_DEG
) -> BvhClip:
    """``clip`` with Perlin noise added to every rotation channel of every non-root joint."""
    values = clip.values.copy()
    t: FloatArray = np.arange(clip.n_frames, dtype=np.float64) * clip.frame_time
    for joint, cols in zip(clip.joints, clip.channel_slices(), strict=True):
        if joint.parent < 0:
            continue
        for k, name in enumerate(joint.channels):
            if name.endswith("rotation"):
                values[:, cols.start + k] += amplitude_deg * fractal_noise(t, rng)
    return BvhClip(joints=clip.joints, values=values, frame_time=clip.frame_time)
