"""Map a source skeleton (named points) onto the common 20-joint skeleton.

Mappings are data: one JSON table per known skeleton in ``motion/mappings/``, each giving, per
common joint, a list of alternatives tried in order; an alternative is a source point name or a
list of names whose centroid is used (marker sets). Names match case-insensitively after a
namespace prefix such as ``mixamorig:`` is dropped. When no table covers all 20 joints, a
name heuristic tries; whatever still has no source is reported, and an incomplete mapping is an
error, never a guess.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from functools import cache, cached_property
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from motion import skeleton
from motion.clip import FloatArray, PointMotion
from motion.errors import SkeletonMappingError
from motion.markers import canonical_markers, is_marker_set, joints_from_markers
from motion.structural import derive_positions, map_structure_any

Alternative = tuple[str, ...]


@dataclass(frozen=True)
class MappingTable:
    """A named table: for each common joint, source alternatives in order of preference."""

    name: str
    description: str
    joints: dict[str, tuple[Alternative, ...]]

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, origin: str = "<table>") -> MappingTable:
        try:
            raw = data["joints"]
            joints = {
                target: tuple(
                    (alt,) if isinstance(alt, str) else tuple(str(a) for a in alt)
                    for alt in raw[target]
                )
                for target in raw
            }
            name = str(data["name"])
        except (KeyError, TypeError) as exc:
            raise SkeletonMappingError(f"mapping table {origin} is malformed: {exc}") from exc
        unknown = sorted(set(joints) - set(skeleton.JOINTS))
        if unknown:
            raise SkeletonMappingError(f"mapping table {origin} names unknown joints {unknown}")
        return cls(name=name, description=str(data.get("description", "")), joints=joints)

    @cached_property
    def canonical(self) -> tuple[tuple[str, tuple[tuple[str, ...], ...]], ...]:
        """``joints`` with every source name canonical (computed once: each file compares its
        names against every shipped table)."""
        return tuple(
            (target, tuple(tuple(canonical_name(a) for a in alt) for alt in alternatives))
            for target, alternatives in self.joints.items()
        )

    @cached_property
    def resolved(self) -> dict[tuple[tuple[str, int], ...], tuple[dict[str, tuple[int, ...]], int]]:
        """:func:`_resolve`'s memo: canonical source names with their indices → its answer."""
        return {}


@dataclass
class MappingReport:
    """How a source skeleton was mapped: which table, which source points, what is missing."""

    table: str
    sources: dict[str, str] = field(default_factory=dict)
    missing: list[str] = field(default_factory=list)
    unused: list[str] = field(default_factory=list)
    origins: dict[str, str] = field(default_factory=dict)
    """Per common joint: ``table``, ``heuristic``, ``structure`` or ``derived``."""
    confidence: float = 1.0
    notes: list[str] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return not self.missing

    def as_dict(self) -> dict[str, object]:
        return {
            "table": self.table,
            "mapped": len(self.sources),
            "of": skeleton.N_JOINTS,
            "sources": self.sources,
            "missing": self.missing,
            "unused_source_points": self.unused,
            "origins": self.origins,
            "derived": sorted(j for j, o in self.origins.items() if o == "derived"),
            "confidence": round(self.confidence, 3),
            "notes": self.notes,
        }


@dataclass
class CommonMotion:
    """A motion on the common 20-joint skeleton, still in the source's units and axes.

    Attributes
    ----------
    positions : ndarray of shape (n_frames, 20, 3)
        May hold NaN where the source point was missing.
    fps : float
    tracking : ndarray of shape (n_frames, 20) of int8
        0 not tracked, 1 inferred, 2 tracked (2 everywhere for optical mocap).
    units : str or None
        Units the source declared, if any.
    report : MappingReport
    floor : ndarray of shape (4,), optional
        The Kinect SDK's floor clip plane (``a·x + b·y + c·z + d = 0``, source axes), if any.
    """

    positions: FloatArray
    fps: float
    tracking: NDArray[np.int8]
    units: str | None
    report: MappingReport
    floor: FloatArray | None = None
    """The sensor's floor clip plane ``[a, b, c, d]`` in the source's axes, when it sent one."""

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])


def canonical_name(name: str) -> str:
    """Lower-case name without a namespace prefix (``mixamorig:LeftArm`` → ``leftarm``)."""
    return name.rsplit(":", 1)[-1].strip().lower()


@cache
def builtin_tables() -> tuple[MappingTable, ...]:
    """The tables shipped in ``motion/mappings``, in name order."""
    folder = resources.files("motion").joinpath("mappings")
    tables = []
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".json"):
            tables.append(MappingTable.from_dict(json.loads(entry.read_text()), origin=entry.name))
    return tuple(tables)


def load_table(path: str | Path) -> MappingTable:
    """Read a user's own mapping table (same JSON layout as the shipped ones)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise SkeletonMappingError(f"cannot read mapping table {path}: {exc}") from exc
    return MappingTable.from_dict(data, origin=str(path))


def table_by_name(name: str) -> MappingTable:
    for table in builtin_tables():
        if table.name == name:
            return table
    known = ", ".join(t.name for t in builtin_tables())
    raise SkeletonMappingError(f"no mapping table named {name!r} (known: {known})")


def _resolve(table: MappingTable, index: dict[str, int]) -> tuple[dict[str, tuple[int, ...]], int]:
    """Source indices per common joint, and how many joints used their first alternative.

    Remembered per table for the last few skeletons (a library's clips share a few rigs, and
    each file is tried against every shipped table)."""
    key = tuple(index.items())
    memo = table.resolved
    hit = memo.get(key)  # one lookup: another thread may clear the memo in between
    if hit is not None:
        return dict(hit[0]), hit[1]
    chosen, first_choice = _resolve_now(table, index)
    if len(memo) >= _RESOLVE_MEMO:
        memo.clear()
    memo[key] = (dict(chosen), first_choice)
    return chosen, first_choice


_RESOLVE_MEMO = 64


def _resolve_now(
    table: MappingTable, index: dict[str, int]
) -> tuple[dict[str, tuple[int, ...]], int]:
    chosen: dict[str, tuple[int, ...]] = {}
    first_choice = 0
    for target, alternatives in table.canonical:
        for rank, keys in enumerate(alternatives):
            if all(k in index for k in keys):
                chosen[target] = tuple(index[k] for k in keys)
                first_choice += rank == 0
                break
    return chosen, first_choice


_SIDE_PATTERNS = {
    "Left": re.compile(
        r"(^l(?=[a-z_.\-\s]*(arm|hand|leg|foot|toe|hip|up|shoulder|knee|ankle|"
        r"elbow|wrist|femur|tibia|humerus|radius|thigh|calf|ball))|left|_l$|\.l$|"
        r"_l_|^l_|-l$)"
    ),
    "Right": re.compile(
        r"(^r(?=[a-z_.\-\s]*(arm|hand|leg|foot|toe|hip|up|shoulder|knee|ankle|"
        r"elbow|wrist|femur|tibia|humerus|radius|thigh|calf|ball))|right|_r$|\.r$|"
        r"_r_|^r_|-r$)"
    ),
}
# Keywords per common joint (without side), most specific first.
_PART_KEYWORDS: dict[str, tuple[str, ...]] = {
    "HipCenter": ("hipcenter", "spinebase", "pelvis", "hips", "root"),
    "Spine": ("spinemid", "spine", "lowerback", "abdomen", "chest"),
    "ShoulderCenter": ("shouldercenter", "spineshoulder", "neck", "thorax", "upperchest"),
    "Head": ("head",),
    "Shoulder": ("upperarm", "humerus", "arm", "shoulder"),
    "Elbow": ("elbow", "forearm", "lowerarm", "radius"),
    "Wrist": ("wrist", "hand"),
    "Hand": ("hand/end", "handtip", "fingerbase", "middle1", "hand"),
    "Hip": ("upleg", "thigh", "femur", "upperleg", "hip"),
    "Knee": ("knee", "lowerleg", "calf", "shin", "tibia", "leg"),
    "Ankle": ("ankle", "foot"),
    "Foot": ("toebase", "toes", "toe", "ball", "foot/end", "foot"),
}


def _strip_side(name: str, side: str) -> str:
    return re.sub(r"left|right|_[lr]$|\.[lr]$|^[lr]_|_[lr]_|-[lr]$", "", name) if side else name


def heuristic_mapping(names: list[str]) -> dict[str, int]:
    """Guess source indices from names alone; joints it cannot place are simply absent."""
    canon = [canonical_name(n) for n in names]
    sides: list[str] = []
    for n in canon:
        side = "".join(s for s, pat in _SIDE_PATTERNS.items() if pat.search(n))
        sides.append(side if side in ("Left", "Right") else "")
    used: set[int] = set()
    out: dict[str, int] = {}
    for target in skeleton.JOINTS:
        side = "Left" if target.endswith("Left") else "Right" if target.endswith("Right") else ""
        part = target[: -len(side)] if side else target
        for keyword in _PART_KEYWORDS[part]:
            hit = next(
                (
                    i
                    for i, n in enumerate(canon)
                    if i not in used and sides[i] == side and keyword in _strip_side(n, side)
                ),
                None,
            )
            if hit is not None:
                out[target] = hit
                used.add(hit)
                break
    return out


def _gather(points: PointMotion, chosen: dict[str, tuple[int, ...]]) -> tuple[FloatArray, Any]:
    n_frames = points.n_frames
    positions = np.full((n_frames, skeleton.N_JOINTS, 3), np.nan)
    tracking = np.full((n_frames, skeleton.N_JOINTS), 2, dtype=np.int8)
    # Joints with one source point in one fancy index (the mean of one point is the point).
    single = [(skeleton.INDEX[t], s[0]) for t, s in chosen.items() if len(s) == 1]
    if single:
        targets, sources_1 = (list(column) for column in zip(*single, strict=True))
        positions[:, targets] = points.positions[:, sources_1]
        if points.tracking is not None:
            tracking[:, targets] = points.tracking[:, sources_1]
    for target, sources in chosen.items():
        if len(sources) == 1:
            continue
        j = skeleton.INDEX[target]
        positions[:, j] = points.positions[:, list(sources)].mean(axis=1)
        if points.tracking is not None:
            tracking[:, j] = points.tracking[:, list(sources)].min(axis=1)
    return positions, tracking


def _map_by_structure(points: PointMotion) -> CommonMotion:
    """The structural mapper's result (``motion.structural``) as a :class:`CommonMotion`."""
    assert points.parents is not None
    rest = points.meta.get("rest")
    poses = (
        [rest] if isinstance(rest, np.ndarray) and rest.shape == points.positions.shape[1:] else []
    )
    # Frames spread over the clip: a run or a dance may not stand upright in the first one.
    poses += [points.positions[f] for f in np.linspace(0, points.n_frames - 1, 8).astype(int)]
    found = map_structure_any(points.names, points.parents, poses, points.positions)
    positions = np.full((points.n_frames, skeleton.N_JOINTS, 3), np.nan)
    tracking = np.full((points.n_frames, skeleton.N_JOINTS), 2, dtype=np.int8)
    hips = (found.sources["HipLeft"], found.sources["HipRight"])
    sources: dict[str, str] = {}
    origins: dict[str, str] = {}
    for target in skeleton.JOINTS:
        j = skeleton.INDEX[target]
        if target in found.sources:
            i = found.sources[target]
            positions[:, j] = points.positions[:, i]
            if points.tracking is not None:
                tracking[:, j] = points.tracking[:, i]
            sources[target], origins[target] = points.names[i], "structure"
        else:
            how = found.derived[target]
            positions[:, j] = derive_positions(points.positions, how, found, hips)
            tracking[:, j] = 1  # inferred: less reliable than a joint of the skeleton
            used_points = how.toward if how.toward is not None else how.points
            names = (" → " if how.toward is not None else ", ").join(
                points.names[i] for i in used_points
            )
            sources[target], origins[target] = f"derived {how.method} ({names})", "derived"
    used = set(found.sources.values())
    report = MappingReport(
        table="structure",
        sources=sources,
        unused=[n for i, n in enumerate(points.names) if i not in used],
        origins=origins,
        confidence=found.confidence,
        notes=list(found.notes),
    )
    return CommonMotion(
        positions=positions, fps=points.fps, tracking=tracking, units=points.units, report=report
    )


def map_to_common(points: PointMotion, *, table: MappingTable | str | None = None) -> CommonMotion:
    """Bring named source points onto the common skeleton.

    Parameters
    ----------
    points : PointMotion
        Joint or marker positions of shape (n_frames, n_points, 3).
    table : MappingTable or str, optional
        Force a table (or its name); by default the source's declared skeleton, else the
        shipped table that covers all 20 joints with the most first-choice names, else the name
        heuristic.

    Raises
    ------
    SkeletonMappingError
        When some common joints have no source; the error lists them.
    """
    markers = canonical_markers(points) if table is None and points.parents is None else {}
    if is_marker_set(markers):
        joints, methods = joints_from_markers(points, markers)
        common = map_to_common(joints)
        common.report.table = "markers"
        common.report.unused = [n for n in points.names if n.upper() not in markers]
        for joint, method in methods.items():
            common.report.sources[joint] = f"derived: {method}"
            common.report.origins[joint] = "derived"
        return common
    index: dict[str, int] = {}
    for i, name in enumerate(points.names):
        index.setdefault(canonical_name(name), i)
    if isinstance(table, str):
        table = table_by_name(table)
    if table is None and points.skeleton is not None:
        table = table_by_name(points.skeleton)
    candidates = (table,) if table is not None else builtin_tables()
    best: tuple[int, MappingTable, dict[str, tuple[int, ...]]] | None = None
    for cand in candidates:
        chosen, first = _resolve(cand, index)
        if len(chosen) == skeleton.N_JOINTS and (best is None or first > best[0]):
            best = (first, cand, chosen)
    structure_error: SkeletonMappingError | None = None
    if best is not None:
        name, chosen = best[1].name, best[2]
    elif table is not None:
        chosen, _ = _resolve(table, index)
        name = table.name
    else:
        if points.parents is not None:
            try:
                return _map_by_structure(points)
            except SkeletonMappingError as exc:
                structure_error = exc
        chosen = {t: (i,) for t, i in heuristic_mapping(points.names).items()}
        name = "heuristic"
    origin = "heuristic" if name == "heuristic" else "table"
    report = MappingReport(
        table=name,
        sources={
            t: "+".join(points.names[i] for i in chosen[t]) for t in skeleton.JOINTS if t in chosen
        },
        missing=[t for t in skeleton.JOINTS if t not in chosen],
        origins={t: origin for t in skeleton.JOINTS if t in chosen},
    )
    used = {i for src in chosen.values() for i in src}
    report.unused = [n for i, n in enumerate(points.names) if i not in used]
    if not report.complete:
        why = f"; by structure: {structure_error}" if structure_error is not None else ""
        raise SkeletonMappingError(
            f"cannot map this skeleton onto the 20 common joints (tried {name}{why})",
            missing=report.missing,
        )
    positions, tracking = _gather(points, chosen)
    return CommonMotion(
        positions=positions,
        fps=points.fps,
        tracking=tracking,
        units=points.units,
        report=report,
        floor=floor_of(points),
    )


def floor_of(points: PointMotion) -> FloatArray | None:
    """The floor plane a reader left in ``meta["floor"]`` (shape (4,)), or None."""
    floor = points.meta.get("floor")
    if floor is None:
        return None
    plane = np.asarray(floor, dtype=np.float64).reshape(-1)
    return plane if plane.shape == (4,) and np.all(np.isfinite(plane)) else None
