"""The synthesis model of thesis §4.2–4.4: an SLFM per joint and time slice, sampled frame by frame.

Units. Every modelled joint is a unit with three outputs (its SCF); the root is two units, its pose
``(height, tilt)`` (four outputs) and its motion ``(dx, dz, dyaw)`` (three outputs). A joint's
parent set is ``J_p = A ∪ {j}`` (its ancestors in its own partition and itself); for the root,
``J_p`` is the root. With ``F(t)`` the frame vector (:meth:`FrameData.frame_vectors`), eq. 4.2 is

- frame 1: ``P(j | SCF of A at 1)``; a unit without ancestors is drawn from the mean and standard
  deviation of the (aligned) first training frames;
- frame 2: ``P(j | SCF of J_p at 1)``;
- frame 3: ``P(j | SCF of J_p at 2 and 1, velocity of J_p at 2)``;
- later: ``P(j | SCF and velocity of J_p at t−1 and t−2)``; with ``couple_root`` (default) a joint
  also sees the root's pose and motion at t−1, and the root sees the SCF of the five partition
  roots at t−1 (without it the five partitions and the root are independent chains and the legs
  drift out of phase). The root units also see the heading at t−1 relative to the start, so a
  small bias of dyaw does not integrate into a turn.

Sampling evaluates, frame after frame, every ``t > 3`` SLFM's function and adds output noise
scaled by ``noise_scale``, correlated in time over ``noise_frames`` (σ, frames). The function
is the posterior mean (``function_scale=0``, default) or, per variant, a draw of the whitened
inducing values from their posterior scaled towards the mean (``function_scale`` in (0, 1]):
with 1, each frame's draw has the model's full predictive distribution and a variant keeps one
consistent "style". The loop is compiled with numba.

Gait-phase clock: the t > 3 conditionals also see ``(cos φ, sin φ, tempo)`` of a linear phase
fitted to each training clip's dominant cycle (:func:`gait_phase`); when sampling, the clock runs
at a tempo drawn within the training range, an exogenous driver that keeps the step cycle from
decaying towards the mean pose. With ``phase_anchor`` > 0 the ``t > 3`` mean functions of the
joints and the root's pose are also pulled, by that share per frame, towards the takes' mean cycle
at the clock's phase (a Fourier series of the phase fitted by least squares at ``fit``), while
the draw's running coherence with that cycle is below ``phase_anchor_level``, so a free-running
draw does not settle below the takes' amplitude (docs/synthesis.md, issue 16).

Acceptance test (label-free, from the training clips' own statistics): the mean horizontal root
speed over every 1-s window (step 0.5 s) of a sampled variant must lie within the range of the
training clips' 1-s window speeds widened by ``accept_margin`` (10 %) on either side, and its mean
speed over the whole variant within the range of the clips' mean speeds widened by
``accept_pace_margin`` (3 %); a variant
outside it is discarded and drawn again from the same generator, at most ``accept_retries``
times (then the draw closest to the range is kept). It catches the "damped gait" variants whose
pace decays towards a walk (see docs/synthesis.md). With ``accept_amplitude_margin`` ≥ 0 (default
off) a whole variant also needs the takes' pose amplitude (``amplitude_range_``), less the margin.
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numba
import numpy as np
from scipy.spatial.transform import Rotation

from mocap_common.estimator import Estimator
from mocap_common.model_io import load_bundle, save_bundle
from mocap_common.threads import one_blas_thread
from motion.clip import BvhClip, FloatArray
from worker.synthesis.errors import ModelFileError
from worker.synthesis.footcontact import clean_foot_contacts, world_transforms
from worker.synthesis.representation import (
    FrameData,
    IntArray,
    Motion,
    Structure,
    build_structure,
    compact_clip,
    expmap_matrix,
    fk_frame,
    one_skeleton,
    represent,
    to_clip,
    yaw_matrix,
)
from worker.synthesis.slfm import SLFM

log = logging.getLogger(__name__)
MODEL_FORMAT = "mocap-synthesis-slfm"
MODEL_VERSION = 3
Progress = Callable[[str, float], None]
"""``progress(stage, fraction)`` callback."""


@dataclass
class UnitSpec:
    """Which slots of F(t) a unit writes and reads (indices into the frame vector)."""

    name: str
    out: IntArray
    own: IntArray
    anc: IntArray
    vel: IntArray
    couple: IntArray
    heading: IntArray
    phase: IntArray

    def inputs(
        self, stage: int, couple: bool, phase_weight: float = 0.0
    ) -> tuple[IntArray, IntArray]:
        """Indices into F(t−1) and F(t−2) (stage 4: t > 3, 3: t = 3, 2: t = 2).

        With ``phase_weight`` w > 0 the stage-4 inputs also hold the gait phase ``(cos, sin)``
        at t−1, repeated so that it carries about the fraction w of the squared input distance
        (the inputs are standardised and the kernel is isotropic).
        """
        empty = np.zeros(0, dtype=np.int64)
        if stage == 4:
            extra = [self.couple] if couple else []
            lag1 = np.concatenate([self.own, self.vel, *extra, self.heading])
            lag2 = np.concatenate([self.own, self.vel])
            if phase_weight > 0:
                n_other = lag1.size + lag2.size
                # Each harmonic's (cos, sin) adds 1 to the clock's squared norm; tempo aside.
                harmonics = max(1, (self.phase.size - 1) // 2)
                repeats = max(
                    1, round(phase_weight / (1.0 - phase_weight) * n_other / (2 * harmonics))
                )
                lag1 = np.concatenate([lag1, np.tile(self.phase, repeats)])
            return lag1, lag2
        if stage == 3:
            return np.concatenate([self.own, self.vel]), self.own
        return self.own, empty


def _layout(s: Structure, harmonics: int = 1) -> tuple[int, list[UnitSpec]]:
    """The frame vector's width and the units; the clock's ``harmonics`` set its columns
    (``cos kφ, sin kφ`` for k = 1…harmonics, then the tempo)."""
    jm = s.n_modelled
    rp = 6 * jm + np.arange(4)
    rm = 6 * jm + 4 + np.arange(3)
    partition_roots = [k for k in range(jm) if not s.ancestors[k]]
    roots_scf = np.concatenate([3 * k + np.arange(3) for k in partition_roots]).astype(np.int64)
    heading = np.array([6 * jm + 7], dtype=np.int64)
    phase = 6 * jm + 8 + np.arange(2 * harmonics + 1, dtype=np.int64)
    none = np.zeros(0, np.int64)
    units = [
        UnitSpec("root_pose", rp, rp, none, rm, roots_scf, heading, phase),
        UnitSpec("root_motion", rm, rp, none, rm, roots_scf, heading, phase),
    ]
    for k in range(jm):
        jp = [*s.ancestors[k], k]
        own = np.concatenate([3 * a + np.arange(3) for a in jp]).astype(np.int64)
        anc = (
            np.concatenate([3 * a + np.arange(3) for a in s.ancestors[k]]).astype(np.int64)
            if s.ancestors[k]
            else np.zeros(0, np.int64)
        )
        units.append(
            UnitSpec(
                s.joints[int(s.modelled[k])].name,
                (3 * k + np.arange(3)).astype(np.int64),
                own,
                anc,
                3 * jm + own,
                np.concatenate([rp, rm]).astype(np.int64),
                none,
                phase,
            )
        )
    return 6 * jm + 9 + 2 * harmonics, units


def _clock_columns(angle: FloatArray, tempo: float, harmonics: int) -> FloatArray:
    """The clock's columns for phase angles ``angle`` (n,): ``cos kφ, sin kφ`` for
    k = 1…``harmonics``, then the tempo (rad/frame). Shape (n, 2·harmonics + 1)."""
    cols = []
    for k in range(1, harmonics + 1):
        cols += [np.cos(k * angle), np.sin(k * angle)]
    cols.append(np.full(angle.size, tempo))
    return np.stack(cols, axis=1)


def _cycle_basis(angle: FloatArray, harmonics: int) -> FloatArray:
    """The Fourier basis of the phase-indexed mean cycle: ``1, cos kφ, sin kφ`` for
    k = 1…``harmonics``. Shape (n, 2·harmonics + 1)."""
    cols = [np.ones(angle.size)]
    for k in range(1, harmonics + 1):
        cols += [np.cos(k * angle), np.sin(k * angle)]
    return np.stack(cols, axis=1)


def gait_phase(frames: list[FloatArray], cols: IntArray) -> tuple[FloatArray, FloatArray]:
    """A linear gait phase per clip: tempo (rad/frame) and phase at frame 0.

    The first two principal components of the standardised joint rotations over all training
    frames span the dominant cycle; the angle ``atan2(pc2, pc1)``, unwrapped, is fitted by a
    line per clip (least squares), so the phase advances at a constant tempo, like the clock
    that drives sampling.
    """
    allf = np.concatenate([f[:, cols] for f in frames])
    mean = allf.mean(0)
    sd = np.where(allf.std(0) > 1e-9, allf.std(0), 1.0)
    _, _, vt = np.linalg.svd((allf - mean) / sd, full_matrices=False)
    tempo, offset = [], []
    for f in frames:
        z = ((f[:, cols] - mean) / sd) @ vt[:2].T
        angle = np.unwrap(np.arctan2(z[:, 1], z[:, 0]))
        slope, icpt = np.polyfit(np.arange(angle.size, dtype=np.float64), angle, 1)
        tempo.append(slope)
        offset.append(icpt)
    return np.asarray(tempo), np.asarray(offset)


def align_starts(frames: list[FloatArray], scf_cols: IntArray, window: int) -> list[int]:
    """Start frame per clip so that the first poses agree (phase alignment).

    Every frame among the first ``window`` of every clip is a candidate reference pose; the one
    whose summed distance to its nearest frame in each clip is smallest wins, and each clip
    starts at its frame nearest to it.
    """
    heads = [f[: max(1, min(window, f.shape[0] - 4)), scf_cols] for f in frames]
    cands = np.concatenate(heads)
    best_cost, best = np.inf, [0] * len(frames)
    for ref in cands:
        cost, starts = 0.0, []
        for h in heads:
            d = np.linalg.norm(h - ref, axis=1)
            starts.append(int(np.argmin(d)))
            cost += float(d.min())
        if cost < best_cost:
            best_cost, best = cost, starts
    return best


def _jerk(clip: BvhClip, cm_per_unit: float) -> float:
    """Mean norm of the third derivative of every joint's world position, cm/s³ (the
    evaluation's jerk)."""
    from motion.kinematics import global_transforms

    _, wp = global_transforms(clip)
    d3 = np.diff(wp * cm_per_unit, n=3, axis=0) * clip.fps**3
    return float(np.linalg.norm(d3, axis=-1).mean())


AMPLITUDE_SETTLE_S = 1.0
"""The first second of a variant (and of a take) is left out of its amplitude, as in the
evaluation's ``pca1_std_ratio`` (the first frames come from their own conditionals)."""


AMPLITUDE_WEIGHT = 0.1
"""An amplitude short by a share x adds this · x times the slowest take's pace (cm/s) to the
acceptance test's violation (:meth:`MotionSynthesisModel.acceptance_violation`)."""


def _pose_coordinates(motion: Motion, s: Structure) -> FloatArray:
    """Every joint of the pelvis's subtree relative to the pelvis (cm, Y up) in the heading frame
    of the motion's first frame: the pose as the evaluation's ``pca1_std_ratio`` reads it.
    Shape (T, 3 · joints)."""
    _, wp = world_transforms(motion, s)
    # a motion rebuilt from frame vectors starts at heading 0 (MotionSynthesisModel.
    # motion_from_frames), so its world axes are that heading frame
    rel = wp[:, s.subtree] - wp[:, s.pelvis : s.pelvis + 1]
    out: FloatArray = rel.reshape(motion.n_frames, -1)
    return out


@numba.njit(cache=True)
def _anchor_moments(
    frames: FloatArray,
    t: int,
    anchor: FloatArray,
    anchor_gain: FloatArray,
    anchor_c0: FloatArray,
    out_idx: IntArray,
    y_scale: FloatArray,
) -> tuple[float, float]:  # pragma: no cover - jitted
    """Frame ``t``'s cross moment of the draw with the mean cycle and the cycle's own (both
    about the cycle's mean, outputs standardised, summed over the anchored outputs)."""
    ed, dd = 0.0, 0.0
    for o in range(anchor_gain.shape[0]):
        if anchor_gain[o] > 0:
            w = 1.0 / (y_scale[o] * y_scale[o])
            dev = anchor[t, o] - anchor_c0[o]
            ed += w * (frames[t, out_idx[o]] - anchor_c0[o]) * dev
            dd += w * dev * dev
    return ed, dd


@numba.njit(cache=True)
def _sample_loop(
    frames: FloatArray,
    start: int,
    in_idx: IntArray,
    in_off: IntArray,
    x_mean: FloatArray,
    x_scale: FloatArray,
    z_flat: FloatArray,
    z_off: IntArray,
    n_ind: IntArray,
    theta: FloatArray,
    phi_flat: FloatArray,
    beta_flat: FloatArray,
    beta_off: IntArray,
    out_idx: IntArray,
    out_off: IntArray,
    y_mean: FloatArray,
    y_scale: FloatArray,
    noise_sd: FloatArray,
    xi: FloatArray,
    n_latent: int,
    modelled: IntArray,
    mean_rot: FloatArray,
    tilt_mean: FloatArray,
    subtree: IntArray,
    parents: IntArray,
    offsets: FloatArray,
    local: FloatArray,
    yaw: FloatArray,
    root_pos: FloatArray,
    root_rot: FloatArray,
    world_r: FloatArray,
    world_p: FloatArray,
    prev_p: FloatArray,
    anchor: FloatArray,
    anchor_gain: FloatArray,
    anchor_c0: FloatArray,
    anchor_track: FloatArray,
) -> None:  # pragma: no cover - jitted
    n_frames, width = frames.shape
    jm = modelled.shape[0]
    rp0 = 6 * jm
    lag = np.empty(2 * width)
    lat = np.empty(n_latent)
    # the draw's running coherence with the mean cycle, s_ed / s_dd (its regression on it, 1
    # over the takes' frames; anchor_track: rate, band, first frame, the cycle's mean energy,
    # the level below which it is pulled; a draw starts at 1)
    rate, band, level = anchor_track[0], anchor_track[1], anchor_track[4]
    s_ed, s_dd = anchor_track[3], anchor_track[3]
    scale = 1.0
    if rate > 0:
        for t in range(int(anchor_track[2]), start):
            ed, dd = _anchor_moments(frames, t, anchor, anchor_gain, anchor_c0, out_idx, y_scale)
            s_ed += rate * (ed - s_ed)
            s_dd += rate * (dd - s_dd)
    for t in range(start, n_frames):
        if rate > 0:
            # pulled in proportion to the deficit, fully from ``band`` below the takes' cycle
            coherence = s_ed / s_dd if s_dd > 0 else 1.0
            scale = min(1.0, max(0.0, (level - coherence) / band))
        lag[:width] = frames[t - 1]
        lag[width:] = frames[t - 2]
        for u in range(in_off.shape[0] - 1):
            a, b = in_off[u], in_off[u + 1]
            n_in = b - a
            x = np.empty(n_in)
            for i in range(n_in):
                x[i] = (lag[in_idx[a + i]] - x_mean[a + i]) / x_scale[a + i]
            m_count = n_ind[u]
            zo = z_off[u]
            bo = beta_off[u]
            for p in range(n_latent):
                lat[p] = 0.0
            for m in range(m_count):
                d2 = 0.0
                for i in range(n_in):
                    diff = x[i] - z_flat[zo + m * n_in + i]
                    d2 += diff * diff
                for p in range(n_latent):
                    k = theta[u, p, 0] * np.exp(-0.5 * theta[u, p, 1] * d2) + theta[u, p, 2]
                    lat[p] += beta_flat[bo + p * m_count + m] * k
            oa, ob = out_off[u], out_off[u + 1]
            for d in range(ob - oa):
                f = 0.0
                for p in range(n_latent):
                    f += phi_flat[(oa + d) * n_latent + p] * lat[p]
                mean = y_mean[oa + d] + y_scale[oa + d] * f
                # the phase anchor: the mean pulled towards the takes' mean cycle at the clock
                mean += scale * anchor_gain[oa + d] * (anchor[t, oa + d] - mean)
                noise = y_scale[oa + d] * noise_sd[oa + d] * xi[t, oa + d]
                frames[t, out_idx[oa + d]] = mean + noise
        if rate > 0:
            ed, dd = _anchor_moments(frames, t, anchor, anchor_gain, anchor_c0, out_idx, y_scale)
            s_ed += rate * (ed - s_ed)
            s_dd += rate * (dd - s_dd)
        # Root: integrate the motion in the previous heading frame.
        dx, dz, dyaw = frames[t, rp0 + 4], frames[t, rp0 + 5], frames[t, rp0 + 6]
        c, s = np.cos(yaw[t - 1]), np.sin(yaw[t - 1])
        root_pos[t, 0] = root_pos[t - 1, 0] + c * dx + s * dz
        root_pos[t, 2] = root_pos[t - 1, 2] - s * dx + c * dz
        root_pos[t, 1] = frames[t, rp0]
        yaw[t] = yaw[t - 1] + dyaw
        frames[t, rp0 + 7] = yaw[t] - yaw[0]
        c, s = np.cos(yaw[t]), np.sin(yaw[t])
        ry = np.eye(3)
        ry[0, 0], ry[0, 2], ry[2, 0], ry[2, 2] = c, s, -s, c
        root_rot[t] = ry @ tilt_mean @ expmap_matrix(frames[t, rp0 + 1 : rp0 + 4].copy())
        for k in range(jm):
            j = modelled[k]
            local[t, j] = mean_rot[j] @ expmap_matrix(frames[t, 3 * k : 3 * k + 3].copy())
        for k in range(jm):
            prev_p[k] = world_p[modelled[k]]
        fk_frame(subtree, parents, offsets, local[t], root_rot[t], root_pos[t], world_r, world_p)
        for k in range(jm):
            j = modelled[k]
            v = world_p[j] - prev_p[k]
            frames[t, 3 * jm + 3 * k] = c * v[0] - s * v[2]
            frames[t, 3 * jm + 3 * k + 1] = v[1]
            frames[t, 3 * jm + 3 * k + 2] = s * v[0] + c * v[2]


_KINEMATIC = ("local", "root_rot", "root_pos", "yaw")
HEADING_SLOW_S = 0.5
"""σ (seconds) of the Gaussian that separates the slow heading (the envelope's) from the
stride's sway."""


def _heading_band(
    headings: list[FloatArray], starts: list[int], sigma_frames: float
) -> tuple[float, tuple[float, float]]:
    """The takes' heading statistics that the envelope uses, from each take's heading relative
    to its aligned start (radians) over the frames from the start on: the largest |heading|,
    and the signed range of the slow heading (Gaussian over the whole take, σ
    ``sigma_frames``) relative to its value at the start, widened to hold 0."""
    from scipy.ndimage import gaussian_filter1d

    largest, lo, hi = 0.0, 0.0, 0.0
    for h, st in zip(headings, starts, strict=True):
        largest = max(largest, float(np.abs(h[st:]).max()))
        slow = gaussian_filter1d(h, sigma_frames, mode="nearest")[st:]
        lo, hi = min(lo, float((slow - slow[0]).min())), max(hi, float((slow - slow[0]).max()))
    return largest, (lo, hi)


LOOP_SKIP_S = 0.25
"""A looping variant's draw starts this long before the variant: its first frames (frames
1–3 come from their own conditionals) settle into the gait before the seam sees them."""


@dataclass(frozen=True)
class Segment:
    """A piece of a variant and its acceptance test: frames ``begin`` to ``end − 1``, the draws
    rejected before the kept one, and whether the kept one passed."""

    begin: int
    end: int
    rejected: int
    accepted: bool


@dataclass(frozen=True)
class SampleReport:
    """A sampled variant and its acceptance record (:meth:`MotionSynthesisModel.sample_report`).

    Attributes
    ----------
    clip : BvhClip
    segments : list of Segment
        One for a variant drawn whole, one per piece of a long one, in the variant's frames
        (the first begins at 0, the last ends at ``clip.n_frames``).
    loop : bool
        Whether the variant's end joins its start.
    """

    clip: BvhClip
    segments: list[Segment]
    loop: bool = False

    @property
    def rejected(self) -> int:
        """Draws rejected in all."""
        return sum(s.rejected for s in self.segments)

    @property
    def accepted(self) -> bool:
        """Every piece passed the acceptance test."""
        return all(s.accepted for s in self.segments)


def _crop(motion: Motion, begin: int, end: int, heading: float) -> Motion:
    """Frames ``begin`` to ``end − 1`` of a motion whose heading at ``begin`` is ``heading``,
    moved so that it starts at the origin facing heading 0 (as a variant drawn from frame 0
    does); the height is kept."""
    undo = yaw_matrix(np.array(-heading))
    pos = motion.root_pos[begin:end].copy()
    origin = pos[0].copy()
    origin[1] = 0.0
    return Motion(
        local=motion.local[begin:end],
        root_rot=np.einsum("ab,fbc->fac", undo, motion.root_rot[begin:end]),
        root_pos=(pos - origin) @ undo.T,
        frames=motion.frames[begin:end],
    )


class MotionSynthesisModel(Estimator):
    """Variation synthesis from a few example clips (thesis Ch. 4), scikit-learn style.

    Parameters
    ----------
    n_latent : int
        Latent GPs per SLFM.
    exact_max : int
        Training sets up to this size use the exact marginal likelihood, larger ones VFE.
    n_inducing : int
        Inducing inputs of the sparse SLFMs.
    max_opt_rows : int or None
        Rows used to optimise the hyper-parameters of a sparse SLFM (all rows for its posterior).
    max_iter : int
        L-BFGS-B iterations per SLFM.
    min_inv_lengthscale : float
        Lower bound of θ1 times the input dimension (standardised inputs): the squared
        length-scale is at most ``n_in / min_inv_lengthscale``, so far from the data a
        prediction reverts to the mean instead of extrapolating (0: no bound).
    couple_root : bool
        Let joints see the root, and the root the partition roots (see the module docstring).
    noise_scale : float
        Scale of the per-frame output noise when sampling (1: the learned noise).
    function_scale : float
        How far each variant's t > 3 functions are drawn from the posterior mean function
        (1: a full posterior draw per variant, 0: the mean function, the variation then comes
        from the start frames and the per-frame noise). Measured on Bandai-Namco run_normal:
        1 gave class_kept 0.8–0.94, 0 gave 1.0 with variation still 1.8× the training clips'.
    smooth_frames : float
        Standard deviation (frames) of the Gaussian blending applied to the sampled SCF and root
        channels before export (0: none); the per-frame noise is white and would be jerky.
    heading_envelope : bool
        After sampling, remove the part of the slowly varying heading (Gaussian, σ
        :data:`HEADING_SLOW_S`) that lies outside the heading band of the training clips
        (``heading_band``), so a straight walk does not become a turn through accumulated dyaw.
    heading_band : str
        ``"slow"`` (default): the band is the signed range of the takes' *slow* heading (the
        same Gaussian) relative to its value at their aligned start, over the frames from it on
        (``heading_band_``; a set that turns keeps its turn, a straight one stays within the
        takes' own slow wander: run_normal −3.1° to +6.1°); ``"abs"``: ±``heading_range_``, the
        largest |heading − heading at the start| of any training frame, the stride's sway
        included (run_normal ±17.9°). Until 22 Dec 2026 the band was ±16.4° on run_normal (the
        clock's tempo read in place of the heading) and a 10× run variant drifted by up to 28°
        between its first and last tenth against the takes' 13° (docs/synthesis.md).
    align_window_s : float
        How far into each clip the start-pose alignment may look, in seconds.
    n_restarts : int
        Fits per sparse SLFM, keeping the highest VFE bound (see :class:`SLFM`).
    phase_weight : float
        Share of the squared input distance of every t > 3 conditional carried by the gait-phase
        clock ``(cos, sin, tempo)`` (0: no clock; see :func:`gait_phase` and docs/synthesis.md).
    phase_harmonics : int
        Harmonics of the clock's phase among the inputs (``cos kφ, sin kφ``, k = 1…H): a gait's
        pelvis and feet move at two and three times the stride rate, which a smooth function
        of ``(cos φ, sin φ)`` alone does not reach.
    phase_anchor : float
        Share (per frame) by which every ``t > 3`` mean function of the joints and of the root's
        pose is pulled towards the takes' mean cycle at the clock's phase (``anchor_coef_``, a
        least-squares Fourier series of ``phase_anchor_harmonics`` harmonics of the phase over
        the training frames) before the noise is added: a restoring term against the free-
        running draw settling below the takes' amplitude (0: off; docs/synthesis.md, issue 16).
        Needs the clock (``phase_weight`` > 0); a bundle without the cycle loads with it off.
        Measured on run_normal (seeds 0–4, with the tracking defaults): ``pca1_std_ratio``
        0.88–0.93 → 0.97–1.00, 10× variants 0.89 → 0.98–1.00 with their pace in range; a
        constant pull (``phase_anchor_band=0``) also takes walk_normal's novelty (variation
        1.7× → 1.2× the takes' at 0.05).
    phase_anchor_harmonics : int
        Harmonics of the mean cycle the anchor pulls towards.
    phase_anchor_band : float
        With ``phase_anchor_band`` b > 0 the pull follows the draw's running coherence with the
        mean cycle: its regression on the cycle (standardised anchored outputs, moments averaged
        exponentially over about one gait cycle; 1 over the takes' frames): no pull at
        ``phase_anchor_level`` or above, the full ``phase_anchor`` from b below it, linear
        between (0: the full pull at every frame).
    phase_anchor_level : float
        The coherence below which a tracked anchor pulls (0.9: a walk's draws, at the takes'
        amplitude, are hardly pulled, a run's settling ones are).
    accept_margin : float
        Relative widening of the training clips' range of 1-s window root speeds within which a
        sampled variant's window speeds must lie (see the module docstring).
    accept_retries : int
        Redraws allowed per variant when it fails the acceptance test (0: no test).
    accept_pace_margin : float
        The acceptance test also requires the variant's mean root speed within the range of the
        training clips' mean speeds (``pace_range_``) widened by this share on either side
        (negative: no pace check). 0.03 leaves 2 % of the issue's ±5 % to the foot clean-up.
    accept_amplitude_margin : float
        The acceptance test also requires the variant's amplitude, the spread of the first
        principal component of its pose (every joint relative to the pelvis, fitted on the
        training frames; the first second left out, as the evaluation's ``pca1_std_ratio``
        does), at least the smallest of the training clips' own widened down by this share
        (negative: no amplitude check; default off). Without it run_normal variants'
        ``pca1_std_ratio`` spans 0.75–1.02 per variant, with 0.05 0.87–1.09 (docs/synthesis.md,
        issue 16, fourth session).
    accept_backtrack : int
        A long variant (drawn piece by piece) whose piece fails every draw is drawn again from
        the piece before it, at most this many times per variant (0: the closest draw is kept
        and the variant goes on from it).
    noise_frames : float
        Standard deviation (frames) of the Gaussian filter applied in time to the per-frame
        innovations before sampling, rescaled to unit variance (0: white noise). With
        correlated innovations no blending of the whole signal is needed (``smooth_frames=0``),
        and the learned dynamics keep their sharpness (docs/synthesis.md, issue 16).
    foot_pace_s : float
        ``keep_pace_s`` of :func:`~worker.synthesis.footcontact.anchor_root`: after anchoring the
        root on planted feet its pace is scaled back to the sampled root's (smoothed over this
        many seconds; 0: anchoring alone, which slowed walk variants by a fifth).
    foot_smooth_frames : float
        Gaussian smoothing (σ, frames) of the anchored root steps.
    foot_ik : bool
        Lock planted ankles by two-bone IK after anchoring.
    foot_ik_smooth_frames : float
        Smoothing (σ, frames) of the IK displacement of the ankles
        (:func:`~worker.synthesis.footcontact.clean_foot_contacts`).
    smoothness_candidates : sequence of (float, float) or None
        ``(noise_frames, smooth_frames)`` pairs among which :meth:`fit` chooses the one whose
        sampled variants' jerk is closest (log ratio) to the training clips' (``None`` or fewer
        than two: ``noise_frames`` and ``smooth_frames`` as given).
    calibration_variants : int
        Variants (of the mean training length) sampled per candidate for that choice.
    random_state : int

    Attributes
    ----------
    structure_ : Structure
    units_ : list of UnitSpec
    width_ : int
        Length of the frame vector F(t).
    models_ : dict of str to SLFM
        Keys ``"<unit>/<stage>"`` with stage 1–4.
    start_mean_, start_std_ : dict of str to ndarray
        Frame-1 statistics of units without ancestors.
    starts_ : list of int
        Aligned start frame of every training clip.
    train_seconds_ : float
    n_training_frames_ : int
    heading_range_ : float
        Largest |heading − heading at the aligned start| over the training frames from the
        aligned start on (radians).
    heading_band_ : tuple of float
        The signed range (radians) of the takes' slow heading relative to its value at the
        aligned start, over the frames from it on (``heading_band="slow"``), 0 inside it.
    phase_tempo_, phase_start_ : ndarray
        Per training clip: tempo of the linear gait phase (rad/frame) and its phase at the
        aligned start.
    speed_range_ : tuple of float
        Smallest and largest mean root speed (cm/s) over the 1-s windows of the training clips.
    pace_range_ : tuple of float
        Smallest and largest mean root speed (cm/s) of a whole training clip.
    noise_frames_, smooth_frames_ : float
        The innovations' correlation and the blending used when sampling (see
        ``smoothness_candidates``).
    """

    def __init__(
        self,
        *,
        n_latent: int = 3,
        exact_max: int = 100,
        n_inducing: int = 60,
        max_opt_rows: int | None = 300,
        max_iter: int = 60,
        min_inv_lengthscale: float = 0.1,
        couple_root: bool = True,
        noise_scale: float = 1.0,
        function_scale: float = 0.0,
        smooth_frames: float = 0.0,
        heading_envelope: bool = True,
        heading_band: str = "slow",
        align_window_s: float = 1.5,
        inducing: str = "kmeans++",
        n_restarts: int = 1,
        phase_weight: float = 0.25,
        phase_harmonics: int = 1,
        phase_anchor: float = 0.2,
        phase_anchor_harmonics: int = 4,
        phase_anchor_band: float = 0.1,
        phase_anchor_level: float = 0.9,
        accept_margin: float = 0.1,
        accept_retries: int = 5,
        accept_pace_margin: float = 0.03,
        accept_amplitude_margin: float = -1.0,
        accept_backtrack: int = 0,
        noise_frames: float = 2.0,
        foot_pace_s: float = 1.0,
        foot_smooth_frames: float = 3.0,
        foot_ik: bool = True,
        foot_ik_smooth_frames: float = 3.0,
        smoothness_candidates: tuple[tuple[float, float], ...] | None = (
            (2.0, 0.0),
            (0.0, 1.5),
            (0.0, 2.0),
        ),
        calibration_variants: int = 4,
        random_state: int = 0,
    ) -> None:
        self.smoothness_candidates = smoothness_candidates
        self.calibration_variants = calibration_variants
        self.accept_pace_margin = accept_pace_margin
        self.accept_amplitude_margin = accept_amplitude_margin
        self.accept_backtrack = accept_backtrack
        self.foot_ik_smooth_frames = foot_ik_smooth_frames
        self.foot_ik = foot_ik
        self.foot_smooth_frames = foot_smooth_frames
        self.noise_frames = noise_frames
        self.foot_pace_s = foot_pace_s
        self.inducing = inducing
        self.accept_margin = accept_margin
        self.n_restarts = n_restarts
        self.phase_weight = phase_weight
        self.phase_harmonics = phase_harmonics
        self.phase_anchor = phase_anchor
        self.phase_anchor_harmonics = phase_anchor_harmonics
        self.phase_anchor_band = phase_anchor_band
        self.phase_anchor_level = phase_anchor_level
        self.accept_retries = accept_retries
        self.n_latent = n_latent
        self.exact_max = exact_max
        self.n_inducing = n_inducing
        self.max_opt_rows = max_opt_rows
        self.max_iter = max_iter
        self.min_inv_lengthscale = min_inv_lengthscale
        self.couple_root = couple_root
        self.noise_scale = noise_scale
        self.smooth_frames = smooth_frames
        self.function_scale = function_scale
        self.heading_envelope = heading_envelope
        self.heading_band = heading_band
        self.align_window_s = align_window_s
        self.random_state = random_state

    def _slfm(self) -> SLFM:
        return SLFM(
            self.n_latent,
            exact_max=self.exact_max,
            n_inducing=self.n_inducing,
            max_opt_rows=self.max_opt_rows,
            max_iter=self.max_iter,
            min_inv_lengthscale=self.min_inv_lengthscale,
            inducing=self.inducing,
            n_restarts=self.n_restarts,
            random_state=self.random_state,
        )

    def fit(
        self,
        clips: Sequence[BvhClip],
        names: Sequence[str] | None = None,
        *,
        progress: Progress | None = None,
    ) -> MotionSynthesisModel:
        """Learn every conditional of eq. 4.2 from the training clips.

        Parameters
        ----------
        clips : sequence of BvhClip
            At least two clips on one skeleton, at one frame rate.
        names : sequence of str, optional
            Names for error messages (file paths).
        progress : callable, optional
            ``progress(stage, fraction)``.

        Returns
        -------
        self
        """
        # The matrices are small (≤ a few hundred rows): one BLAS thread is fastest, and several
        # on a shared 2-core machine oversubscribe it (measured: walk_normal training 859 s with
        # OpenBLAS's 2 threads at load 7, against ~40 s with one).
        with one_blas_thread():
            return self._fit(clips, names, progress)

    def training_frames(
        self, clips: Sequence[BvhClip], names: Sequence[str] | None = None
    ) -> tuple[Structure, list[UnitSpec], int, list[int], list[FloatArray]]:
        """Structure, units, frame width, aligned starts and frame vectors of training clips."""
        clip_list = list(clips)
        label = list(names) if names is not None else [f"clip {i}" for i in range(len(clips))]
        clip_list, self.training_notes_ = one_skeleton(clip_list, label)
        for note in self.training_notes_:
            log.warning("%s", note)
        s = build_structure(clip_list, label)
        width, units = _layout(s, self.phase_harmonics)
        data: list[FrameData] = [represent(c, s) for c in clip_list]
        frames = [d.frame_vectors() for d in data]
        scf_cols = np.arange(3 * s.n_modelled, dtype=np.int64)
        window = max(1, round(self.align_window_s / s.frame_time))
        starts = align_starts(frames, scf_cols, window)
        # Heading relative to the aligned start: lets the root units steer back (without it a
        # tiny bias of dyaw integrates into a turn over a few seconds).
        frames = [
            np.concatenate([f, (d.yaw - d.yaw[st])[:, None]], axis=1)
            for f, d, st in zip(frames, data, starts, strict=True)
        ]
        # The gait phase clock (cos, sin), see gait_phase; the t > 3 conditionals see it when
        # phase_weight > 0.
        tempo, offset = gait_phase(frames, scf_cols)
        self.phase_tempo_ = tempo
        self.phase_start_ = offset + tempo * np.asarray(starts, dtype=np.float64)
        for k, f in enumerate(frames):
            angle = offset[k] + tempo[k] * np.arange(f.shape[0])
            clock = _clock_columns(angle, tempo[k], self.phase_harmonics)
            frames[k] = np.concatenate([f, clock], axis=1)
        return s, units, width, starts, frames

    def conditional_rows(
        self, frames: list[FloatArray], starts: list[int], unit: UnitSpec, stage: int
    ) -> tuple[FloatArray, FloatArray]:
        """Inputs (N, n_in) and outputs (N, 3 or 4) of one unit's stage-2/3/4 conditional."""
        idx1, idx2 = unit.inputs(stage, self.couple_root, self.phase_weight)
        xs, ys = [], []
        for f, st in zip(frames, starts, strict=True):
            rows = range(3, f.shape[0]) if stage == 4 else [st + stage - 1]
            for t in rows:
                lag2 = f[t - 2, idx2] if t >= 2 else np.zeros(idx2.size)
                xs.append(np.concatenate([f[t - 1, idx1], lag2]))
                ys.append(f[t, unit.out])
        return np.asarray(xs), np.asarray(ys)

    def _fit(
        self,
        clips: Sequence[BvhClip],
        names: Sequence[str] | None,
        progress: Progress | None,
    ) -> MotionSynthesisModel:
        began = time.perf_counter()
        s, units, width, starts, frames = self.training_frames(clips, names)
        self.structure_, self.units_, self.width_, self.starts_ = s, units, width, starts
        self.models_: dict[str, SLFM] = {}
        self.start_mean_: dict[str, FloatArray] = {}
        self.start_std_: dict[str, FloatArray] = {}
        total = len(units)
        for n, unit in enumerate(units):
            if progress is not None:
                progress(f"fitting {unit.name}", n / total)
            first = np.stack([f[st, unit.out] for f, st in zip(frames, starts, strict=True)])
            if unit.anc.size == 0:
                self.start_mean_[unit.name] = first.mean(0)
                self.start_std_[unit.name] = first.std(0)
            else:
                x1 = np.stack([f[st, unit.anc] for f, st in zip(frames, starts, strict=True)])
                self.models_[f"{unit.name}/1"] = self._slfm().fit(x1, first)
            for stage in (2, 3, 4):
                x, y = self.conditional_rows(frames, starts, unit, stage)
                self.models_[f"{unit.name}/{stage}"] = self._slfm().fit(x, y)
        if progress is not None:
            progress("done", 1.0)
        self.n_training_frames_ = int(sum(f.shape[0] for f in frames))
        rp0 = 6 * s.n_modelled
        self.heading_range_, self.heading_band_ = _heading_band(
            [f[:, rp0 + 7] for f in frames], starts, round(HEADING_SLOW_S / s.frame_time)
        )
        pace = [
            np.linalg.norm(f[1:, rp0 + 4 : rp0 + 6], axis=1).mean() / s.frame_time for f in frames
        ]
        self.pace_range_ = (float(min(pace)), float(max(pace)))
        self._fit_amplitude(frames)
        self.anchor_coef_: FloatArray | None = self.fit_cycle(frames)
        speeds = np.concatenate([self.window_speeds(f) for f in frames])
        self.speed_range_ = (float(speeds.min()), float(speeds.max()))
        self._pack()
        self._calibrate_smoothness(list(clips))
        self.train_seconds_ = time.perf_counter() - began
        return self

    def _fit_amplitude(self, frames: list[FloatArray]) -> None:
        """The pose's first principal component over the training frames (``amplitude_axis_``,
        ``amplitude_mean_``) and the smallest and largest spread of it over a training clip
        after its first second (``amplitude_range_``)."""
        poses = [_pose_coordinates(self.motion_from_frames(f), self.structure_) for f in frames]
        allp = np.concatenate(poses)
        self.amplitude_mean_ = allp.mean(0)
        _, _, vt = np.linalg.svd(allp - self.amplitude_mean_, full_matrices=False)
        self.amplitude_axis_ = vt[0]
        spreads = [self._amplitude(p, settle=True) for p in poses]
        self.amplitude_range_: tuple[float, float] | None = (
            float(min(spreads)),
            float(max(spreads)),
        )

    def fit_cycle(self, frames: list[FloatArray]) -> FloatArray | None:
        """The takes' mean cycle: every ``t > 3`` output (in the packed order of the compiled
        loop) as a Fourier series of the clock's phase, least squares over the training frames
        (frame vectors with their clock columns). Shape (2·``phase_anchor_harmonics`` + 1,
        outputs); None without the clock."""
        if self.phase_weight <= 0:
            return None
        out = np.concatenate([u.out for u in self.units_])
        c0 = self.width_ - (2 * self.phase_harmonics + 1)
        allf = np.concatenate(frames)
        basis = _cycle_basis(
            np.arctan2(allf[:, c0 + 1], allf[:, c0]), max(0, self.phase_anchor_harmonics)
        )
        coef, *_ = np.linalg.lstsq(basis, allf[:, out], rcond=None)
        result: FloatArray = np.asarray(coef, dtype=np.float64)
        return result

    def _anchor(
        self, frames: FloatArray, begin: int
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """The compiled loop's anchor for drawing ``frames`` (T, width) from ``begin`` on: the
        mean cycle at the clock's phase (T, outputs), the gain per output (zero for the root's
        motion, and everywhere when the anchor is off), the cycle's mean (outputs) and the
        tracking of the draw's coherence with the cycle ``(rate, band, first frame, the cycle's
        mean energy, level)`` (rate 0: the gain is constant; see ``phase_anchor_band``)."""
        n_out = int(self._packed["out_off"][-1])
        coef = getattr(self, "anchor_coef_", None)
        off = np.zeros(5)
        if self.phase_anchor <= 0 or coef is None or self.phase_weight <= 0:
            return np.zeros((frames.shape[0], n_out)), np.zeros(n_out), np.zeros(n_out), off
        c0 = self.width_ - (2 * self.phase_harmonics + 1)
        angle = np.arctan2(frames[:, c0 + 1], frames[:, c0])
        harmonics = (coef.shape[0] - 1) // 2
        anchor = np.ascontiguousarray(_cycle_basis(angle, harmonics) @ coef)
        gain = np.full(n_out, float(self.phase_anchor))
        offset = 0
        for unit in self.units_:
            if unit.name == "root_motion":
                gain[offset : offset + unit.out.size] = 0.0
            offset += unit.out.size
        track = off
        if self.phase_anchor_band > 0:
            cycle = 2.0 * math.pi / max(float(np.abs(self.phase_tempo_).mean()), 1e-6)
            w = np.where(gain > 0, 1.0 / self._packed["y_scale"] ** 2, 0.0)
            # the mean of Σ w (cycle − its mean)² over a period: half the harmonics' power
            energy = 0.5 * float((w * (coef[1:] ** 2).sum(0)).sum())
            first = max(3, begin - round(3 * cycle))
            track = np.array(
                [1.0 / cycle, self.phase_anchor_band, first, energy, self.phase_anchor_level]
            )
        return anchor, gain, np.ascontiguousarray(coef[0]), track

    def _amplitude(self, pose: FloatArray, *, settle: bool) -> float:
        """The spread (cm) of the training pose's first principal component over pose
        coordinates (:func:`_pose_coordinates`), after the first second with ``settle`` (when
        at least a second is left)."""
        skip = round(AMPLITUDE_SETTLE_S / self.structure_.frame_time) if settle else 0
        if pose.shape[0] - skip < max(2, skip):
            skip = 0
        z = (pose[skip:] - self.amplitude_mean_) @ self.amplitude_axis_
        return float(z.std())

    def frames_amplitude(self, frames: FloatArray, *, settle: bool = True) -> float:
        """The amplitude of sampled frame vectors (T, width): the spread (cm) of the takes'
        first principal pose component, as ``amplitude_range_`` holds it for the takes."""
        return self._amplitude(
            _pose_coordinates(self.motion_from_frames(frames), self.structure_), settle=settle
        )

    def set_params(self, **params: Any) -> MotionSynthesisModel:
        """:meth:`sklearn.base.BaseEstimator.set_params`; on a fitted model, setting
        ``noise_frames`` or ``smooth_frames`` also replaces the calibrated pair."""
        super().set_params(**params)
        if hasattr(self, "noise_frames_") and {"noise_frames", "smooth_frames"} & set(params):
            self.noise_frames_, self.smooth_frames_ = self.noise_frames, self.smooth_frames
        return self

    def _calibrate_smoothness(self, clips: list[BvhClip]) -> None:
        """Choose ``(noise_frames_, smooth_frames_)`` among ``smoothness_candidates`` by the jerk
        of a few sampled variants against the training clips' (label-free, like the acceptance
        test). Correlated innovations without blending keep a run's sharpness (jerk ratio 1.14
        against 0.64 blended, run_normal seed 0), white noise blended over 2 frames suited a walk
        (0.90 against 1.45; docs/synthesis.md, issue 16); with the clock's harmonics a walk
        needs less blending (σ 1.5: jerk 1.01), and σ 2 halves its third harmonic."""
        self.noise_frames_, self.smooth_frames_ = self.noise_frames, self.smooth_frames
        candidates = list(self.smoothness_candidates or [])
        if len(candidates) < 2 or self.calibration_variants <= 0:
            return
        s = self.structure_
        n_frames = max(8, round(float(np.mean([c.n_frames for c in clips]))))
        target = float(np.mean([_jerk(c, s.cm_per_unit) for c in clips]))
        best, best_cost = candidates[0], np.inf
        for noise_frames, smooth_frames in candidates:
            self.noise_frames_, self.smooth_frames_ = float(noise_frames), float(smooth_frames)
            rng = np.random.default_rng(self.random_state)
            got = [
                _jerk(self.sample(n_frames, rng), s.cm_per_unit)
                for _ in range(self.calibration_variants)
            ]
            cost = abs(math.log(max(float(np.mean(got)), 1e-12) / max(target, 1e-12)))
            if cost < best_cost:
                best, best_cost = (float(noise_frames), float(smooth_frames)), cost
        self.noise_frames_, self.smooth_frames_ = best

    # --- sampling ---------------------------------------------------------------------------
    def _pack(self) -> None:
        """Flatten the t > 3 SLFMs for the compiled loop."""
        self._mean_betas = [self.models_[f"{u.name}/4"].sample_function(None) for u in self.units_]
        in_idx, x_mean, x_scale, z, theta, phi, out_idx = [], [], [], [], [], [], []
        y_mean, y_scale, noise_sd, n_ind, in_off, z_off, out_off = [], [], [], [], [0], [0], [0]
        for unit in self.units_:
            m = self.models_[f"{unit.name}/4"]
            idx1, idx2 = unit.inputs(4, self.couple_root, self.phase_weight)
            in_idx.append(np.concatenate([idx1, idx2 + self.width_]))
            in_off.append(in_off[-1] + in_idx[-1].size)
            x_mean.append(m.x_mean_)
            x_scale.append(m.x_scale_)
            z.append(m.inducing_.ravel())
            z_off.append(z_off[-1] + m.inducing_.size)
            n_ind.append(m.inducing_.shape[0])
            theta.append(m.params_.theta)
            phi.append(m.params_.phi.ravel())
            out_idx.append(unit.out)
            out_off.append(out_off[-1] + unit.out.size)
            y_mean.append(m.y_mean_)
            y_scale.append(m.y_scale_)
            noise_sd.append(np.sqrt(m.params_.noise))
        self._packed = {
            "in_idx": np.concatenate(in_idx).astype(np.int64),
            "in_off": np.asarray(in_off, dtype=np.int64),
            "x_mean": np.concatenate(x_mean),
            "x_scale": np.concatenate(x_scale),
            "z_flat": np.concatenate(z),
            "z_off": np.asarray(z_off[:-1], dtype=np.int64),
            "n_ind": np.asarray(n_ind, dtype=np.int64),
            "theta": np.stack(theta),
            "phi_flat": np.concatenate(phi),
            "out_idx": np.concatenate(out_idx).astype(np.int64),
            "out_off": np.asarray(out_off, dtype=np.int64),
            "y_mean": np.concatenate(y_mean),
            "y_scale": np.concatenate(y_scale),
            "noise_sd": np.concatenate(noise_sd),
        }

    def _apply_frame(self, frames: FloatArray, t: int, motion: dict[str, FloatArray]) -> None:
        """Integrate the root, rebuild local rotations, run FK and fill the velocities of t."""
        s = self.structure_
        jm = s.n_modelled
        rp0 = 6 * jm
        yaw, pos = motion["yaw"], motion["root_pos"]
        if t > 0:
            dx, dz, dyaw = frames[t, rp0 + 4 : rp0 + 7]
            step = yaw_matrix(np.array(yaw[t - 1])) @ np.array([dx, 0.0, dz])
            pos[t] = pos[t - 1] + step
            yaw[t] = yaw[t - 1] + dyaw
        frames[t, rp0 + 7] = yaw[t] - yaw[0]
        pos[t, 1] = frames[t, rp0]
        tilt = Rotation.from_rotvec(frames[t, rp0 + 1 : rp0 + 4]).as_matrix()
        motion["root_rot"][t] = yaw_matrix(np.array(yaw[t])) @ s.tilt_mean @ tilt
        rel = Rotation.from_rotvec(frames[t, : 3 * jm].reshape(jm, 3)).as_matrix()
        motion["local"][t, s.modelled] = np.einsum("jab,jbc->jac", s.mean_rot[s.modelled], rel)
        prev = motion["world_p"][s.modelled].copy()
        fk_frame(
            s.subtree,
            s.parents,
            s.offsets_cm,
            motion["local"][t],
            motion["root_rot"][t],
            pos[t],
            motion["world_r"],
            motion["world_p"],
        )
        if t > 0:
            v = motion["world_p"][s.modelled] - prev
            frames[t, 3 * jm : 6 * jm] = (v @ yaw_matrix(np.array(yaw[t]))).ravel()

    def sample_motion(self, n_frames: int, rng: np.random.Generator) -> Motion:
        """One variant of ``n_frames`` frames (at least 4) in the model's representation."""
        frames, motion = self._sample_start(n_frames, rng)
        return self._sample_rest(frames, motion, rng)

    def _sample_start(
        self, n_frames: int, rng: np.random.Generator
    ) -> tuple[FloatArray, dict[str, FloatArray]]:
        """Frame vectors and kinematic state with the first three frames drawn."""
        s = self.structure_
        if n_frames < 4:
            raise ValueError(f"a variant needs at least 4 frames, got {n_frames}")
        width = self.width_
        frames = np.zeros((n_frames, width))
        n_joints = len(s.joints)
        local = np.tile(s.mean_rot, (n_frames, 1, 1, 1))
        motion: dict[str, FloatArray] = {
            "local": local,
            "root_rot": np.tile(np.eye(3), (n_frames, 1, 1)),
            "root_pos": np.zeros((n_frames, 3)),
            "yaw": np.zeros(n_frames),
            "world_r": np.tile(np.eye(3), (n_joints, 1, 1)),
            "world_p": np.zeros((n_joints, 3)),
        }
        # Frame 1: units without ancestors from the data statistics, the others given A(1),
        # partition by partition from the top (units are in hierarchy order).
        for unit in self.units_:
            if unit.anc.size == 0:
                draw = self.start_mean_[unit.name] + self.start_std_[unit.name] * (
                    rng.standard_normal(unit.out.size) * self.noise_scale
                )
            else:
                draw = self.models_[f"{unit.name}/1"].sample_y(
                    frames[0, unit.anc][None], rng, scale=self.noise_scale
                )[0]
            frames[0, unit.out] = draw
        self._apply_frame(frames, 0, motion)
        for t, stage in ((1, 2), (2, 3)):
            for unit in self.units_:
                idx1, idx2 = unit.inputs(stage, self.couple_root)
                x = np.concatenate([frames[t - 1, idx1], frames[t - 2, idx2] if t >= 2 else []])
                model = self.models_[f"{unit.name}/{stage}"]
                frames[t, unit.out] = model.sample_y(x[None], rng, scale=self.noise_scale)[0]
            self._apply_frame(frames, t, motion)
        return frames, motion

    def _sample_rest(
        self, frames: FloatArray, motion: dict[str, FloatArray], rng: np.random.Generator
    ) -> Motion:
        """Frames 4 onwards of a variant whose first three frames are drawn (in place)."""
        n_frames = frames.shape[0]
        betas = self._function(rng)
        xi = self._innovations(rng, n_frames)
        self._clock(frames, rng)
        self._run_loop(frames, motion, xi, betas, 3, n_frames)
        return Motion(
            local=motion["local"],
            root_rot=motion["root_rot"],
            root_pos=motion["root_pos"],
            frames=frames,
        )

    def _function(self, rng: np.random.Generator) -> list[FloatArray]:
        """The ``t > 3`` SLFMs' functions of one draw (posterior means, or per-draw samples)."""
        if self.function_scale > 0:
            return [
                self.models_[f"{u.name}/4"].sample_function(rng, scale=self.function_scale)
                for u in self.units_
            ]
        return list(self._mean_betas)

    def _innovations(self, rng: np.random.Generator, n_frames: int) -> FloatArray:
        """Per-frame output noise of shape (n_frames, outputs): unit variance, correlated in
        time over ``noise_frames_`` (σ, frames), times ``noise_scale``."""
        xi = rng.standard_normal((n_frames, int(self._packed["out_off"][-1])))
        return self._colour(xi)

    def _colour(self, xi: FloatArray, mode: str = "wrap") -> FloatArray:
        """White innovations (n_frames, outputs) correlated in time (``mode``: the filter's
        boundary, :func:`scipy.ndimage.gaussian_filter1d`), times ``noise_scale``."""
        noise_frames = getattr(self, "noise_frames_", self.noise_frames)
        if noise_frames > 0:
            # Temporally correlated innovations (unit variance per frame): the noise is smooth,
            # the learned dynamics keep their sharpness (no blending of the whole signal).
            from scipy.ndimage import gaussian_filter1d

            xi = gaussian_filter1d(xi, noise_frames, axis=0, mode=mode)
            xi *= math.sqrt(2.0 * math.sqrt(math.pi) * noise_frames)
        out: FloatArray = xi * self.noise_scale
        return out

    def _clock(
        self, frames: FloatArray, rng: np.random.Generator, cycle_frames: int | None = None
    ) -> None:
        """Write the phase clock into ``frames`` (in place): a training clip's start phase, a
        tempo within the training range; with ``cycle_frames``, the tempo nearest to it that
        fits a whole number of cycles into ``cycle_frames`` frames (a loop)."""
        if self.phase_weight <= 0:
            return
        n_frames, width = frames.shape
        tempo = self.phase_tempo_
        rate = float(np.clip(rng.normal(tempo.mean(), tempo.std()), tempo.min(), tempo.max()))
        if cycle_frames is not None and abs(rate) > 0:
            rate = math.copysign(self._loop_rate(abs(rate), cycle_frames), rate)
        angle = self.phase_start_[rng.integers(tempo.size)] + rate * np.arange(n_frames)
        clock = _clock_columns(angle, rate, self.phase_harmonics)
        frames[:, width - clock.shape[1] :] = clock

    def _loop_rate(self, rate: float, cycle_frames: int) -> float:
        """The tempo (rad/frame, positive) with a whole number of cycles in ``cycle_frames``
        frames: of the whole numbers just below and above ``rate``'s, the one whose tempo is
        nearest the takes' range, then nearest ``rate`` (a tempo outside the takes' range
        damps the gait; :meth:`loop_frames` gives lengths that need no change)."""
        speeds = np.abs(self.phase_tempo_)
        lo, hi = float(speeds.min()), float(speeds.max())
        cycles = rate * cycle_frames / (2.0 * math.pi)

        def cost(k: int) -> tuple[float, float]:
            r = 2.0 * math.pi * k / cycle_frames
            return max(0.0, lo - r, r - hi), abs(r - rate)

        best = min({max(1, math.floor(cycles)), max(1, math.ceil(cycles))}, key=cost)
        return 2.0 * math.pi * best / cycle_frames

    def loop_frames(self, n_frames: int) -> int:
        """The length nearest ``n_frames`` (at least 8 frames) that holds a whole number of
        gait cycles at the takes' mean tempo: a looping variant of that length keeps its tempo
        (``n_frames`` itself without the clock)."""
        rate = float(np.mean(np.abs(self.phase_tempo_))) if self.phase_weight > 0 else 0.0
        if rate <= 0:
            return max(8, n_frames)
        period = 2.0 * math.pi / rate
        return max(8, round(max(1, round(n_frames / period)) * period))

    def _run_loop(
        self,
        frames: FloatArray,
        motion: dict[str, FloatArray],
        xi: FloatArray,
        betas: list[FloatArray],
        begin: int,
        end: int,
    ) -> None:
        """Draw frames ``begin`` to ``end − 1`` (in place) with the compiled loop; the
        kinematic state (``world_r``, ``world_p``) is that of frame ``begin − 1``."""
        s = self.structure_
        k = self._packed
        anchor, gain, c0, track = self._anchor(frames[:end], begin)
        beta_flat = np.concatenate([b.ravel() for b in betas])
        beta_off = np.concatenate([[0], np.cumsum([b.size for b in betas])[:-1]]).astype(np.int64)
        _sample_loop(
            frames[:end],
            begin,
            k["in_idx"],
            k["in_off"],
            k["x_mean"],
            k["x_scale"],
            k["z_flat"],
            k["z_off"],
            k["n_ind"],
            k["theta"],
            k["phi_flat"],
            beta_flat,
            beta_off,
            k["out_idx"],
            k["out_off"],
            k["y_mean"],
            k["y_scale"],
            k["noise_sd"],
            xi,
            self.n_latent,
            s.modelled,
            s.mean_rot,
            s.tilt_mean,
            s.subtree,
            s.parents,
            s.offsets_cm,
            motion["local"][:end],
            motion["yaw"][:end],
            motion["root_pos"][:end],
            motion["root_rot"][:end],
            motion["world_r"],
            motion["world_p"],
            np.zeros((s.n_modelled, 3)),
            anchor,
            gain,
            c0,
            track,
        )

    def motion_from_frames(self, frames: FloatArray) -> Motion:
        """Rebuild local rotations and the integrated root path from frame vectors (T, width)."""
        s = self.structure_
        jm = s.n_modelled
        rp0 = 6 * jm
        n = frames.shape[0]
        yaw = np.concatenate([[0.0], np.cumsum(frames[1:, rp0 + 6])])
        step = np.einsum(
            "fab,fb->fa",
            yaw_matrix(yaw[:-1]),
            np.stack([frames[1:, rp0 + 4], np.zeros(n - 1), frames[1:, rp0 + 5]], axis=1),
        )
        pos = np.concatenate([np.zeros((1, 3)), np.cumsum(step, axis=0)])
        pos[:, 1] = frames[:, rp0]
        tilt = Rotation.from_rotvec(frames[:, rp0 + 1 : rp0 + 4]).as_matrix()
        root_rot = yaw_matrix(yaw) @ s.tilt_mean @ tilt
        local = np.tile(s.mean_rot, (n, 1, 1, 1))
        rel = Rotation.from_rotvec(frames[:, : 3 * jm].reshape(-1, 3)).as_matrix()
        local[:, s.modelled] = np.einsum(
            "jab,fjbc->fjac", s.mean_rot[s.modelled], rel.reshape(n, jm, 3, 3)
        )
        return Motion(local=local, root_rot=root_rot, root_pos=pos, frames=frames)

    def window_speeds(self, frames: FloatArray) -> FloatArray:
        """Mean horizontal root speed (cm/s) over every 1-s window, step 0.5 s, and the last
        second, of frame vectors (the whole clip if it is shorter than a second)."""
        s = self.structure_
        rp0 = 6 * s.n_modelled
        fps = 1.0 / s.frame_time
        speed = np.linalg.norm(frames[1:, rp0 + 4 : rp0 + 6], axis=1) * fps
        w = max(1, round(fps))
        if speed.size <= w:
            return np.array([speed.mean()])
        csum = np.concatenate([[0.0], np.cumsum(speed)])
        begin = np.arange(0, speed.size - w + 1, max(1, w // 2))
        begin = np.unique(np.append(begin, speed.size - w))  # the last second too
        return np.asarray((csum[begin + w] - csum[begin]) / w)

    def acceptance_violation(self, frames: FloatArray, *, amplitude: bool = True) -> float:
        """How far (cm/s) the window speeds of sampled frame vectors fall outside the training
        range widened by ``accept_margin``, or their pace outside ``pace_range_`` widened by
        ``accept_pace_margin``; 0 means accepted. With ``amplitude`` (the frames are a whole
        variant) and ``accept_amplitude_margin`` ≥ 0, an amplitude (:meth:`frames_amplitude`)
        short of the takes' smallest widened down by the margin, by a share x, fails too and
        adds :data:`AMPLITUDE_WEIGHT` · x times the slowest take's pace (so that of the draws
        that all fail, the one kept is the nearest in pace first)."""
        lo, hi = self.speed_range_
        lo, hi = lo * (1.0 - self.accept_margin), hi * (1.0 + self.accept_margin)
        w = self.window_speeds(frames)
        violation = max(0.0, lo - w.min(), w.max() - hi)
        if self.accept_pace_margin >= 0:
            rp0 = 6 * self.structure_.n_modelled
            step = np.linalg.norm(frames[1:, rp0 + 4 : rp0 + 6], axis=1)
            pace = float(step.mean()) / self.structure_.frame_time
            p_lo, p_hi = self.pace_range_
            p_lo, p_hi = (
                p_lo * (1.0 - self.accept_pace_margin),
                p_hi * (1.0 + self.accept_pace_margin),
            )
            violation = max(violation, p_lo - pace, pace - p_hi)
        amplitude_range = getattr(self, "amplitude_range_", None)
        if amplitude and self.accept_amplitude_margin >= 0 and amplitude_range is not None:
            floor = amplitude_range[0] * (1.0 - self.accept_amplitude_margin)
            short = (floor - self.frames_amplitude(frames)) / floor
            if short > 0:
                violation += AMPLITUDE_WEIGHT * short * self.pace_range_[0]
        return float(violation)

    def _smoothed(self, frames: FloatArray) -> FloatArray:
        from scipy.ndimage import gaussian_filter1d

        frames = frames.copy()
        jm = self.structure_.n_modelled
        smooth_frames = getattr(self, "smooth_frames_", self.smooth_frames)
        if smooth_frames > 0:
            cols = np.r_[0 : 3 * jm, 6 * jm : frames.shape[1]]
            frames[:, cols] = gaussian_filter1d(
                frames[:, cols], smooth_frames, axis=0, mode="nearest"
            )
        return frames

    def sample(
        self,
        n_frames: int,
        rng: np.random.Generator,
        *,
        foot_cleanup: bool = True,
        compact: bool = False,
        loop: bool = False,
    ) -> BvhClip:
        """One variant as a BVH clip on the training skeleton (:meth:`sample_checked` without
        the rejection count)."""
        return self.sample_checked(
            n_frames, rng, foot_cleanup=foot_cleanup, compact=compact, loop=loop
        )[0]

    def sample_checked(
        self,
        n_frames: int,
        rng: np.random.Generator,
        *,
        foot_cleanup: bool = True,
        compact: bool = False,
        loop: bool = False,
    ) -> tuple[BvhClip, int, bool]:
        """One variant as a BVH clip on the training skeleton, with the acceptance test.

        Parameters
        ----------
        n_frames : int
            At least 4.
        rng : numpy.random.Generator
            The only source of randomness.
        foot_cleanup : bool
            Keep planted feet in place (:mod:`worker.synthesis.footcontact`).
        compact : bool
            Make the pelvis the root and drop the constant position channels below it
            (:func:`~worker.synthesis.representation.compact_clip`).
        loop : bool
            The variant's end joins its start (:meth:`sample_report`).

        Returns
        -------
        clip : BvhClip
        rejected : int
            Draws discarded by the acceptance test before this one.
        accepted : bool
            False if every allowed draw failed the test (the closest one is returned).
        """
        r = self.sample_report(n_frames, rng, foot_cleanup=foot_cleanup, compact=compact, loop=loop)
        return r.clip, r.rejected, r.accepted

    def segment_frames(self) -> int:
        """Length (frames) of the pieces a long variant is drawn and tested in: the training
        clips' mean length, at least one second."""
        mean = self.n_training_frames_ / max(1, len(self.starts_))
        return max(round(1.0 / self.structure_.frame_time), round(mean))

    def sample_report(
        self,
        n_frames: int,
        rng: np.random.Generator,
        *,
        foot_cleanup: bool = True,
        compact: bool = False,
        loop: bool = False,
    ) -> SampleReport:
        """One variant, with the acceptance test's record piece by piece.

        A variant up to 1.5 × :meth:`segment_frames` is drawn whole and redrawn (frames 4 on)
        while it fails the acceptance test. A longer one is drawn piece by piece, each piece
        about a training clip long, continuing from the previous piece's last two frames, and
        each piece is tested and redrawn on its own (the test's 1-s windows and mean pace are
        the takes'; testing a 10× variant whole would fail almost every draw somewhere). The
        phase clock runs over the whole variant.

        With ``loop``, the clock's tempo is one that fits a whole number of cycles in
        ``n_frames`` (:meth:`_loop_rate`; :meth:`loop_frames` gives lengths that keep the
        takes' tempo); the draw starts :data:`LOOP_SKIP_S` before the variant and runs L = 0.5 s
        past its end, and the frames past the end are cross-faded into the first L frames
        (:meth:`_close_loop`: the step across the seam is one of the draw's own); the foot
        clean-up then runs on the variant repeated three times and keeps the middle copy, so
        its end continues into its start (its pace gain is smoothed over a second, its floor
        is a percentile: a shorter padding left the two sides of the seam cleaned apart).

        Parameters
        ----------
        n_frames : int
            At least 4 (at least 8 with ``loop``).
        rng : numpy.random.Generator
        foot_cleanup, compact, loop : bool
            As in :meth:`sample_checked`.

        Returns
        -------
        SampleReport
        """
        if loop and n_frames < 8:
            raise ValueError(f"a looping variant needs at least 8 frames, got {n_frames}")
        fps = 1.0 / self.structure_.frame_time
        extra = min(max(2, round(0.5 * fps)), n_frames // 2) if loop else 0
        skip = round(LOOP_SKIP_S * fps) if loop else 0
        total = skip + n_frames + extra
        seg = self.segment_frames()
        if total <= 1.5 * seg:
            frames, violation, rejected = self._draw_whole(total, rng, n_frames if loop else None)
            segments = [Segment(0, total, rejected, violation == 0.0)]
        else:
            frames, segments = self._draw_pieces(total, seg, rng, n_frames if loop else None)
        jm = self.structure_.n_modelled
        if loop:
            frames = self._close_loop(frames[skip:], n_frames, extra)
            # the skipped start and the overlap past the end are not in the variant
            segments = [
                replace(sg, begin=max(0, sg.begin - skip), end=min(sg.end - skip, n_frames))
                for sg in segments
            ]
        if self.heading_envelope:
            frames[1:, 6 * jm + 6] = np.diff(self._enveloped_heading(frames[1:, 6 * jm + 6]))
        pad = n_frames if loop else 0
        if pad:
            frames = np.concatenate([frames[-pad:], frames, frames[:pad]])
        motion = self.motion_from_frames(frames)
        if foot_cleanup:
            motion = clean_foot_contacts(
                motion,
                self.structure_,
                keep_pace_s=self.foot_pace_s,
                smooth_frames=self.foot_smooth_frames,
                ik=self.foot_ik,
                ik_smooth_frames=self.foot_ik_smooth_frames,
            )
        if pad:
            heading = float(frames[1 : pad + 1, 6 * jm + 6].sum())
            motion = _crop(motion, pad, pad + n_frames, heading)
        clip = to_clip(self.structure_, motion.local, motion.root_rot, motion.root_pos)
        clip = compact_clip(clip, self.structure_) if compact else clip
        return SampleReport(clip=clip, segments=segments, loop=loop)

    def heading_limits(self) -> tuple[float, float]:
        """The band (radians, relative to the start) that the envelope keeps a variant's slow
        heading in (``heading_band``)."""
        if self.heading_band == "abs":
            return -self.heading_range_, self.heading_range_
        if self.heading_band == "slow":
            lo, hi = self.heading_band_
            return lo, hi
        raise ValueError(f"heading_band must be 'slow' or 'abs', got {self.heading_band!r}")

    def _enveloped_heading(self, dyaw: FloatArray) -> FloatArray:
        """The heading (from 0) of the steps ``dyaw`` with the part of its slow component
        (Gaussian, σ :data:`HEADING_SLOW_S`) outside :meth:`heading_limits` removed; the slow
        heading is taken relative to its own value at frame 0, as the takes' band is."""
        from scipy.ndimage import gaussian_filter1d

        yaw = np.concatenate([[0.0], np.cumsum(dyaw)])
        slow = gaussian_filter1d(yaw, HEADING_SLOW_S / self.structure_.frame_time, mode="nearest")
        lo, hi = self.heading_limits()
        rel = slow - slow[0]
        out: FloatArray = yaw - (rel - np.clip(rel, lo, hi))
        return out

    def _draw_whole(
        self, n_frames: int, rng: np.random.Generator, cycle_frames: int | None
    ) -> tuple[FloatArray, float, int]:
        """Frame vectors of one draw that passes the acceptance test (or the closest of
        ``accept_retries + 1``), its violation and the rejected draws before it."""
        best: FloatArray | None = None
        best_violation = np.inf
        rejected = 0
        start, state = self._sample_start(n_frames, rng)
        for _ in range(max(0, self.accept_retries) + 1):
            # a rejected draw is redrawn from frame 4 on (the first three frames are kept)
            frames = start.copy()
            kin = {key: value.copy() for key, value in state.items()}
            if cycle_frames is None:
                raw = self._sample_rest(frames, kin, rng).frames
            else:
                betas = self._function(rng)
                xi = self._innovations(rng, n_frames)
                self._clock(frames, rng, cycle_frames)
                self._run_loop(frames, kin, xi, betas, 3, n_frames)
                raw = frames
            candidate = self._smoothed(raw)
            if self.accept_retries <= 0:
                return candidate, 0.0, 0
            violation = self.acceptance_violation(candidate)
            if violation < best_violation:
                best, best_violation = candidate, violation
            if violation == 0.0:
                break
            rejected += 1
        assert best is not None
        return best, float(best_violation), rejected - (0 if best_violation == 0.0 else 1)

    def _draw_pieces(
        self, n_frames: int, seg: int, rng: np.random.Generator, cycle_frames: int | None
    ) -> tuple[FloatArray, list[Segment]]:
        """Frame vectors of a long variant drawn and tested piece by piece (about ``seg``
        frames each; the last piece takes the remainder). A piece whose every draw fails sends
        the draw back to the piece before it (at most ``accept_backtrack`` times per variant):
        the state a piece starts from (its predecessor's last frames) can be one from which no
        draw reaches the takes' pace."""
        frames, motion = self._sample_start(n_frames, rng)
        self._clock(frames, rng, cycle_frames)
        betas = self._function(rng)
        raw = rng.standard_normal((n_frames, int(self._packed["out_off"][-1])))
        n_pieces = max(1, round(n_frames / seg))
        bounds = np.linspace(0, n_frames, n_pieces + 1).round().astype(int)
        bounds[0] = 3
        pieces = list(itertools.pairwise(bounds.tolist()))
        # the kinematic state each piece starts from (that of the frame before it)
        starts: list[dict[str, FloatArray]] = [
            {key: motion[key].copy() for key in ("world_r", "world_p")}
        ]
        segments: list[Segment] = []
        backtracks = 0
        carried = 0  # draws rejected in pieces drawn again after a backtrack
        i = 0
        while i < len(pieces):
            a, b = pieces[i]
            state = starts[i]
            accepted, rejected = self._draw_piece(frames, motion, raw, betas, rng, a, b, state)
            if not accepted and i > 0 and backtracks < self.accept_backtrack:
                backtracks += 1
                # every draw of this piece and the kept draw of the one before are rejected
                carried += rejected + segments.pop().rejected + 1
                del starts[i:]
                i -= 1
                continue
            rejected += carried - (0 if accepted else 1)
            segments.append(Segment(0 if a == 3 else a, b, rejected, accepted))
            carried = 0
            starts.append({key: motion[key].copy() for key in ("world_r", "world_p")})
            i += 1
        return self._smoothed(frames), segments

    def _draw_piece(
        self,
        frames: FloatArray,
        motion: dict[str, FloatArray],
        raw: FloatArray,
        betas: list[FloatArray],
        rng: np.random.Generator,
        a: int,
        b: int,
        state: dict[str, FloatArray],
    ) -> tuple[bool, int]:
        """Draw frames ``a`` to ``b − 1`` (in place, from the kinematic ``state`` of frame
        ``a − 1``) until one passes the acceptance test, at most ``accept_retries + 1`` times;
        the closest draw is kept if none does. Returns whether one passed and the draws
        rejected (counting the kept one if it failed)."""
        context = 8  # frames of noise before a piece that its colouring sees
        kept: FloatArray | None = None
        kept_raw: FloatArray | None = None
        kept_state: dict[str, FloatArray] = {}
        kept_end: dict[str, FloatArray] = {}
        best_violation = np.inf
        rejected = 0
        lo = max(0, a - context)
        xi = np.zeros_like(raw)
        for _ in range(max(0, self.accept_retries) + 1):
            motion["world_r"][:], motion["world_p"][:] = state["world_r"], state["world_p"]
            raw[a:b] = rng.standard_normal((b - a, raw.shape[1]))
            # not "wrap": the piece's last frames would be coloured by its context's noise
            xi[lo:b] = self._colour(raw[lo:b].copy(), mode="reflect")
            self._run_loop(frames, motion, xi, betas, a, b)
            if self.accept_retries <= 0:
                return True, 0
            piece = self._smoothed(frames[max(0, a - 1) : b])
            # not the amplitude: a piece continues the variant's state (measured: checking it
            # per piece moved no long variant's amplitude and cost the pace, docs)
            violation = self.acceptance_violation(piece, amplitude=False)
            if violation < best_violation:
                best_violation = violation
                kept, kept_raw = frames[a:b].copy(), raw[a:b].copy()
                kept_state = {k: motion[k][a:b].copy() for k in _KINEMATIC}
                kept_end = {k: motion[k].copy() for k in ("world_r", "world_p")}
            if violation == 0.0:
                return True, rejected
            rejected += 1
        if kept is not None and kept_raw is not None:
            # the closest draw, and its noise (the next piece's colouring sees its end)
            frames[a:b], raw[a:b] = kept, kept_raw
            for k in _KINEMATIC:
                motion[k][a:b] = kept_state[k]
            motion["world_r"][:], motion["world_p"][:] = kept_end["world_r"], kept_end["world_p"]
        return False, rejected

    def _close_loop(self, frames: FloatArray, n_frames: int, extra: int) -> FloatArray:
        """The first ``n_frames`` frame vectors, their first ``extra`` frames cross-faded from
        the frames drawn past the end (``n_frames`` onwards) into their own.

        Frame 0 is frame ``n_frames`` (the weight of the start is 0 there), so the step from
        the last frame across the seam, and the step after it, are steps of one draw; the
        blend to the start's own frames is a smoothstep over ``extra`` frames (rotations, root
        pose and motion; the clock has a whole number of cycles in ``n_frames``, so both are in
        phase).

        Parameters
        ----------
        frames : ndarray of shape (n_frames + extra, width)
        n_frames, extra : int

        Returns
        -------
        ndarray of shape (n_frames, width)
        """
        jm = self.structure_.n_modelled
        cols = np.r_[0 : 3 * jm, 6 * jm : 6 * jm + 7]
        out = frames[:n_frames].copy()
        u = np.arange(extra) / extra
        w = (u * u * (3.0 - 2.0 * u))[:, None]  # smoothstep, 0 at frame 0
        tail = frames[n_frames : n_frames + extra][:, cols]
        out[:extra, cols] = (1.0 - w) * tail + w * out[:extra, cols]
        return out

    # --- persistence ------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the fitted model to a versioned ``.npz`` bundle."""
        meta, arrays = self.structure_.to_bundle()
        for key, model in self.models_.items():
            arrays.update(model.to_arrays(f"m:{key}:"))
        for key, value in self.start_mean_.items():
            arrays[f"start_mean:{key}"] = value
            arrays[f"start_std:{key}"] = self.start_std_[key]
        coef = getattr(self, "anchor_coef_", None)
        if coef is not None:
            arrays["anchor_coef"] = coef
        meta.update(
            params=self.get_params(),
            starts=self.starts_,
            models=sorted(self.models_),
            train_seconds=self.train_seconds_,
            heading_range=self.heading_range_,
            heading_band=list(self.heading_band_),
            speed_range=list(self.speed_range_),
            pace_range=list(self.pace_range_),
            amplitude=self._amplitude_meta(),
            smoothness=[self.noise_frames_, self.smooth_frames_],
            phase_tempo=self.phase_tempo_.tolist(),
            phase_start=self.phase_start_.tolist(),
            n_training_frames=self.n_training_frames_,
        )
        return save_bundle(path, fmt=MODEL_FORMAT, version=MODEL_VERSION, meta=meta, arrays=arrays)

    def _amplitude_meta(self) -> dict[str, Any] | None:
        """The amplitude statistics for the bundle (None for a model loaded without them)."""
        amplitude_range = getattr(self, "amplitude_range_", None)
        if amplitude_range is None:
            return None
        return {
            "axis": self.amplitude_axis_.tolist(),
            "mean": self.amplitude_mean_.tolist(),
            "range": list(amplitude_range),
        }

    @classmethod
    def load(cls, path: str | Path) -> MotionSynthesisModel:
        """Read a bundle written by :meth:`save`.

        Raises
        ------
        ModelFileError
            Missing, corrupt, or of another format or version.
        """
        if not Path(path).is_file():
            raise ModelFileError("model file not found", file=path)
        try:
            meta, arrays = load_bundle(path, fmt=MODEL_FORMAT, version=MODEL_VERSION)
            # phase_harmonics and the phase anchor are newer than the bundle version: older
            # bundles had one harmonic and no anchor.
            model = cls(**{"phase_harmonics": 1, "phase_anchor": 0.0, **meta["params"]})
            s = Structure.from_bundle(meta, arrays)
            model.structure_ = s
            model.width_, model.units_ = _layout(s, model.phase_harmonics)
            model.models_ = {k: SLFM.from_arrays(arrays, f"m:{k}:") for k in meta["models"]}
            model.start_mean_ = {
                k.split(":", 1)[1]: np.asarray(v, dtype=np.float64)
                for k, v in arrays.items()
                if k.startswith("start_mean:")
            }
            model.start_std_ = {
                k.split(":", 1)[1]: np.asarray(v, dtype=np.float64)
                for k, v in arrays.items()
                if k.startswith("start_std:")
            }
            model.starts_ = [int(v) for v in meta["starts"]]
            model.train_seconds_ = float(meta["train_seconds"])
            model.n_training_frames_ = int(meta["n_training_frames"])
            model.heading_range_ = float(meta["heading_range"])
            band = meta.get("heading_band", [-model.heading_range_, model.heading_range_])
            model.heading_band_ = (float(band[0]), float(band[1]))
            lo, hi = meta["speed_range"]
            model.speed_range_ = (float(lo), float(hi))
            p_lo, p_hi = meta["pace_range"]
            model.pace_range_ = (float(p_lo), float(p_hi))
            amplitude = meta.get("amplitude")  # bundles before it: no amplitude check
            model.amplitude_range_ = None
            if amplitude is not None:
                model.amplitude_axis_ = np.asarray(amplitude["axis"], dtype=np.float64)
                model.amplitude_mean_ = np.asarray(amplitude["mean"], dtype=np.float64)
                a_lo, a_hi = amplitude["range"]
                model.amplitude_range_ = (float(a_lo), float(a_hi))
            model.noise_frames_, model.smooth_frames_ = map(float, meta["smoothness"])
            model.phase_tempo_ = np.asarray(meta["phase_tempo"], dtype=np.float64)
            model.phase_start_ = np.asarray(meta["phase_start"], dtype=np.float64)
            # bundles before the phase anchor: no mean cycle, the anchor stays off
            coef = arrays.get("anchor_coef")
            model.anchor_coef_ = None if coef is None else np.asarray(coef, dtype=np.float64)
            expected = {f"{u.name}/{st}" for u in model.units_ for st in (2, 3, 4)}
            expected |= {f"{u.name}/1" for u in model.units_ if u.anc.size}
            if set(model.models_) != expected or set(model.start_mean_) != {
                u.name for u in model.units_ if not u.anc.size
            }:
                raise ValueError("the bundle's models do not match its skeleton")
            model._pack()
        except ModelFileError:
            raise
        except (
            ValueError,
            KeyError,
            TypeError,
            IndexError,
            OSError,
            EOFError,
        ) as exc:  # load_bundle turns a truncated or foreign .npz into a ValueError
            raise ModelFileError(f"not a usable synthesis model ({exc})", file=path) from exc
        return model
