"""``mocap bench correction``: throughput and per-frame latency of one stream on one core."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mocap_common.threads import one_blas_thread
from worker.correction.corrector import CorrectorSettings
from worker.correction.frames import missing_mask
from worker.correction.model import CorrectionModel
from worker.correction.simulator import Camera, simulate


def sample_stream(n_frames: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A simulated Kinect stream of ``n_frames`` from generated sample motions (no real data)."""
    from motion.mapping import map_to_common
    from motion.normalise import normalise
    from motion.pipeline import to_points
    from motion.sample_data import CLASSES, generate_clip

    rng = np.random.default_rng(seed)
    parts, states = [], []
    total = 0
    k = 0
    while total < n_frames:
        clip = generate_clip(CLASSES[k % len(CLASSES)], rng)
        norm = normalise(map_to_common(to_points(clip)), mode="clip")
        world = norm.world_positions.copy()
        world[..., 1] -= world[..., 1].min()
        sim = simulate(world, fps=clip.fps, camera=Camera(), seed=seed + k)
        parts.append(sim.kinect)
        states.append(sim.tracking)
        total += sim.n_frames
        k += 1
    pos = np.concatenate(parts)[:n_frames]
    trk = np.concatenate(states)[:n_frames]
    return pos, trk, np.arange(n_frames) / 30.0


def _pass_through(pos: np.ndarray, trk: np.ndarray, stamps: np.ndarray) -> None:
    """The baseline: what the stream does without a model (copy, mark missing joints)."""
    for t in range(pos.shape[0]):
        frame = np.asarray(pos[t], dtype=np.float64)
        missing_mask(frame[None], trk[t][None])
        np.nan_to_num(frame)


def _time_stream(
    step: Callable[[int], object], frames: int, repeats: int
) -> tuple[float, float, float]:
    """Median frames/s, p50 and p99 per-frame latency (ms) over ``repeats`` passes."""
    rates, p50, p99 = [], [], []
    for _ in range(repeats):
        lat = np.empty(frames)
        start = time.perf_counter()
        for t in range(frames):
            t0 = time.perf_counter()
            step(t)
            lat[t] = time.perf_counter() - t0
        elapsed = time.perf_counter() - start
        rates.append(frames / elapsed)
        p50.append(float(np.percentile(lat, 50)) * 1e3)
        p99.append(float(np.percentile(lat, 99)) * 1e3)
    return float(np.median(rates)), float(np.median(p50)), float(np.median(p99))


def bench_correction(
    model_path: Path,
    *,
    frames: int = 3000,
    repeats: int = 5,
    settings: CorrectorSettings | None = None,
) -> dict[str, Any]:
    """Frames/s and p50/p99 per-frame latency of ``correct_frame`` (medians over ``repeats``).

    One stream in one Python thread, with BLAS/OpenMP pools limited to one thread
    (``mocap_common.threads.one_blas_thread``), so the figures are for one core. Baselines measured
    in the same process: the raw pass-through (no model) and the GP prediction alone.
    """
    from worker.correction.frames import features, retarget, sensor_direction, to_body

    model = CorrectionModel.load(model_path)
    pos, trk, stamps = sample_stream(frames)
    load_before = os.getloadavg()
    with one_blas_thread():
        corrector = model.corrector(settings=settings)
        for t in range(min(50, frames)):  # warm-up (numba kernels, caches)
            corrector.correct_frame(pos[t], trk[t], stamps[t])
        corrector.reset()

        def correct(t: int) -> None:
            if t == 0:
                corrector.reset()
            corrector.correct_frame(pos[t], trk[t], stamps[t])

        fps, p50, p99 = _time_stream(correct, frames, repeats)

        body, yaw, root = to_body(np.nan_to_num(pos[:1]) * 100.0)
        x = features(retarget(body), trk[:1], sensor_direction(yaw, root))

        def predict(t: int) -> None:
            model.prior.predict(x)

        gp_fps, gp_p50, gp_p99 = _time_stream(predict, frames, repeats)
        start = time.perf_counter()
        for _ in range(repeats):
            _pass_through(pos, trk, stamps)
        raw_fps = frames * repeats / (time.perf_counter() - start)
    load_after = os.getloadavg()
    return {
        "frames": frames,
        "repeats": repeats,
        "cores": os.cpu_count(),
        "threads": "one stream, one Python thread; BLAS/OpenMP limited to 1 (threadpoolctl)",
        "load_average": {
            "before": [round(v, 2) for v in load_before],
            "after": [round(v, 2) for v in load_after],
        },
        "frames_per_s": round(fps, 1),
        "latency_ms": {"p50": round(p50, 4), "p99": round(p99, 4)},
        "baselines": {
            "pass_through_frames_per_s": round(raw_fps, 1),
            "gp_predict_only": {
                "frames_per_s": round(gp_fps, 1),
                "latency_ms": {"p50": round(gp_p50, 4), "p99": round(gp_p99, 4)},
            },
            "thesis_frames_per_s": 22,
        },
        "ratio_to_thesis": round(fps / 22.0, 1),
        "n_inducing": int(model.prior.n_inducing),
        "unswap_legs": bool(corrector.settings.unswap_legs),
        "targets": {"frames_per_s_ge_1000": fps >= 1000, "p99_le_2ms": p99 <= 2.0},
    }
