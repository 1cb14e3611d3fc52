"""Jitter with the spectrum measured on real Kinect v1 recordings (MSR Action3D, UTKinect).

Measurement (``measure_jitter``, run once on ``../shared/data``; the figures are constants here,
no data is copied): each run of complete frames is smoothed with a Savitzky-Golay filter (7
rows, order 2); the residual is the measurable part of the jitter (slower noise cannot be told
from motion). Its standard deviation per axis is taken on *still* joint-frames (smoothed speed
< 10 cm/s) and its power spectrum over every joint-frame, in 8 equal bands of normalised
frequency (0 to the recording's Nyquist), per row rather than per second (MSR's rows are ~15 fps,
UTKinect's are irregular, median 7.5 fps).

Generation (:func:`spectral_jitter`): white noise is shaped in the frequency domain by the
measured band powers divided by the Savitzky-Golay residual's own response (so that measuring the
generated noise the same way gives back the measured spectrum; the lowest band, where that
response is near 0, takes the next band's level), then scaled so that the residual's standard
deviation matches the measured one per axis. Half the variance is common to the whole body
(the skeleton shakes as a whole, as the AR(1) model of the base simulator assumes too).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from motion.clip import FloatArray

SG_WINDOW = 7
SG_ORDER = 2


@dataclass(frozen=True)
class JitterSpectrum:
    """A measured jitter: residual std per axis (cm) and band powers (8 bands, sum 1)."""

    name: str
    std_cm: tuple[float, float, float]
    bands: tuple[float, ...]
    joint_frames: int


MSR_JITTER = JitterSpectrum(
    "msr-action3d",
    std_cm=(0.348, 0.356, 0.397),
    bands=(0.0011, 0.0152, 0.0714, 0.1785, 0.2653, 0.2413, 0.152, 0.0751),
    joint_frames=152_549,
)
"""567 recordings; std on 152,549 still joint-frames, bands on 376,780 joint-frames."""
UTKINECT_JITTER = JitterSpectrum(
    "utkinect-action3d",
    std_cm=(0.289, 0.281, 0.325),
    bands=(0.0003, 0.0115, 0.0662, 0.1618, 0.2463, 0.2617, 0.1662, 0.086),
    joint_frames=57_523,
)
"""The 10 continuous recordings; std on 57,523 still joint-frames, bands on 143,240."""


def _sg_residual_response(n_freq: int) -> FloatArray:
    """|1 − H(f)|² of the Savitzky-Golay smoother at ``n_freq`` normalised frequencies."""
    from scipy.signal import freqz, savgol_coeffs

    coeffs = savgol_coeffs(SG_WINDOW, SG_ORDER)
    _, h = freqz(coeffs, worN=n_freq)
    # The filter is centred (symmetric), so |H| is what matters.
    return np.asarray(np.abs(1.0 - np.abs(h)) ** 2, dtype=np.float64)


def _shape(spectrum: JitterSpectrum, n_freq: int) -> FloatArray:
    """Amplitude per rfft bin (n_freq,) of the generating noise."""
    bands = np.asarray(spectrum.bands, dtype=np.float64)
    band_of = np.minimum((np.linspace(0.0, 1.0, n_freq) * len(bands)).astype(int), len(bands) - 1)
    band_response = np.array(
        [_sg_residual_response(64)[np.minimum((np.linspace(0, 1, 64) * 8).astype(int), 7) == b]
         .mean() for b in range(len(bands))]
    )  # fmt: skip
    power = bands / np.maximum(band_response, 1e-9)
    power[0] = power[1]
    return np.asarray(np.sqrt(power[band_of]), dtype=np.float64)


def sg_residual(x: FloatArray) -> FloatArray:
    """``x`` minus its Savitzky-Golay smoothing along axis 0 (the measured jitter part)."""
    from scipy.signal import savgol_filter

    return np.asarray(x - savgol_filter(x, SG_WINDOW, SG_ORDER, axis=0), dtype=np.float64)


def spectral_jitter(
    rng: np.random.Generator,
    n_frames: int,
    n_joints: int,
    spectrum: JitterSpectrum,
    *,
    common_share: float = 0.5,
) -> FloatArray:
    """Jitter (cm) of shape (n_frames, n_joints, 3) with the measured spectrum and residual std.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_frames, n_joints : int
    spectrum : JitterSpectrum
    common_share : float
        Share of the variance common to all joints.
    """
    n = max(n_frames, SG_WINDOW + 1)
    n_freq = n // 2 + 1
    amp = _shape(spectrum, n_freq)
    white = rng.standard_normal((n, n_joints + 1, 3))
    shaped = np.fft.irfft(np.fft.rfft(white, axis=0) * amp[:, None, None], n=n, axis=0)
    shaped /= np.maximum(sg_residual(shaped).std(axis=0, keepdims=True), 1e-12)
    mix = np.sqrt(common_share) * shaped[:, :1] + np.sqrt(1.0 - common_share) * shaped[:, 1:]
    out = mix * np.asarray(spectrum.std_cm)[None, None, :]
    return np.asarray(out[:n_frames], dtype=np.float64)


def measure_jitter(
    positions_cm: Sequence[FloatArray], still_cm_s: float = 10.0, fps: Sequence[float] = ()
) -> JitterSpectrum:
    """Measure a :class:`JitterSpectrum` from runs of complete frames.

    Parameters
    ----------
    positions_cm : sequence of ndarray of shape (n_frames, 20, 3)
        Runs of frames with every joint present, cm.
    still_cm_s : float
        Smoothed speed under which a joint-frame counts as still (for the std).
    fps : sequence of float
        The runs' frame rates (default 15 fps for each).
    """
    residuals, powers, frames = [], np.zeros(8), 0
    for i, x in enumerate(positions_cm):
        if x.shape[0] < 2 * SG_WINDOW:
            continue
        rate = fps[i] if i < len(fps) else 15.0
        e = sg_residual(x)
        smooth = x - e
        speed = np.linalg.norm(np.gradient(smooth, axis=0), axis=-1) * rate
        residuals.append(e[speed < still_cm_s])
        flat = e[3:-3].reshape(e.shape[0] - 6, -1)
        spec = np.abs(np.fft.rfft(flat - flat.mean(axis=0), axis=0)) ** 2
        band = np.minimum((np.linspace(0, 1, spec.shape[0]) * 8).astype(int), 7)
        powers += np.array([spec[band == b].mean() if (band == b).any() else 0.0 for b in range(8)])
        frames += flat.size // 3
    still = np.concatenate(residuals) if residuals else np.zeros((0, 3))
    std = still.std(axis=0) if still.size else np.zeros(3)
    bands = powers / max(powers.sum(), 1e-12)
    return JitterSpectrum(
        "measured",
        std_cm=(float(std[0]), float(std[1]), float(std[2])),
        bands=tuple(float(b) for b in bands),
        joint_frames=int(still.shape[0]),
    )
