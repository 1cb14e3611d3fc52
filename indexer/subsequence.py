"""Subsequence search: the stretches of long library clips that move most like a query.

A hit is ``(clip, start, length, score)``: the query compared by banded DTW
(:func:`indexer.band_dtw.stretch_distances`) with stretches of the clip of a few lengths around
its own (``scales`` × the query's length), starting every ``hop_s`` seconds. A clip at most
``whole_ratio`` × the query's length is compared whole, as whole-clip ranking does, and its hit
spans the clip. The stretches of one clip that overlap are merged into the best of them (its
start, end and score; ``merged`` counts the others), so that one moment yields one hit.

Large libraries first pick the stretches that DTW compares. Every stretch of the exhaustive
scan gets a segment cost (:meth:`StretchSearch.candidates`): the squared distance of the
stretch's segment means (read from running sums of the stored codes) to the query's, the query
turned to the stretch's facing bin and the stretch's stance centred on itself, as the DTW does;
a coarse cost (4 segments, 8 leading codes) over every stretch, a fine one (12 segments, every
code) over the ``coarse_pool`` best, then DTW of the ``pool`` best. A body-part query's costs
are of the codes times the part's metric (the DTW's step cost on the part), turned to their
principal axes (:meth:`StretchSearch.part_transform`). A library of at most
``exact_up_to_frames`` frames is scanned whole. (The windows of :class:`Windowing`, recorded
beside the bundle in ``subsequence.json`` + ``subsequence.npz`` by ``mocap index build
--subsequence``, record the windowing; they were the first stage before the segment costs and
are not read by :meth:`StretchSearch.search`.)
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from indexer.band_dtw import SequenceStore
from indexer.errors import BundleError
from indexer.features import LEG_COLUMNS
from indexer.sequences import SequenceEncoder, resample
from indexer.subsequence_kernels import (
    COARSE_DIMS,
    COARSE_SEGMENTS,
    SegmentStage,
    running_sums,
    segment_means,
    stretch_dtw,
    stretch_spreads,
)
from motion import skeleton
from motion.normalise import NormalisedMotion

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
SIDECAR_JSON = "subsequence.json"
SIDECAR_ARRAYS = "subsequence.npz"
SIDECAR_FORMAT = "mocap-subsequence"
SIDECAR_VERSION = 1
_GATED = 1e6
FINE_SEGMENTS = 12
"""Segment means of the fine first-stage cost (every code)."""
PART_STAGES = 2
"""Body parts whose segment-cost stages a searcher keeps (≈ 0.4 kB per frame each)."""


class ExtendedSteps(Protocol):
    """A weighted step cost (:mod:`indexer.weighted_steps`): reliability or a body part."""

    @property
    def basis(self) -> FloatArray: ...

    def extend(self, sequence: NDArray[Any]) -> FloatArray: ...

    def step_weights(self, n_components: int) -> FloatArray: ...


@dataclass(frozen=True)
class SubsequenceParams:
    """Settings of subsequence search.

    Attributes
    ----------
    scales : tuple of float
        Stretch lengths compared, as multiples of the query's length.
    hop_s : float
        Seconds between the starts of consecutive stretches.
    window_s : float
        Half-width of the DTW band (seconds) within a stretch.
    whole_ratio : float
        Clips at most this many times the query's length are compared whole.
    exact_up_to_frames : int
        Libraries of at most this many sequence frames (15 fps: 100,000 ≈ 1.9 h) are scanned
        whole; larger ones go through the segment costs' first stage.
    coarse_pool : int
        First stage of a query on a large library (a body part's on its codes, see
        :meth:`StretchSearch.part_transform`): every stretch gets a coarse segment cost
        (:data:`COARSE_SEGMENTS` segment means of its first :data:`COARSE_DIMS` codes against
        the query's, turned to its facing and centred on its stance); the ``coarse_pool``
        best get a fine one (:data:`FINE_SEGMENTS` segments, every code).
    pool : int
        The stretches of the best fine segment costs compared by DTW.
    facing_bin_deg : float or None
        Turn the query about the vertical to the mean facing of each stretch, in bins of this
        many degrees (None: compare as normalised). A long take's frames keep the facing of
        its first frame removed, a query its own: the same action inside a take faces where
        the actor faced then (UTKinect: a segment's first frame and its recording's differ by
        21° in the median, up to 85°).
    centre_stretches : bool
        Centre the legs' stance of each stretch on the stretch itself, as the query's is
        centred on the query (:mod:`indexer.subsequence_kernels`), instead of on the whole
        take; needs the searcher's ``centre`` (an encoder with ``stance_centring``).
    refine : bool
        Re-fit each hit's start and length frame by frame (±1 hop, ±10 % length).
    extend : float
        Widen each hit over the overlapping stretches that score within ``1 + extend`` times
        its own score (:func:`merge_hits`).
    plateau : float
        Rank later a hit on a broad plateau of near-equal stretches (idle or generic periodic
        motion, where the query matches everywhere about as well): the best
        ``plateau_candidates`` hits are re-ranked by ``score · (1 + plateau · ln(1 + x))``,
        x the share (%) of the hit's neighbourhood scoring within ``1 + plateau_within`` times
        its score (:func:`plateau_share`). The neighbourhood is every stretch of the scan's
        grid (its starts and lengths) that overlaps the hit, the hit itself left out, scored
        by DTW whether or not the first stage kept it, so x means the same for a scanned and
        a staged library. 0: off. Hits compared whole have no neighbourhood (x = 0).
    plateau_within : float
    plateau_candidates : int
    consensus : float
        Move each hit's start and end to the median start and end of its neighbourhood's
        stretches (the hit among them) that score within ``1 + consensus`` times its score
        and overlap it with IoU ≥ ``consensus_iou`` (over a periodic action the DTW cost is
        flat, so the best start alone is arbitrary). 0: off.
    consensus_iou : float
    stillness : float
        Rank later a stretch that moves less than the query (an idle or nearly still stretch,
        which squared-step DTW finds close to many queries): every DTW distance of a
        whole-body query is multiplied by ``max(1, σ_q / σ_s) ** stillness``, σ² the total
        variance of the codes about their own mean over the query (σ_q) and over the stretch
        (σ_s, from running sums of the stored codes and their squared norms; the stance
        centring is a constant offset and leaves it unchanged). Applied wherever DTW scores a
        stretch (the scan, a first stage's pool, the plateau neighbourhoods, ``refine``) and
        on the fine segment costs that pick the large-library path's pool. 0: off; body-part
        queries are not weighted.
    """

    scales: tuple[float, ...] = (0.7, 0.85, 1.0, 1.2, 1.45)
    hop_s: float = 0.2
    window_s: float = 0.4
    whole_ratio: float = 1.5
    exact_up_to_frames: int = 100_000
    coarse_pool: int = 40_000
    pool: int = 4_000
    facing_bin_deg: float | None = 15.0
    centre_stretches: bool = True
    refine: bool = False
    extend: float = 0.0
    plateau: float = 0.12
    plateau_within: float = 0.2
    plateau_candidates: int = 12
    consensus: float = 0.02
    consensus_iou: float = 0.3
    stillness: float = 0.3

    def validate(self) -> None:
        if not self.scales or any(not (0.1 <= s <= 10.0) for s in self.scales):
            raise ValueError(f"scales must be in [0.1, 10], got {self.scales!r}")
        if not (0.0 < self.hop_s <= 10.0) or not (0.0 <= self.window_s <= 10.0):
            raise ValueError(f"hop_s in (0, 10] and window_s in [0, 10], got {self}")
        if not self.whole_ratio >= 1.0 or self.exact_up_to_frames < 0:
            raise ValueError(f"whole_ratio ≥ 1, exact_up_to_frames ≥ 0: {self}")
        if self.pool < 1 or self.coarse_pool < self.pool:
            raise ValueError(f"pool ≥ 1 and coarse_pool ≥ pool: {self}")
        if self.plateau < 0 or self.plateau_within < 0 or self.plateau_candidates < 1:
            raise ValueError(f"plateau ≥ 0, plateau_within ≥ 0, plateau_candidates ≥ 1: {self}")
        if self.consensus < 0 or not (0.0 <= self.consensus_iou <= 1.0):
            raise ValueError(f"consensus ≥ 0 and consensus_iou in [0, 1]: {self}")
        if not (0.0 <= self.stillness <= 10.0):
            raise ValueError(f"stillness in [0, 10]: {self}")


@dataclass(frozen=True)
class Windowing:
    """How long clips are cut into first-stage windows (recorded in ``subsequence.json``).

    Attributes
    ----------
    lengths_s : tuple of float
        Window lengths in seconds (a geometric series: every query length has one within
        ×1.25 of it).
    hop_fraction : float
        Starts every ``hop_fraction`` × the window's length (and one ending at the clip's end).
    keyframes : int
        Instants of a window's embedding.
    fps : float
        Rate of the sequences (the sequence encoder's ``target_fps``).
    """

    lengths_s: tuple[float, ...] = (1.0, 1.5, 2.25, 3.4, 5.1, 7.6, 11.4, 17.1)
    hop_fraction: float = 0.25
    keyframes: int = 8
    fps: float = 15.0

    def windows(self, n_frames: int) -> list[tuple[int, int]]:
        """(start, length) in frames of every window of a clip of ``n_frames``."""
        out: list[tuple[int, int]] = []
        for length_s in self.lengths_s:
            length = max(2, round(length_s * self.fps))
            if length > n_frames:
                continue
            hop = max(1, round(self.hop_fraction * length))
            starts = list(range(0, n_frames - length + 1, hop))
            if starts[-1] != n_frames - length:
                starts.append(n_frames - length)
            out.extend((s, length) for s in starts)
        return out

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "lengths_s": list(self.lengths_s)}


def window_embedding(sequence: NDArray[Any], keyframes: int) -> NDArray[np.float32]:
    """A stretch's first-stage vector: its codes at ``keyframes`` even instants, over √T."""
    seq = np.asarray(sequence, dtype=np.float64)
    instants = np.linspace(0.0, seq.shape[0] - 1, keyframes)
    lo = np.floor(instants).astype(np.int64)
    hi = np.minimum(lo + 1, seq.shape[0] - 1)
    w = (instants - lo)[:, None]
    sampled = seq[lo] * (1.0 - w) + seq[hi] * w
    out: NDArray[np.float32] = (sampled.ravel() / math.sqrt(keyframes)).astype(np.float32)
    return out


@dataclass
class WindowIndex:
    """Every window of a library: its sequence row, start, length (frames) and embedding."""

    windowing: Windowing
    rows: IntArray
    starts: IntArray
    lengths: IntArray
    embeddings: NDArray[np.float32]

    @classmethod
    def build(cls, store: SequenceStore, windowing: Windowing) -> WindowIndex:
        rows, starts, lengths, vectors = [], [], [], []
        sizes = np.diff(store.offsets) // max(store.dims, 1)
        for r, m in enumerate(sizes.tolist()):
            seq = store.flat[store.offsets[r] : store.offsets[r + 1]].reshape(m, store.dims)
            for s, length in windowing.windows(m):
                rows.append(r)
                starts.append(s)
                lengths.append(length)
                vectors.append(window_embedding(seq[s : s + length], windowing.keyframes))
        dim = windowing.keyframes * store.dims
        return cls(
            windowing=windowing,
            rows=np.asarray(rows, dtype=np.int64),
            starts=np.asarray(starts, dtype=np.int64),
            lengths=np.asarray(lengths, dtype=np.int64),
            embeddings=(
                np.stack(vectors) if vectors else np.zeros((0, dim), dtype=np.float32)
            ).astype(np.float32),
        )

    def __len__(self) -> int:
        return int(self.rows.shape[0])


def bundle_identity(manifest: dict[str, Any]) -> dict[str, str]:
    """What a sidecar was computed from: the checksums of the bundle's ids and sequences."""
    files = manifest.get("files", {})
    return {
        name: str(files.get(name, {}).get("sha256", ""))
        for name in ("ids.npy", "arrays/sequence.bin")
    }


def write_sidecar(index_dir: Path, windows: WindowIndex, manifest: dict[str, Any]) -> Path:
    """Record the windowing and the windows beside a committed bundle (atomic replace).

    The file is not part of the bundle's manifest: a rebuild or ``index add`` swaps in a new
    directory without it, and :func:`read_sidecar` refuses one whose bundle checksums differ.
    """
    arrays = index_dir / SIDECAR_ARRAYS
    tmp = index_dir / (SIDECAR_ARRAYS + ".tmp")
    with tmp.open("wb") as fh:
        np.savez(
            fh,
            rows=windows.rows,
            starts=windows.starts,
            lengths=windows.lengths,
            embeddings=windows.embeddings,
        )
    digest = hashlib.sha256(tmp.read_bytes()).hexdigest()
    os.replace(tmp, arrays)
    meta = {
        "format": SIDECAR_FORMAT,
        "version": SIDECAR_VERSION,
        "windowing": windows.windowing.as_dict(),
        "windows": len(windows),
        "bundle": bundle_identity(manifest),
        "arrays": {"file": SIDECAR_ARRAYS, "sha256": digest},
    }
    path = index_dir / SIDECAR_JSON
    tmp_json = index_dir / (SIDECAR_JSON + ".tmp")
    tmp_json.write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp_json, path)
    return path


def read_sidecar(index_dir: Path, manifest: dict[str, Any]) -> WindowIndex | None:
    """The windows recorded beside the bundle, or None when there are none or they are stale.

    Raises :class:`indexer.errors.BundleError` for a sidecar that is unreadable or damaged.
    """
    path = index_dir / SIDECAR_JSON
    if not path.is_file():
        return None
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
        if meta.get("format") != SIDECAR_FORMAT or meta.get("version") != SIDECAR_VERSION:
            raise ValueError(f"not a {SIDECAR_FORMAT} v{SIDECAR_VERSION} file")
        if meta.get("bundle") != bundle_identity(manifest):
            return None  # written for another version of the bundle
        w = meta["windowing"]
        windowing = Windowing(
            lengths_s=tuple(float(x) for x in w["lengths_s"]),
            hop_fraction=float(w["hop_fraction"]),
            keyframes=int(w["keyframes"]),
            fps=float(w["fps"]),
        )
        raw = (index_dir / SIDECAR_ARRAYS).read_bytes()
        if hashlib.sha256(raw).hexdigest() != meta["arrays"]["sha256"]:
            raise ValueError(f"{SIDECAR_ARRAYS} does not match its checksum")
        with np.load(index_dir / SIDECAR_ARRAYS) as data:
            windows = WindowIndex(
                windowing=windowing,
                rows=np.asarray(data["rows"], dtype=np.int64),
                starts=np.asarray(data["starts"], dtype=np.int64),
                lengths=np.asarray(data["lengths"], dtype=np.int64),
                embeddings=np.asarray(data["embeddings"], dtype=np.float32),
            )
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise BundleError(f"unreadable subsequence windows: {exc}", path=path) from exc
    return windows


@dataclass(frozen=True)
class FacingQuery:
    """A query that can be turned: its mean facing (radians) and its sequence turned by an
    angle about the vertical (:func:`rotate_motion` then the encoder)."""

    yaw: float
    encode: Callable[[float], NDArray[Any]]


def shoulder_facing(positions: NDArray[Any]) -> FloatArray:
    """Facing about +Y per frame (radians, 0 facing +Z) from the shoulder line alone.

    Not :func:`motion.normalise.facing_yaw`'s hips and shoulders: the features may centre the
    legs' stance (``stance_centring``), so decoded hips no longer span the pelvis.
    """
    i = skeleton.INDEX
    across = positions[:, i["ShoulderLeft"], ::2] - positions[:, i["ShoulderRight"], ::2]
    return np.asarray(np.arctan2(-across[:, 1], across[:, 0]), dtype=np.float64)


def mean_facing(motion: NormalisedMotion) -> float:
    """The circular mean of a motion's facing over its frames (radians, shoulder line)."""
    return float(np.angle(np.exp(1j * shoulder_facing(motion.positions)).sum()))


def rotate_motion(motion: NormalisedMotion, angle: float) -> NormalisedMotion:
    """The motion turned by ``angle`` radians about +Y (its facing grows by ``angle``)."""
    c, s = math.cos(angle), math.sin(angle)

    def turn(p: FloatArray) -> FloatArray:
        out = np.array(p, dtype=np.float64, copy=True)
        out[..., 0] = c * p[..., 0] + s * p[..., 2]
        out[..., 2] = -s * p[..., 0] + c * p[..., 2]
        return out

    return replace(
        motion, positions=turn(motion.positions), root_trajectory=turn(motion.root_trajectory)
    )


def stance_centre(encoder: SequenceEncoder) -> FloatArray | None:
    """``s · C_legs C_legsᵀ`` (d, d) of an encoder that centres the legs' stance, else None.

    See :mod:`indexer.subsequence_kernels`: the code-space offset that centres a stretch's
    stance on the stretch is ``(c̄_stretch − c̄_take) @`` this.
    """
    s = float(getattr(encoder, "stance_centring", 0.0) or 0.0)
    if s <= 0.0:
        return None
    legs = np.asarray(encoder.components_, dtype=np.float64)[:, LEG_COLUMNS]
    out: FloatArray = s * (legs @ legs.T)
    return out


class TurnableQuery:
    """A query's sequence turned about the vertical by any angle, without re-reading it.

    The frame features are linear in the joint positions per joint (root-relative positions
    and velocities, and a root velocity of the clip's frame) or do not depend on the facing
    (a root velocity in the travel or heading frame; the stance centring and the saturations
    act on lengths), so turning the motion turns each 3-vector of its features: the features
    are computed once, and each angle costs a small rotation and the projection, as
    :meth:`indexer.sequences.SequenceEncoder.sequence` projects (checked against it in the
    tests).
    """

    def __init__(self, encoder: SequenceEncoder, motion: NormalisedMotion) -> None:
        self.encoder = encoder
        features = encoder.features
        self.frames = resample(features(motion), motion.fps, encoder.target_fps)
        triples = [range(0, 60)]
        at = 60
        if features.root_velocity:
            if features.velocity_frame == "clip":
                triples.append(range(60, 63))
            at = 63
        if features.joint_velocity_s > 0:
            triples.append(range(at, at + 60))
        cols = np.concatenate([np.asarray(t, dtype=np.int64) for t in triples])
        self.x, self.z = cols[0::3], cols[2::3]
        self.partial: NDArray[np.bool_] | None = None
        self.weights: FloatArray | None = None
        if encoder.weigh_reliability:
            w = resample(features.weights(motion), motion.fps, encoder.target_fps)
            partial: NDArray[np.bool_] = np.asarray((w < 1.0).any(axis=1))
            if partial.any():
                self.partial, self.weights = partial, w[partial]

    def sequence(self, angle: float) -> NDArray[np.float32]:
        """The query's sequence turned by ``angle`` radians about +Y, shape (n, d)."""
        c, s = math.cos(angle), math.sin(angle)
        f = self.frames.copy()
        x, z = self.frames[:, self.x], self.frames[:, self.z]
        f[:, self.x] = c * x + s * z
        f[:, self.z] = -s * x + c * z
        centred = f - self.encoder.mean_
        projected = centred @ self.encoder.components_.T
        if self.partial is not None and self.weights is not None:
            projected[self.partial] = self.encoder._weighted_projection(
                centred[self.partial], self.weights
            )
        return np.ascontiguousarray(projected, dtype=np.float32)


@dataclass(frozen=True)
class StretchHit:
    """One stretch of a library sequence: its row, first frame, length (frames) and distance."""

    row: int
    start: int
    length: int
    score: float
    whole: bool = False
    merged: int = 0


@dataclass
class StretchSearch:
    """Subsequence search over the sequences of a :class:`SequenceStore`.

    Parameters
    ----------
    store : SequenceStore
    fps : float
        Rate of the sequences.
    params : SubsequenceParams
    squared : bool
        Squared step costs (as the whole-clip re-ranking).
    decode : (mean, components), optional
        The sequence encoder's PCA (features ≈ mean + codes @ components, the first 60 being
        the joints): the stretches' facing is read from the decoded poses.
    centre : ndarray of shape (d, d), optional
        ``s · M`` of :mod:`indexer.subsequence_kernels` (:func:`stance_centre`): with
        ``params.centre_stretches``, each stretch's stance is centred on the stretch.
    """

    store: SequenceStore
    fps: float
    params: SubsequenceParams = field(default_factory=SubsequenceParams)
    squared: bool = True
    decode: tuple[FloatArray, FloatArray] | None = None
    centre: FloatArray | None = None

    def __post_init__(self) -> None:
        self.params.validate()
        self.sizes = np.diff(self.store.offsets) // max(self.store.dims, 1)
        self._facing: dict[int, NDArray[np.complex128]] = {}
        self._sums: tuple[FloatArray, IntArray, FloatArray] | None = None
        self._stages: tuple[SegmentStage, SegmentStage] | None = None
        self._part_stages: dict[bytes, tuple[FloatArray, SegmentStage, SegmentStage]] = {}
        self._facing_stage: tuple[FloatArray, FloatArray] | None = None
        self._square_sums: FloatArray | None = None

    def centring(self) -> tuple[FloatArray, IntArray, FloatArray, FloatArray] | None:
        """The kernel's centring arguments, or None when stretches are not centred."""
        if not self.params.centre_stretches or self.centre is None:
            return None
        return (*self.code_sums(), self.centre)

    def code_sums(self) -> tuple[FloatArray, IntArray, FloatArray]:
        """The store's :func:`running_sums` (sums, where each row's begin, row means), built
        on first use."""
        if self._sums is None:
            self._sums = running_sums(self.store.flat, self.store.offsets, self.store.dims)
        return self._sums

    def spread(self, rows: IntArray, starts: IntArray, lengths: IntArray) -> FloatArray:
        """σ² of every stretch: the total variance of its codes about their own mean."""
        sums, sum_offsets, _ = self.code_sums()
        if self._square_sums is None:
            # running sums of the frames' squared norms, laid out as ``sums`` (one row at a
            # time: no float64 copy of the whole store)
            squares = np.zeros(sums.shape[0])
            offsets = self.store.offsets
            for r, m in enumerate(self.sizes.tolist()):
                at = int(sum_offsets[r])
                block = np.asarray(self.store.flat[offsets[r] : offsets[r + 1]], dtype=np.float64)
                block = block.reshape(m, self.store.dims)
                np.cumsum(np.einsum("ij,ij->i", block, block), out=squares[at + 1 : at + 1 + m])
            self._square_sums = squares
        return stretch_spreads(sums, self._square_sums, sum_offsets[rows] + starts, lengths)

    def stillness_weights(
        self, query: FloatArray, rows: IntArray, starts: IntArray, lengths: IntArray
    ) -> FloatArray:
        """``max(1, σ_q / σ_s) ** stillness`` of every stretch (:attr:`SubsequenceParams.
        stillness`; all ones when it is 0)."""
        p = self.params.stillness
        if p <= 0 or rows.shape[0] == 0:
            return np.ones(rows.shape[0])
        q = float(np.var(np.asarray(query, dtype=np.float64), axis=0).sum())
        s = self.spread(rows, starts, lengths)
        ratio = np.maximum(1.0, q / np.maximum(s, 1e-12 * max(q, 1e-300)))
        out: FloatArray = ratio ** (0.5 * p)
        return out

    def stretch_facing(self, rows: IntArray, starts: IntArray, lengths: IntArray) -> FloatArray:
        """The mean facing (radians) of every stretch, from the sequences' decoded poses."""
        out = np.empty(rows.shape[0])
        for r in np.unique(rows).tolist():
            csum = self._facing_sums(r)
            sel = np.flatnonzero(rows == r)
            s, n = starts[sel], lengths[sel]
            out[sel] = np.angle(csum[s + n] - csum[s])
        return out

    def _facing_sums(self, row: int) -> NDArray[np.complex128]:
        cached = self._facing.get(row)
        if cached is None:
            if self.decode is None:
                raise ValueError("facing needs the sequence encoder's mean and components")
            mean, components = self.decode
            m = int(self.sizes[row])
            codes = np.asarray(
                self.store.flat[self.store.offsets[row] : self.store.offsets[row + 1]],
                dtype=np.float64,
            ).reshape(m, self.store.dims)
            features = mean[None, :] + codes @ components
            yaw = shoulder_facing(features[:, :60].reshape(m, 20, 3))
            cached = np.concatenate([[0j], np.cumsum(np.exp(1j * yaw))])
            self._facing[row] = cached
        return cached

    def segment_stages(
        self, root: FloatArray | None = None
    ) -> tuple[SegmentStage, SegmentStage, FloatArray | None]:
        """The running sums the coarse and the fine segment costs read (built on first use,
        kept), and the codes' transform they are of (None: the codes themselves).

        ``root``: a body part's metric S (:func:`indexer.weighted_steps.body_metric`, the DTW's
        step cost on the part is ‖(a − b) S‖² at full reliability): the stages of the codes
        turned by :meth:`part_transform` (kept for the last :data:`PART_STAGES` parts).
        """
        if root is None:
            if self._stages is None:
                self._stages = self._build_stages(None)
            return (*self._stages, None)
        key = np.ascontiguousarray(root, dtype=np.float64).tobytes()
        cached = self._part_stages.pop(key, None)
        if cached is None:
            transform = self.part_transform(root)
            cached = (transform, *self._build_stages(transform))
        self._part_stages[key] = cached  # the most recent last
        while len(self._part_stages) > PART_STAGES:
            self._part_stages.pop(next(iter(self._part_stages)))
        transform, coarse, fine = cached
        return coarse, fine, transform

    def part_transform(self, root: FloatArray) -> FloatArray:
        """T (k, u) with ‖(a − b) T‖ = ‖(a − b) S‖ for codes a, b (S = ``root``): S turned to
        the principal axes of the library's codes under S, most variance first (the coarse
        cost's leading codes then carry most of the part's cost), axes without variance
        dropped, zero columns added up to :data:`COARSE_DIMS`."""
        codes = np.asarray(self.store.flat, dtype=np.float64).reshape(-1, self.store.dims)
        z = codes @ np.asarray(root, dtype=np.float64)
        z -= z.mean(axis=0) if z.shape[0] else 0.0
        values, vectors = np.linalg.eigh(z.T @ z / max(z.shape[0], 1))
        order = np.argsort(values)[::-1]
        top = float(values[order[0]]) if values.size else 0.0
        keep = order[values[order] > 1e-12 * top] if top > 0 else order[:0]
        transform = np.asarray(root, dtype=np.float64) @ vectors[:, keep]
        if transform.shape[1] < COARSE_DIMS:
            pad = np.zeros((transform.shape[0], COARSE_DIMS - transform.shape[1]))
            transform = np.concatenate([transform, pad], axis=1)
        out: FloatArray = np.ascontiguousarray(transform)
        return out

    def _build_stages(self, transform: FloatArray | None) -> tuple[SegmentStage, SegmentStage]:
        """The coarse and fine stages of the codes, or of the codes @ ``transform``."""
        sums, sum_offsets, means = self.code_sums()
        centring = self.centring()
        if centring is not None:
            centre = centring[3] if transform is None else centring[3] @ transform
            centred = np.ascontiguousarray(sums @ centre, dtype=np.float32)
            centred_means = np.ascontiguousarray(means @ centre)
        else:
            centred, centred_means = np.zeros((0, 0), np.float32), np.zeros((0, 0))
        if self._facing_stage is None:
            cos_sums = np.zeros(sums.shape[0])
            sin_sums = np.zeros(sums.shape[0])
            if self.decode is not None and (self.params.facing_bin_deg or 0.0) > 0:
                for r in range(len(self.store)):
                    csum = self._facing_sums(r)
                    at = int(sum_offsets[r])
                    cos_sums[at : at + csum.shape[0]] = csum.real
                    sin_sums[at : at + csum.shape[0]] = csum.imag
            self._facing_stage = (cos_sums, sin_sums)
        cos_sums, sin_sums = self._facing_stage
        turned = sums if transform is None else np.ascontiguousarray(sums @ transform)
        fine = SegmentStage(turned, sum_offsets, centred, centred_means, cos_sums, sin_sums)
        return fine.leading(COARSE_DIMS), fine

    def candidates(
        self,
        query: NDArray[Any],
        rows: IntArray,
        facing: FacingQuery | None = None,
        root: FloatArray | None = None,
    ) -> tuple[IntArray, IntArray, IntArray, NDArray[np.bool_]]:
        """First stage of a large library: the stretches (rows, starts, lengths, whole) that
        DTW compares (:attr:`SubsequenceParams.coarse_pool`), in the scan's order.

        The stretches are those of the exhaustive scan (the same starts and lengths), so the
        DTW distances are those it would compute; clips compared whole are always kept.
        ``root``: a body part's metric S: the segment costs are of the codes @ S (turned by
        :meth:`part_transform`), the part's cost as the DTW weighs it (the query's reliability
        aside).
        """
        n = query.shape[0]
        tasks, whole = self.tasks(n, rows)
        kept = tasks[whole]
        tasks = tasks[~whole]
        counts = (tasks[:, 3] - tasks[:, 2]) // tasks[:, 4] + 1
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        coarse_stage, fine_stage, transform = self.segment_stages(root)
        bin_deg = self.params.facing_bin_deg or 0.0
        bin_rad = math.radians(bin_deg)
        half = round(math.pi / bin_rad) if (facing is not None and bin_deg > 0) else 0
        turned = [
            np.asarray(query if (b == 0 or facing is None) else facing.encode(b * bin_rad))
            for b in range(-half, half + 1)
        ]
        yaw = facing.yaw if facing is not None else 0.0

        def means(segments: int) -> FloatArray:
            out = np.stack([segment_means(t, segments) for t in turned])
            return out if transform is None else out @ transform

        coarse = coarse_stage.scores(
            means(COARSE_SEGMENTS), yaw, bin_rad, n, COARSE_DIMS, tasks=tasks, task_offsets=offsets
        )
        pick = np.arange(coarse.shape[0])
        if coarse.shape[0] > self.params.coarse_pool:
            # in the scan's order: the fine costs and the DTW then read the store in order
            pick = np.sort(
                np.argpartition(coarse, self.params.coarse_pool - 1)[: self.params.coarse_pool]
            )
        task = np.searchsorted(offsets, pick, side="right") - 1
        r, m = tasks[task, 0], tasks[task, 1]
        s = tasks[task, 2] + (pick - offsets[task]) * tasks[task, 4]
        # no more segments than the shortest stretch has frames
        segments = max(1, min(FINE_SEGMENTS, int(m.min()) if m.size else FINE_SEGMENTS))
        fine = fine_stage.scores(
            means(segments), yaw, bin_rad, n, fine_stage.sums.shape[1], stretches=(r, s, m)
        )
        # whole-body DTW distances are weighted by stillness: the pool is picked under it too
        ranked = fine * self.stillness_weights(query, r, s, m) if root is None else fine
        best = np.sort(np.argsort(ranked, kind="stable")[: self.params.pool])
        no = np.zeros(best.shape[0], dtype=bool)
        return (
            np.concatenate([kept[:, 0], r[best]]),
            np.concatenate([np.zeros(kept.shape[0], np.int64), s[best]]),
            np.concatenate([kept[:, 1], m[best]]),
            np.concatenate([np.ones(kept.shape[0], dtype=bool), no]),
        )

    def tasks(self, n: int, rows: IntArray) -> tuple[IntArray, NDArray[np.bool_]]:
        """The stretch tasks (see :func:`stretch_distances`) and which ones are whole clips."""
        hop = max(1, round(self.params.hop_s * self.fps))
        lengths = sorted({max(2, round(s * n)) for s in self.params.scales})
        out: list[tuple[int, int, int, int, int]] = []
        whole: list[bool] = []
        for r in rows.tolist():
            m = int(self.sizes[r])
            if m <= self.params.whole_ratio * n:
                out.append((r, m, 0, 0, 1))
                whole.append(True)
                continue
            for length in lengths:
                if m - length < 0:
                    continue
                out.append((r, length, 0, m - length, hop))
                whole.append(False)
        return np.asarray(out, dtype=np.int64).reshape(-1, 5), np.asarray(whole, dtype=bool)

    def search(
        self,
        query: NDArray[Any],
        k: int,
        *,
        rows: IntArray | None = None,
        steps: ExtendedSteps | None = None,
        root: FloatArray | None = None,
        facing: FacingQuery | None = None,
        exhaustive: bool = False,
        timings: dict[str, float] | None = None,
    ) -> list[StretchHit]:
        """The ``k`` best stretches (merged per clip) of ``rows`` (all when None), best first.

        ``steps``: a weighted step cost (the query's reliability or a body part); ``root``: the
        body part's metric (:func:`indexer.weighted_steps.body_metric`), which the first
        stage's segment costs use; ``facing``: turn the query to each stretch's facing
        (:class:`FacingQuery`), in bins of ``facing_bin_deg``; ``exhaustive``: scan every
        stretch whatever the library's size (no first stage); ``timings``: filled with
        ``select_ms`` (the first stage, if any, and the stretches' facing), ``dtw_ms`` and
        the number of ``stretches`` compared.
        """
        t0 = time.perf_counter()
        q = np.ascontiguousarray(query, dtype=np.float64)
        n = q.shape[0]
        if rows is None:
            rows = np.arange(len(self.store), dtype=np.int64)
        staged = not exhaustive and int(self.sizes[rows].sum()) > self.params.exact_up_to_frames
        if staged:
            # segment costs of every stretch (on the part's codes: ``root``), DTW of the best
            srows, starts, lengths, swhole = self.candidates(q, rows, facing, root)
            if srows.shape[0] == 0:
                return []
        else:
            tasks, whole = self.tasks(n, rows)
            if tasks.shape[0] == 0:
                return []
            counts = (tasks[:, 3] - tasks[:, 2]) // tasks[:, 4] + 1
            offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
            task_of = np.repeat(np.arange(tasks.shape[0]), counts)
            local = np.arange(int(offsets[-1])) - offsets[task_of]
            srows, swhole = tasks[task_of, 0], whole[task_of]
            starts = tasks[task_of, 2] + local * tasks[task_of, 4]
            lengths = tasks[task_of, 1]
        bins = self.facing_bins(srows, starts, lengths, facing)
        t1 = time.perf_counter()
        still = root is None
        dist = self.distances(q, srows, starts, lengths, bins, steps, facing, still=still)
        if timings is not None:
            timings["select_ms"] = (t1 - t0) * 1e3
            timings["dtw_ms"] = (time.perf_counter() - t1) * 1e3
            timings["stretches_compared"] = float(starts.shape[0])
        # the duration gate of whole-clip ranking: clips over 3× shorter rank after all others
        gated = swhole & (lengths * 3 < n)
        scores = dist + np.where(gated, _GATED, 0.0)
        p = self.params
        wide = max(k, p.plateau_candidates) if p.plateau > 0 else k
        hits = merge_hits(srows, starts, lengths, scores, swhole, wide, p.extend)
        if p.plateau > 0 or p.consensus > 0:
            hits = self.settle(
                q, hits, k, (srows, starts, lengths, scores), steps, facing, still=still
            )
        if p.refine:
            hits = self.refine(q, hits, steps, facing, still=still)
        return hits

    def neighbourhoods(
        self,
        query: FloatArray,
        hits: Sequence[StretchHit],
        known: tuple[IntArray, IntArray, IntArray, FloatArray],
        steps: ExtendedSteps | None,
        facing: FacingQuery | None,
        *,
        still: bool = False,
    ) -> list[tuple[IntArray, IntArray, FloatArray]]:
        """Per hit, the stretches of the scan's grid (starts every hop from 0, the scales'
        lengths) that overlap it, its own stretch among them: (starts, lengths, scores).

        Scores come from ``known`` (rows, starts, lengths, scores of the stretches already
        compared) where it has them, the rest by one DTW batch: the same sets and scores
        whether the search scanned every stretch or a first stage's pool (whole clips: empty),
        except that a score the batch finds above ``1 + max(plateau_within, consensus)`` times
        every hit's it belongs to may be a lower bound above that (early abandoning), which
        :meth:`settle` reads the same.
        """
        n = query.shape[0]
        hop = max(1, round(self.params.hop_s * self.fps))
        sizes = sorted({max(2, round(s * n)) for s in self.params.scales})
        base = max(sizes) + 1
        rows, starts, lengths, scores = known
        grids: list[tuple[IntArray, IntArray, FloatArray]] = []
        for hit in hits:
            gs_list: list[int] = []
            gl_list: list[int] = []
            if not hit.whole:
                m, end = int(self.sizes[hit.row]), hit.start + hit.length
                for length in sizes:
                    first = max(0, -(-(hit.start - length + 1) // hop)) * hop
                    for s in range(first, min(end, m - length + 1), hop):
                        gs_list.append(s)
                        gl_list.append(length)
            gs = np.asarray(gs_list, dtype=np.int64)
            gl = np.asarray(gl_list, dtype=np.int64)
            out = np.full(gs.shape[0], np.nan)
            if gs.size:
                end = hit.start + hit.length
                near = np.flatnonzero(
                    (rows == hit.row) & (starts < end) & (starts + lengths > hit.start)
                )
                key = gs * base + gl
                known_key = starts[near] * base + lengths[near]
                order = np.argsort(known_key, kind="stable")
                at = np.searchsorted(known_key[order], key)
                found = at < order.shape[0]
                found[found] = known_key[order[at[found]]] == key[found]
                out[found] = scores[near[order[at[found]]]]
            grids.append((gs, gl, out))
        # the missing stretches of every hit, each once, in one DTW batch
        keys = [
            (np.full(int(np.isnan(d).sum()), h.row, dtype=np.int64), s[np.isnan(d)], m[np.isnan(d)])
            for h, (s, m, d) in zip(hits, grids, strict=True)
        ]
        if sum(r.size for r, _, _ in keys):
            br = np.concatenate([k[0] for k in keys])
            bs = np.concatenate([k[1] for k in keys])
            bm = np.concatenate([k[2] for k in keys])
            flat = (br * (int(self.sizes.max()) + 1) + bs) * base + bm
            _, once, back = np.unique(flat, return_index=True, return_inverse=True)
            ur, us, um = br[once], bs[once], bm[once]
            bins = self.facing_bins(ur, us, um, facing)
            # only scores within the plateau's and the consensus's reach of a hit matter:
            # above it DTW may stop early (the counts below are the same)
            reach = 1.0 + max(self.params.plateau_within, self.params.consensus)
            per = np.concatenate(
                [np.full(k[0].size, reach * h.score) for h, k in zip(hits, keys, strict=True)]
            )
            limits = np.zeros(ur.shape[0])
            np.maximum.at(limits, back.ravel(), per)
            d = self.distances(query, ur, us, um, bins, steps, facing, still=still, limits=limits)[
                back.ravel()
            ]
            done = 0
            for _, _, out in grids:
                miss = np.isnan(out)
                out[miss] = d[done : done + int(miss.sum())]
                done += int(miss.sum())
        return grids

    def settle(
        self,
        query: FloatArray,
        hits: list[StretchHit],
        k: int,
        known: tuple[IntArray, IntArray, IntArray, FloatArray],
        steps: ExtendedSteps | None,
        facing: FacingQuery | None,
        *,
        still: bool = False,
    ) -> list[StretchHit]:
        """The ``k`` best of ``hits`` after the plateau re-ranking and the boundary consensus
        (:attr:`SubsequenceParams.plateau`, :attr:`SubsequenceParams.consensus`)."""
        p = self.params
        around = self.neighbourhoods(query, hits, known, steps, facing, still=still)
        if p.plateau > 0:
            ranked = [
                h.score * (1.0 + p.plateau * math.log1p(plateau_share(h, *a, p.plateau_within)))
                for h, a in zip(hits, around, strict=True)
            ]
            order = np.argsort(np.asarray(ranked), kind="stable")[:k].tolist()
        else:
            order = list(range(min(k, len(hits))))
        out = [hits[i] for i in order]
        if p.consensus <= 0:
            return out
        for j, i in enumerate(order):
            h = out[j]
            if h.whole:
                continue
            # only stretches clear of the other hits of its row (as moved so far): the hits
            # stay separate moments
            s, m, d = around[i]
            clear = np.ones(s.shape[0], dtype=bool)
            for o in out:
                if o is not h and o.row == h.row:
                    clear &= (s >= o.start + o.length) | (s + m <= o.start)
            out[j] = consensus_bounds(h, s[clear], m[clear], d[clear], p.consensus, p.consensus_iou)
        return out

    def facing_bins(
        self, rows: IntArray, starts: IntArray, lengths: IntArray, facing: FacingQuery | None
    ) -> IntArray:
        """Each stretch's facing relative to the query's, in bins (0 without ``facing``)."""
        bin_rad = math.radians(self.params.facing_bin_deg or 0.0)
        if facing is None or bin_rad <= 0 or rows.shape[0] == 0:
            return np.zeros(rows.shape[0], dtype=np.int64)
        delta = self.stretch_facing(rows, starts, lengths) - facing.yaw
        out: IntArray = np.round(np.angle(np.exp(1j * delta)) / bin_rad).astype(np.int64)
        return out

    def distances(
        self,
        query: FloatArray,
        rows: IntArray,
        starts: IntArray,
        lengths: IntArray,
        bins: IntArray,
        steps: ExtendedSteps | None,
        facing: FacingQuery | None,
        *,
        still: bool = False,
        limits: FloatArray | None = None,
    ) -> FloatArray:
        """Banded DTW of every stretch against the query turned to its facing bin; ``still``:
        times the stretch's :meth:`stillness_weights`; ``limits``: per stretch, a distance
        above it may come back as a lower bound above it (early abandoning)."""
        if rows.shape[0] == 0:
            return np.zeros(0)
        bin_rad = math.radians(self.params.facing_bin_deg or 0.0)
        present, which = np.unique(bins, return_inverse=True)
        turned = [
            query if (facing is None or b == 0) else facing.encode(b * bin_rad)
            for b in present.tolist()
        ]
        weights = basis = None
        if steps is not None:
            turned = [steps.extend(t) for t in turned]
            weights = steps.step_weights(self.store.dims)
            basis = steps.basis
        gain = self.stillness_weights(query, rows, starts, lengths) if still else None
        if limits is not None and gain is not None:
            limits = limits / gain  # the weight multiplies the DTW distance
        dist = stretch_dtw(
            np.stack([np.asarray(t, dtype=np.float64) for t in turned]),
            which.astype(np.int64).ravel(),
            self.store.flat,
            self.store.offsets,
            self.store.dims,
            rows,
            starts,
            lengths,
            max(0, round(self.params.window_s * self.fps)),
            squared=self.squared,
            weights=weights,
            basis=basis,
            centring=self.centring(),
            limits=limits,
        )
        return dist if gain is None else dist * gain

    def refine(
        self,
        query: FloatArray,
        hits: list[StretchHit],
        steps: ExtendedSteps | None,
        facing: FacingQuery | None,
        *,
        still: bool = False,
    ) -> list[StretchHit]:
        """Each stretch hit re-fitted: every start within a hop and length within 10 %."""
        hop = max(1, round(self.params.hop_s * self.fps))
        out: list[StretchHit] = []
        for h in hits:
            if h.whole:
                out.append(h)
                continue
            m = int(self.sizes[h.row])
            spread = max(1, round(0.1 * h.length))
            cand = [
                (s, n)
                for s in range(h.start - hop + 1, h.start + hop)
                for n in range(h.length - spread, h.length + spread + 1)
                if s >= 0 and n >= 2 and s + n <= m
            ]
            starts = np.asarray([c[0] for c in cand], dtype=np.int64)
            lengths = np.asarray([c[1] for c in cand], dtype=np.int64)
            rows = np.full(starts.shape[0], h.row, dtype=np.int64)
            bins = self.facing_bins(rows, starts, lengths, facing)
            d = self.distances(query, rows, starts, lengths, bins, steps, facing, still=still)
            best = int(np.argmin(d))
            if d[best] < h.score:
                out.append(
                    StretchHit(h.row, int(starts[best]), int(lengths[best]), float(d[best]),
                               False, h.merged)
                )  # fmt: skip
            else:
                out.append(h)
        return sorted(out, key=lambda h: h.score)


def merge_hits(
    rows: IntArray,
    starts: IntArray,
    lengths: IntArray,
    scores: FloatArray,
    whole: NDArray[np.bool_],
    k: int,
    extend: float = 0.0,
) -> list[StretchHit]:
    """The ``k`` best stretches, best first; a stretch overlapping a better one of the same
    sequence is merged into it, so every hit is a separate moment.

    A hit's ``merged`` counts the stretches merged into it that score better than the next
    separate moment (the scan stops there). ``extend`` > 0: a merged stretch scoring within
    ``1 + extend`` times its hit's score widens the hit to cover it (the moment is where the
    query matches nearly as well as at its best), and the scan goes on while a stretch could
    still widen a hit.
    """
    order = np.argsort(scores, kind="stable")
    kept: list[StretchHit] = []
    merged: list[int] = []
    spans: dict[int, list[list[int]]] = {}
    limit = math.inf
    for i in order.tolist():
        r, s, length = int(rows[i]), int(starts[i]), int(lengths[i])
        score = float(scores[i])
        if score > limit:
            break
        taken = spans.setdefault(r, [])
        hit_at = next((span for span in taken if s < span[1] and span[0] < s + length), None)
        if hit_at is not None:
            j = hit_at[2]
            merged[j] += 1
            if extend > 0 and not kept[j].whole and score <= (1.0 + extend) * kept[j].score:
                hit_at[0], hit_at[1] = min(hit_at[0], s), max(hit_at[1], s + length)
            continue
        if len(kept) == k:
            # further stretches only add to the kept hits' merge counts (or widen them);
            # stop at the first that could open a new hit
            if extend <= 0:
                break
            limit = (1.0 + extend) * max(h.score for h in kept)
            continue
        taken.append([s, s + length, len(kept)])
        kept.append(StretchHit(r, s, length, score, bool(whole[i])))
        merged.append(0)
    ends = {span[2]: (span[0], span[1]) for taken in spans.values() for span in taken}
    return [
        StretchHit(h.row, ends[j][0], ends[j][1] - ends[j][0], h.score, h.whole, m)
        for j, (h, m) in enumerate(zip(kept, merged, strict=True))
    ]


def plateau_share(
    hit: StretchHit, starts: IntArray, lengths: IntArray, scores: FloatArray, within: float
) -> float:
    """The share (%) of a hit's neighbourhood (:meth:`StretchSearch.neighbourhood`), its own
    stretch left out, that scores within ``1 + within`` times the hit's score (0 if empty)."""
    other = ~((starts == hit.start) & (lengths == hit.length))
    if not other.any():
        return 0.0
    return 100.0 * float(np.mean(scores[other] <= (1.0 + within) * hit.score))


def consensus_bounds(
    hit: StretchHit,
    starts: IntArray,
    lengths: IntArray,
    scores: FloatArray,
    within: float,
    min_iou: float,
) -> StretchHit:
    """``hit`` with the median start and end of the neighbourhood's stretches scoring within
    ``1 + within`` times its score and overlapping it with IoU ≥ ``min_iou`` (its score and
    row kept; unchanged when none qualifies)."""
    ends = starts + lengths
    a, b = hit.start, hit.start + hit.length
    inter = np.clip(np.minimum(ends, b) - np.maximum(starts, a), 0, None)
    union = np.maximum(ends, b) - np.minimum(starts, a)
    near = (inter >= min_iou * union) & (scores <= (1.0 + within) * hit.score)
    if not near.any():
        return hit
    first = round(float(np.median(starts[near])))
    last = round(float(np.median(ends[near])))
    return StretchHit(hit.row, first, max(2, last - first), hit.score, hit.whole, hit.merged)


def open_end_hits(
    query: NDArray[Any], sequences: Sequence[NDArray[Any]], k: int
) -> list[StretchHit]:
    """The baseline: plain subsequence DTW (:func:`indexer.band_dtw.open_end_dtw`) of ``query``
    inside each sequence, every end frame a candidate stretch, merged as :func:`merge_hits`."""
    from indexer.band_dtw import open_end_dtw

    rows, starts, lengths, scores = [], [], [], []
    for r, seq in enumerate(sequences):
        cost, start = open_end_dtw(query, seq)
        ends = np.flatnonzero(np.isfinite(cost))
        rows.append(np.full(ends.size, r, dtype=np.int64))
        starts.append(start[ends])
        lengths.append(ends - start[ends] + 1)
        scores.append(cost[ends])
    if not rows:
        return []
    return merge_hits(
        np.concatenate(rows),
        np.concatenate(starts),
        np.concatenate(lengths),
        np.concatenate(scores),
        np.zeros(sum(r.size for r in rows), dtype=bool),
        k,
    )
