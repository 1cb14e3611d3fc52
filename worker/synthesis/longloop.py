"""Measures of long and looping variants (issue 16, Build point 3), against the takes' own.

Long variants (``mocap eval synthesis --long-factor K``: variants K × the takes' mean length):

- :func:`pace_by_part`: the mean horizontal pelvis speed of each tenth of a variant (cm/s), placed
  against the takes' range of whole-clip mean speeds;
- :func:`heading_drift_deg` and :func:`height_drift_cm`: the pelvis heading (unwrapped) and
  height averaged over the last tenth minus the same over the first tenth, beside the same figure
  of every take;
- :func:`redraws_by_part`: the acceptance test's rejected draws of the pieces of a variant that
  begin in each tenth (a long variant is drawn in take-long pieces,
  :meth:`~worker.synthesis.model.MotionSynthesisModel.sample_report`).

Looping variants (``--loop``): :func:`seam_jumps`, the pose and velocity change from a variant's
last frame to its first, over the takes' median frame-to-frame change of the same quantity
(:func:`seam_measures`). The
pose is every joint below the pelvis relative to the pelvis in the pelvis's heading frame, plus
the pelvis height (cm); its velocity the frame-to-frame change of that pose; the root velocity
the pelvis's horizontal step in its heading frame (cm per frame). A ratio of 1 is an ordinary
frame step; a pop is many times that.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np

from motion.clip import BvhClip, FloatArray
from motion.kinematics import global_transforms
from worker.synthesis.model import SampleReport
from worker.synthesis.realism import root_speed, spread_range, within
from worker.synthesis.representation import Structure, pelvis_world, yaw_matrix

PARTS = 10
"""A long variant's pace, drift and redraws are reported per tenth."""


def _heading(clip: BvhClip, s: Structure) -> FloatArray:
    rot, _ = pelvis_world(clip, s)
    fwd = rot @ s.forward_local
    return np.unwrap(np.arctan2(fwd[:, 0], fwd[:, 2]))


def _parts(n: int, parts: int) -> list[slice]:
    bounds = np.linspace(0, n, parts + 1).round().astype(int)
    return [slice(int(a), int(b)) for a, b in itertools.pairwise(bounds.tolist())]


def pace_by_part(clip: BvhClip, s: Structure, parts: int = PARTS) -> list[float]:
    """Mean horizontal pelvis speed (cm/s) of each of ``parts`` equal parts of a clip.

    Parameters
    ----------
    clip : BvhClip
        Of at least ``2 · parts`` frames, on the skeleton of ``s``.
    s : Structure
    parts : int

    Returns
    -------
    list of float
        ``parts`` speeds, first part first.
    """
    _, pos = pelvis_world(clip, s)
    step = np.linalg.norm(np.diff(pos[:, [0, 2]], axis=0), axis=1) * clip.fps
    return [float(step[p].mean()) for p in _parts(step.size, parts)]


def heading_drift_deg(clip: BvhClip, s: Structure, parts: int = PARTS) -> float:
    """Mean pelvis heading over the last ``1/parts`` of a clip minus that over the first, in
    degrees (signed; the heading unwrapped, so a full turn is 360)."""
    h = _heading(clip, s)
    p = _parts(h.size, parts)
    return float(np.degrees(h[p[-1]].mean() - h[p[0]].mean()))


def height_drift_cm(clip: BvhClip, s: Structure, parts: int = PARTS) -> float:
    """Mean pelvis height over the last ``1/parts`` of a clip minus that over the first, cm."""
    _, pos = pelvis_world(clip, s)
    p = _parts(pos.shape[0], parts)
    return float(pos[p[-1], 1].mean() - pos[p[0], 1].mean())


def redraws_by_part(report: SampleReport, n_frames: int, parts: int = PARTS) -> list[int]:
    """Rejected draws of the pieces of a variant that begin in each of ``parts`` equal parts."""
    out = [0] * parts
    for seg in report.segments:
        out[min(parts - 1, seg.begin * parts // max(1, n_frames))] += seg.rejected
    return out


def body_pose(clip: BvhClip, s: Structure) -> tuple[FloatArray, FloatArray]:
    """Per frame the pose and the root velocity of :mod:`this module <worker.synthesis.longloop>`.

    Returns
    -------
    pose : ndarray of shape (n_frames, 3 · n_subtree + 1)
        The pelvis subtree's joints relative to the pelvis in its heading frame, and the pelvis
        height (cm).
    root_velocity : ndarray of shape (n_frames - 1, 2)
        The pelvis's horizontal step from each frame to the next in the first one's heading
        frame (cm per frame).
    """
    _, wp = global_transforms(clip)
    p = wp[:, s.subtree] @ s.up.T * s.cm_per_unit
    _, pelvis = pelvis_world(clip, s)
    undo = yaw_matrix(-_heading(clip, s))  # (n, 3, 3)
    rel = np.einsum("fab,fjb->fja", undo, p - pelvis[:, None])
    pose = np.concatenate([rel.reshape(rel.shape[0], -1), pelvis[:, 1:2]], axis=1)
    step = np.diff(pelvis, axis=0)
    step[:, 1] = 0.0
    vel = np.einsum("fab,fb->fa", undo[:-1], step)[:, [0, 2]]
    return pose, vel


def frame_steps(clips: Sequence[BvhClip], s: Structure) -> dict[str, FloatArray]:
    """The clips' frame-to-frame changes over every frame of every clip: ``pose``
    ‖x(t+1) − x(t)‖, ``velocity`` ‖Δx(t+1) − Δx(t)‖ and ``root_velocity`` ‖v(t+2) − v(t)‖ (two
    steps apart, like the seam's, :func:`seam_jumps`)."""
    pose, vel, root = [], [], []
    for c in clips:
        x, v = body_pose(c, s)
        d = np.diff(x, axis=0)
        pose.append(np.linalg.norm(d, axis=1))
        vel.append(np.linalg.norm(np.diff(d, axis=0), axis=1))
        root.append(np.linalg.norm(v[2:] - v[:-2], axis=1))
    return {
        "pose": np.concatenate(pose),
        "velocity": np.concatenate(vel),
        "root_velocity": np.concatenate(root),
    }


def seam_jumps(clip: BvhClip, s: Structure) -> dict[str, float]:
    """The changes across the seam of a clip played in a loop (last frame, then the first).

    Returns
    -------
    dict
        ``pose``: ‖x(0) − x(n−1)‖; ``velocity``: the larger of ‖(x(0) − x(n−1)) −
        (x(n−1) − x(n−2))‖ and ‖(x(1) − x(0)) − (x(0) − x(n−1))‖; ``root_velocity``:
        ‖v(0) − v(n−2)‖, the first step against the last (the root's step across the seam is
        the player's to choose, so these two are two steps apart). In the units of
        :func:`body_pose`.
    """
    x, v = body_pose(clip, s)
    seam = x[0] - x[-1]
    return {
        "pose": float(np.linalg.norm(seam)),
        "velocity": float(
            max(np.linalg.norm(seam - (x[-1] - x[-2])), np.linalg.norm((x[1] - x[0]) - seam))
        ),
        "root_velocity": float(np.linalg.norm(v[0] - v[-1])),
    }


def seam_measures(
    train: Sequence[BvhClip], variants: Sequence[BvhClip], s: Structure
) -> dict[str, Any]:
    """Seam jumps of ``variants`` over the takes' median frame-to-frame change.

    Returns
    -------
    dict
        Per quantity (``pose``, ``velocity``, ``root_velocity``): ``ratios`` (one per variant),
        ``max``, ``median``, ``takes_p95`` / ``takes_p99``, the takes' 95th / 99th percentile
        change over their median (how large an ordinary step of the takes gets), and
        ``variants_p99``, the same of the variants' own steps inside them (still over the takes'
        median): a seam above the takes' p99 but not above that is no larger than the
        variants' ordinary steps.
    """
    steps = frame_steps(train, s)
    own = frame_steps(variants, s)
    jumps = [seam_jumps(c, s) for c in variants]
    out: dict[str, Any] = {}
    for key, values in steps.items():
        med = float(np.median(values))
        ratios = [j[key] / med for j in jumps]
        out[key] = {
            "ratios": ratios,
            "max": max(ratios),
            "median": float(np.median(ratios)),
            "takes_p95": float(np.percentile(values, 95)) / med,
            "takes_p99": float(np.percentile(values, 99)) / med,
            "variants_p99": float(np.percentile(own[key], 99)) / med,
        }
    return out


def long_measures(
    train: Sequence[BvhClip],
    reports: Sequence[SampleReport],
    s: Structure,
    parts: int = PARTS,
) -> dict[str, Any]:
    """Pace per tenth, heading and height drift and redraws per tenth of long variants.

    Parameters
    ----------
    train : sequence of BvhClip
        The takes.
    reports : sequence of SampleReport
        The long variants, with their acceptance records.
    s : Structure
    parts : int

    Returns
    -------
    dict
        ``pace_cm_s``: ``by_part`` (per part: min, max, mean over the variants), ``variants``
        (per variant, the list of part speeds), ``training`` (the takes' range of whole-clip
        mean speeds), ``share_in_range`` (of every part of every variant within the takes'
        range ±5 %), ``last_over_first`` (mean over variants of the last part's speed over the
        first's); ``heading_drift_deg`` and ``height_drift_cm``: ``variants`` and ``training``
        (the same figure of every take; ``max_abs`` of both); ``redraws``: ``by_part`` (summed
        over variants), ``per_piece`` first and second half, ``pieces``, ``unaccepted_pieces``.
    """
    clips = [r.clip for r in reports]
    pace = [pace_by_part(c, s, parts) for c in clips]
    arr = np.asarray(pace)
    speed_t = [root_speed(c, s) for c in train]
    head_v = [heading_drift_deg(c, s, parts) for c in clips]
    head_t = [heading_drift_deg(c, s, parts) for c in train]
    height_v = [height_drift_cm(c, s, parts) for c in clips]
    height_t = [height_drift_cm(c, s, parts) for c in train]
    redraws = np.sum(
        [redraws_by_part(r, c.n_frames, parts) for r, c in zip(reports, clips, strict=True)], axis=0
    )
    pieces = [len(r.segments) for r in reports]
    first = [sg for r in reports for sg in r.segments if sg.begin * 2 < r.clip.n_frames]
    second = [sg for r in reports for sg in r.segments if sg.begin * 2 >= r.clip.n_frames]

    def per_piece(segs: list[Any]) -> float:
        return float(np.mean([sg.rejected for sg in segs])) if segs else 0.0

    def drift(v: list[float], t: list[float]) -> dict[str, Any]:
        return {
            "variants": v,
            "training": t,
            "max_abs_variants": float(np.max(np.abs(v))),
            "max_abs_training": float(np.max(np.abs(t))),
        }

    return {
        "variants": len(clips),
        "seconds": float(np.mean([c.n_frames / c.fps for c in clips])),
        "parts": parts,
        "pace_cm_s": {
            "by_part": [
                {"min": float(col.min()), "max": float(col.max()), "mean": float(col.mean())}
                for col in arr.T
            ],
            "variants": pace,
            "training": spread_range(speed_t),
            "share_in_range": within(arr.ravel().tolist(), min(speed_t), max(speed_t), 0.05),
            "last_over_first": float(np.mean(arr[:, -1] / np.maximum(arr[:, 0], 1e-9))),
        },
        "heading_drift_deg": drift(head_v, head_t),
        "height_drift_cm": drift(height_v, height_t),
        "redraws": {
            "by_part": [int(v) for v in redraws],
            "per_piece_first_half": per_piece(first),
            "per_piece_second_half": per_piece(second),
            "pieces": int(sum(pieces)),
            "unaccepted_pieces": int(sum(not sg.accepted for r in reports for sg in r.segments)),
        },
    }


def realism_summary(realism: dict[str, Any]) -> dict[str, Any]:
    """The set-level figures of :func:`~worker.synthesis.evaluation.realism_measures` that the
    targets read: ``share_in_range`` (of the variants' mean speeds within the takes' range
    ±5 %), ``pca1_std_ratio`` and ``jerk_ratio`` (means over the variants, each over the takes'
    mean), ``foot_slide_cm_per_s`` (``variants`` and ``training`` means), ``copied`` (the
    variants' longest copied stretch and the takes' own longest between each other) and
    ``two_sample`` (the classifier's accuracy, variants against takes, and takes against
    takes)."""
    slide = realism["foot_slide_cm_per_s"]
    copies = realism["longest_copied_stretch"]
    two = realism["two_sample"]
    return {
        "share_in_range": realism["root_speed_cm_s"]["share_in_range"],
        "pca1_std_ratio": float(np.mean(realism["pca1_std_ratio"]["variants"])),
        "jerk_ratio": float(np.mean(realism["jerk_ratio"]["variants"])),
        "foot_slide_cm_per_s": {
            "variants": float(np.mean(slide["variants"])),
            "training": slide["training"]["mean"],
        },
        "copied": {"variants": copies["max_variants"], "takes": copies["training"]["max"]},
        "two_sample": {
            "variants": two["variants"]["accuracy"],
            "takes_vs_takes": two["takes_vs_takes"]["accuracy"],
        },
    }


def _issue_targets(measures: dict[str, Any]) -> dict[str, bool]:
    """Issue 16's targets other than the pace, on a set's ``summary``, ``variation`` and
    ``class_kept`` (:func:`~worker.synthesis.evaluation._set_measures`)."""
    r = measures["summary"]
    slide, copied = r["foot_slide_cm_per_s"], r["copied"]
    variation = measures["variation"]
    two = r["two_sample"]["variants"]
    return {
        "pca1_std_ratio_ge_0.95": r["pca1_std_ratio"] >= 0.95,
        "jerk_ratio_0.85_1.15": 0.85 <= r["jerk_ratio"] <= 1.15,
        "foot_slide_le_training": slide["variants"] <= slide["training"],
        "variation_ge_1.2x_training": variation is not None
        and bool(np.isfinite(variation))
        and variation >= 1.2 * measures["variation_training"],
        "copied_le_takes_longest": copied["variants"] <= copied["takes"],
        "class_kept_1": measures["class_kept"] == 1.0,
        "two_sample_le_0.65": two is not None and bool(two <= 0.65),
    }


def long_targets(long: dict[str, Any]) -> dict[str, bool]:
    """Build point 3's targets for long variants (docs/synthesis.md), on the merged
    :func:`long_measures` and set measures (``summary``, ``variation``, ``class_kept``) of
    ``mocap eval synthesis --long-factor``: every tenth's pace within the takes' range ±5 %, no
    drift beyond the takes' own (heading: the largest of the takes' first-to-last-tenth turns
    plus 5°; height: the takes' largest plus 2 cm), redraws per piece in the second half at
    most 1.5 × the first half's + 0.1, and issue 16's other targets."""
    head, height, red = long["heading_drift_deg"], long["height_drift_cm"], long["redraws"]
    return {
        "pace_all_parts_in_range_5pc": long["pace_cm_s"]["share_in_range"] == 1.0,
        "heading_drift_le_takes_plus_5deg": head["max_abs_variants"]
        <= head["max_abs_training"] + 5.0,
        "height_drift_le_takes_plus_2cm": height["max_abs_variants"]
        <= height["max_abs_training"] + 2.0,
        "redraws_not_growing": red["per_piece_second_half"]
        <= 1.5 * red["per_piece_first_half"] + 0.1,
        **_issue_targets(long),
    }


def loop_targets(seams: dict[str, Any], loop: dict[str, Any]) -> dict[str, bool]:
    """``--loop``'s targets: every seam's pose and velocity jumps within the takes' own 99th
    percentile frame-to-frame change (a seam no larger than a take's large ordinary step), every
    loop's mean speed within the takes' range ±5 %, and issue 16's other targets (``loop``: the
    set measures, ``summary``, ``variation`` and ``class_kept``)."""
    out = {f"seam_{k}_le_takes_p99": seams[k]["max"] <= seams[k]["takes_p99"] for k in seams}
    out["speed_all_in_range_5pc"] = loop["summary"]["share_in_range"] == 1.0
    out.update(_issue_targets(loop))
    return out
