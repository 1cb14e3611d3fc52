"""Noise families: the simulator as a space to sample from, and leave-one-family-out.

A *noise spec* picks one family on every axis (occlusion model, what inferred joints do, leg
swaps, dropouts, jitter, joint definitions, camera, timing). :func:`sample_spec` draws a spec
from weights over the families (weight 0 leaves a family out; :func:`leave_out`);
:func:`simulate_spec` simulates one capture with it. The *current* simulator is
:data:`CURRENT` (capsules, drift, legs kept, single dropouts, AR(1) jitter, mocap joints, level
camera, the clip's own rate), bit for bit the same as :func:`~worker.correction.simulator.simulate`
with its default configuration.

Every family's ``motivated_by`` says what in real data (or in the Kinect v1 literature) it
stands for; ``docs/correction.md`` has them as a table.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from mocap_common.progress import progress_bar
from motion import skeleton
from motion.clip import FloatArray
from worker.correction.errors import NoiseFamilyError
from worker.correction.frames import facing_yaw
from worker.correction.simulator import (
    Camera,
    SimulatedRecording,
    SimulatorConfig,
    clean_positions,
    simulate,
)

_I = skeleton.INDEX


@dataclass(frozen=True)
class NoiseFamily:
    """One option on one axis of the noise space."""

    name: str
    axis: str
    description: str
    motivated_by: str


FAMILY_LIST: tuple[NoiseFamily, ...] = (
    NoiseFamily("capsules", "occlusion", "rays from the lens against 22 body capsules",
                "Kinect v1 loses body parts behind others (MSR: hands, elbows inferred 3–16 %)"),
    NoiseFamily("silhouette", "occlusion",
                "a rendered depth image (discs along the capsules, dilated 2 px); hidden when "
                "the measured depth is in front of the joint by more than its thickness",
                "the sensor decides from a depth map, not rays: edges bleed, parallel limbs "
                "hide each other differently"),
    NoiseFamily("drift", "inferred", "a hidden joint drifts onto the occluder and the torso",
                "Kinect v1 folds hidden arms into the body (the thesis's Fig. 5.1)"),
    NoiseFamily("freeze", "inferred",
                "a hidden joint keeps its last seen offset from the root (carried with the body)",
                "UTKinect: a joint frozen (< 1 mm) while the root moves > 1 cm in 0.70 % of "
                "joint-steps, AnkleLeft 3.8 % (MSR 0.03 %); there the freeze is in camera space"),
    NoiseFamily("snap", "inferred", "a hidden joint jumps onto its parent joint",
                "not seen in MSR or UTKinect (a joint within 1 cm of its parent: ≤ 0.001 % of "
                "joint-frames); a stress family for guesses the sensor places elsewhere"),
    NoiseFamily("legs-kept", "legs", "no leg swap", "frontal captures"),
    NoiseFamily("leg-swap", "legs",
                "left and right knees, ankles and feet swapped in episodes while the body is "
                "turned more than 45° from the sensor (reported tracked)",
                "Kinect v1's habit on turning bodies (issue 14; it cannot tell front from "
                "back); crossed legs in the real recordings are counted by the real-data checks"),
    NoiseFamily("single-dropout", "dropout", "single joints not tracked in 5-frame episodes, "
                "whole frames lost in 15-frame episodes", "MSR: 4.7 % all-zero frames"),
    NoiseFamily("bursty-dropout", "dropout",
                "a bad-tracking state (10 % of the time, 1 s episodes) losing 15 % of joints",
                "MSR's zero frames sit in 3.5 % of the recordings: losses come in bursts"),
    NoiseFamily("limb-dropout", "dropout", "a whole forearm chain or lower leg lost at once",
                "UTKinect legs partly out of view; Kinect loses a limb, not a joint"),
    NoiseFamily("ar1-jitter", "jitter", "AR(1), ρ 0.5, depth-dependent (the base model)",
                "MSR ‖Δ²x‖ median 1.81 cm"),
    NoiseFamily("msr-jitter", "jitter", "the spectrum and still-joint std measured on MSR",
                "MSR Action3D, 567 recordings: residual std 0.35 / 0.36 / 0.40 cm (x/y/z)"),
    NoiseFamily("utkinect-jitter", "jitter", "the spectrum and std measured on UTKinect",
                "UTKinect s01–s05, 10 recordings: residual std 0.29 / 0.28 / 0.33 cm"),
    NoiseFamily("mocap-joints", "joints", "the optical skeleton's joint centres",
                "the base simulator"),
    NoiseFamily("kinect-offsets", "joints",
                "Kinect v1's joint-definition offsets, scaled by U(0.5, 1)",
                "MSR vs Bandai body-frame medians: HipCenter 12 cm behind the hips' midpoint, "
                "half hip width 17.2 against 9.5 cm (DEFINITION_OFFSETS_CM)"),
    NoiseFamily("level-camera", "camera", "the camera as given, level", "the base simulator"),
    NoiseFamily("tilted-camera", "camera",
                "distance ×U(0.8, 1.25), lens height U(0.5, 1.3) m, tilt U(−15°, 15°)",
                "UTKinect's camera is not level (its skeletons lean); Kinect's motor tilts ±27°"),
    NoiseFamily("source-rate", "timing", "the clip's own rate (30 fps for Bandai)",
                "Kinect v1's nominal 30 fps"),
    NoiseFamily("15fps", "timing", "every second row", "MSR Action3D is recorded at 15 fps"),
    NoiseFamily("irregular-rows", "timing",
                "rows dropped at random (kept with p 0.6, gaps ≤ 4 rows), real timestamps",
                "UTKinect rows step irregularly by 2–6 colour frames (56 % of steps off the "
                "median)"),
)  # fmt: skip
FAMILIES: dict[str, NoiseFamily] = {f.name: f for f in FAMILY_LIST}
AXES: dict[str, tuple[str, ...]] = {}
for _f in FAMILY_LIST:
    AXES[_f.axis] = (*AXES.get(_f.axis, ()), _f.name)
CURRENT: dict[str, str] = {axis: names[0] for axis, names in AXES.items()}
"""The current (base) simulator: the first family of every axis."""

SWAP_PAIRS: tuple[tuple[int, int], ...] = tuple(
    (_I[f"{p}Left"], _I[f"{p}Right"]) for p in ("Knee", "Ankle", "Foot")
)


def parse_weights(specs: Sequence[str]) -> dict[str, float]:
    """``--simulate`` values to weights over every family.

    ``current`` (the default when nothing is given) weighs the first family of each axis 1
    and the others 0; ``all`` weighs every family 1; ``NAME=W`` sets one family's weight
    (after the presets, in order). Unknown names are errors.

    Raises
    ------
    NoiseFamilyError
        An unknown family, a weight that is not a number ≥ 0, or an axis left with no weight.
    """
    weights = {name: float(name in CURRENT.values()) for name in FAMILIES}
    for spec in specs:
        if spec == "all":
            weights = dict.fromkeys(FAMILIES, 1.0)
        elif spec == "current":
            weights = {name: float(name in CURRENT.values()) for name in FAMILIES}
        else:
            name, eq, value = spec.partition("=")
            if name not in FAMILIES:
                raise NoiseFamilyError(
                    f"unknown noise family {name!r}; known: all, current, {', '.join(FAMILIES)}"
                )
            try:
                weight = float(value) if eq else 1.0
            except ValueError:
                weight = -1.0
            if not weight >= 0.0:
                raise NoiseFamilyError(f"{spec!r}: the weight must be a number ≥ 0")
            weights[name] = weight
    for axis, names in AXES.items():
        if sum(weights[n] for n in names) <= 0:
            raise NoiseFamilyError(f"every family of the {axis!r} axis has weight 0")
    return weights


def leave_out(family: str, weights: Mapping[str, float] | None = None) -> dict[str, float]:
    """Every family weighted 1 (or ``weights``), except ``family`` at 0."""
    if family not in FAMILIES:
        raise NoiseFamilyError(f"unknown noise family {family!r}")
    out = dict(weights) if weights is not None else dict.fromkeys(FAMILIES, 1.0)
    out[family] = 0.0
    return out


def sample_spec(
    rng: np.random.Generator, weights: Mapping[str, float], force: str | None = None
) -> dict[str, str]:
    """One family per axis, drawn with ``weights``; ``force`` fixes one family's axis."""
    spec: dict[str, str] = {}
    for axis, names in AXES.items():
        w = np.array([weights.get(n, 0.0) for n in names], dtype=np.float64)
        spec[axis] = names[int(rng.choice(len(names), p=w / w.sum()))] if w.sum() > 0 else names[0]
    if force is not None:
        if force not in FAMILIES:
            raise NoiseFamilyError(f"unknown noise family {force!r}")
        spec[FAMILIES[force].axis] = force
    return spec


def _leg_swaps(
    rng: np.random.Generator, truth: FloatArray, present: NDArray[np.bool_], fps: float
) -> NDArray[np.bool_]:
    """Frames with swapped legs: episodes (mean 0.4 s) while the body is turned > 45°."""
    from worker.correction.simulator import _markov

    root = truth[:, skeleton.ROOT]
    to_sensor = np.arctan2(-root[:, 0], -root[:, 2])
    facing = facing_yaw(truth)
    turned = np.abs(np.angle(np.exp(1j * (facing - to_sensor)))) > np.deg2rad(45.0)
    episodes = _markov(rng, (truth.shape[0], 1), np.array([0.5]), max(0.4 * fps, 2.0))[:, 0]
    legs = [j for pair in SWAP_PAIRS for j in pair]
    return np.asarray(turned & episodes & present[:, legs].all(axis=1), dtype=np.bool_)


def _tilt(points: FloatArray, degrees: float) -> FloatArray:
    """Rotate camera-space points about the lens's x axis (a camera tilted by ``degrees``)."""
    a = np.deg2rad(degrees)
    c, s = np.cos(a), np.sin(a)
    out = np.array(points, dtype=np.float64, copy=True)
    y, z = points[..., 1], points[..., 2]
    out[..., 1] = c * y - s * z
    out[..., 2] = s * y + c * z
    return out


def _irregular_rows(rng: np.random.Generator, n: int, keep: float = 0.6) -> NDArray[np.intp]:
    rows = [0]
    while True:
        step = 1
        while step < 4 and rng.random() > keep:
            step += 1
        if rows[-1] + step >= n:
            break
        rows.append(rows[-1] + step)
    return np.asarray(rows, dtype=np.intp)


def simulate_spec(
    clean_cm: FloatArray,
    *,
    fps: float,
    camera: Camera,
    spec: Mapping[str, str],
    seed: int = 0,
    name: str = "",
) -> SimulatedRecording:
    """Simulate one capture with a noise spec (one family per axis).

    Parameters
    ----------
    clean_cm : ndarray of shape (n_frames, 20, 3)
        As for :func:`~worker.correction.simulator.simulate`.
    fps : float
    camera : Camera
    spec : mapping
        Axis → family name (missing axes: :data:`CURRENT`).
    seed : int

    Returns
    -------
    SimulatedRecording
        With ``noise`` set to the full spec and ``swapped`` to the leg-swap frames.
    """
    full = {**CURRENT, **spec}
    for axis, family in full.items():
        if family not in AXES.get(axis, ()):
            raise NoiseFamilyError(f"{family!r} is not a family of the {axis!r} axis")
    extra = np.random.default_rng([seed, 14])
    if full["timing"] == "15fps":
        step = max(1, round(fps / 15.0))
        clean_cm, fps = clean_cm[::step], fps / step
    tilt = 0.0
    if full["camera"] == "tilted-camera":
        camera = replace(
            camera,
            distance_m=camera.distance_m * float(extra.uniform(0.8, 1.25)),
            height_m=float(extra.uniform(0.5, 1.3)),
        )
        tilt = float(extra.uniform(-15.0, 15.0))
    config = SimulatorConfig(
        occlusion_model=full["occlusion"],
        inferred_mode=full["inferred"],
        dropout_mode=full["dropout"].removesuffix("-dropout"),
        jitter_model=full["jitter"].removesuffix("-jitter"),
        definition_offsets=float(extra.uniform(0.5, 1.0))
        if full["joints"] == "kinect-offsets"
        else 0.0,
    )
    rec = simulate(clean_cm, fps=fps, camera=camera, config=config, seed=seed, name=name)
    kinect, tracking, truth = rec.kinect, rec.tracking, rec.truth
    swapped = np.zeros(rec.n_frames, dtype=bool)
    if full["legs"] == "leg-swap":
        swapped = _leg_swaps(extra, truth, tracking > 0, fps)
        kinect = kinect.copy()
        for left, right in SWAP_PAIRS:
            kinect[swapped, left], kinect[swapped, right] = (
                rec.kinect[swapped, right],
                rec.kinect[swapped, left],
            )
    if tilt:
        present = (tracking > 0)[..., None]
        kinect = np.where(present, _tilt(kinect, tilt), 0.0)
        truth = _tilt(truth, tilt)
    stamps = rec.timestamps
    occluded = rec.occluded
    if full["timing"] == "irregular-rows":
        rows = _irregular_rows(extra, rec.n_frames)
        kinect, tracking, truth = kinect[rows], tracking[rows], truth[rows]
        occluded, stamps, swapped = occluded[rows], stamps[rows], swapped[rows]
    return SimulatedRecording(
        kinect=np.asarray(kinect, dtype=np.float64),
        tracking=np.asarray(tracking, dtype=np.int8),
        truth=np.asarray(truth, dtype=np.float64),
        occluded=np.asarray(occluded, dtype=np.bool_),
        timestamps=np.asarray(stamps, dtype=np.float64),
        fps=float(fps),
        name=name,
        swapped=swapped,
        noise=full,
    )


def simulate_family_pairs(
    clips: Sequence[Path],
    cameras: Sequence[Camera],
    *,
    weights: Mapping[str, float],
    force: str | None = None,
    seed: int = 0,
    progress: bool = False,
) -> list[SimulatedRecording]:
    """Every clip through every camera, each capture with a spec drawn from ``weights``.

    Seeds are those of :func:`~worker.correction.training.simulate_pairs` (so with
    :data:`CURRENT` weights the pairs are the same); the spec is drawn from its own stream.
    """
    rng = np.random.default_rng([seed, 1414])
    out: list[SimulatedRecording] = []
    for i, clip in enumerate(progress_bar(clips, "simulating noise families", enabled=progress)):
        clean, fps = clean_positions(clip)
        for k, camera in enumerate(cameras):
            spec = sample_spec(rng, weights, force)
            out.append(
                simulate_spec(
                    clean,
                    fps=fps,
                    camera=camera,
                    spec=spec,
                    seed=seed + 1000 * i + k,
                    name=f"{Path(clip).stem}@{camera.label()}",
                )
            )
    return out


__all__ = [
    "AXES",
    "CURRENT",
    "FAMILIES",
    "FAMILY_LIST",
    "SWAP_PAIRS",
    "NoiseFamily",
    "leave_out",
    "parse_weights",
    "sample_spec",
    "simulate_family_pairs",
    "simulate_spec",
]
