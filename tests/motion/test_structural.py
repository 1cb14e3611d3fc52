"""The structural mapper on generated humanoids it has never seen by name (issue 12).

Each case starts from a sample-generator performer (random proportions and motion), takes its
joint positions, and changes the skeleton as other exporters do: every name replaced by random
letters, twist joints inserted in the limbs, fingers and face bones added, hands, feet, the
neck or the head cut off, an A-pose rest, Z up, other units. The truth is where the untouched
skeleton's own table puts each common joint (the hand: the knuckles when fingers were added).
"""

from __future__ import annotations

import string
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from motion import skeleton
from motion.clip import PointMotion
from motion.errors import SkeletonMappingError
from motion.kinematics import forward_kinematics
from motion.mapping import CommonMotion, map_to_common
from motion.sample_data import CLASSES, generate_clip
from motion.structural import map_structure, map_structure_any
from tests.support.rigs import Rig

CM_PER = {"cm": 1.0, "mm": 0.1, "m": 100.0, "inch": 2.54}
TOLERANCE_CM = 3.0


@dataclass
class Case:
    points: PointMotion
    truth: np.ndarray  # (n_frames, 20, 3) in the case's units and axes
    cm_per_unit: float
    changes: list[str]


def _fingers(rig: Rig, side: str, rng: np.random.Generator) -> np.ndarray:
    """Five three-joint fingers on the hand; returns the middle finger's base (the truth)."""
    wrist, tip = rig.index(f"hand_{side}"), rig.index(f"hand_{side}/End")
    along = rig.frames[tip] - rig.frames[wrist]
    along_rest = rig.rest[tip] - rig.rest[wrist]
    base_of_middle = None
    for k, spread in enumerate((-0.3, -0.15, 0.0, 0.15, 0.3)):
        sideways = np.array([0.0, 0.0, spread * 8.0])
        parent = wrist
        for step, at in enumerate((0.5, 0.7, 0.85, 1.0)):
            frames = rig.frames[wrist] + at * along + sideways
            rest = rig.rest[wrist] + at * along_rest + sideways
            name = "".join(rng.choice(list(string.ascii_lowercase), 6))
            parent = rig.add(name, parent, frames, rest)
            if k == 2 and step == 0:
                base_of_middle = frames
    rig.remove(tip)
    assert base_of_middle is not None
    return base_of_middle


def make_case(seed: int) -> Case:
    rng = np.random.default_rng(seed)
    clip = generate_clip(CLASSES[seed % len(CLASSES)], rng)
    original = forward_kinematics(clip)
    truth = map_to_common(original).positions.copy()
    rig = Rig(original)
    changes: list[str] = []
    if rng.random() < 0.5:
        changes.append("twists")
        for name in ("calf_l", "calf_r", "lowerarm_l", "lowerarm_r", "hand_l", "hand_r"):
            rig.insert_between(rig.index(name), f"{name}_twist", 0.5)
    if rng.random() < 0.3:
        changes.append("fingers")
        for side, target in (("l", "HandLeft"), ("r", "HandRight")):
            truth[:, skeleton.INDEX[target]] = _fingers(rig, side, rng)
    elif rng.random() < 0.25:
        # A BVH leaf keeps an End Site: here somewhere along the hand, not at its tip.
        changes.append("no hands")
        for side in "lr":
            _shorten(rig, rig.index(f"hand_{side}/End"), float(rng.uniform(0.2, 0.8)))
    if rng.random() < 0.25:
        changes.append("no feet")
        for side in "lr":
            rig.remove(rig.index(f"ball_{side}/End"))
            _shorten(rig, rig.index(f"ball_{side}"), float(rng.uniform(0.2, 0.8)))
    if rng.random() < 0.25:
        changes.append("no neck")
        rig.remove(rig.index("neck_01"))
    elif rng.random() < 0.25:
        changes.append("no head")  # the neck's End Site then reaches the top of the head
        rig.remove(rig.index("head"))
    if rng.random() < 0.3 and "no head" not in changes:
        changes.append("face")
        head = rig.index("head")
        for offset in ((3.0, 8.0, 9.0), (-3.0, 8.0, 9.0), (0.0, -2.0, 8.0)):
            off = np.asarray(offset)
            rig.add("face", head, rig.frames[head] + off, rig.rest[head] + off)
    if rng.random() < 0.4:
        changes.append("A-pose")
        for side, sign in (("l", -1.0), ("r", 1.0)):
            top = rig.index(f"upperarm_{side}")
            turn = Rotation.from_euler("z", sign * 45.0, degrees=True)
            below = _subtree(rig, top)
            for i in below:
                rig.rest[i] = rig.rest[top] + turn.apply(rig.rest[i] - rig.rest[top])
    # Random names: lower-case letters only, so no name hints at a side.
    rig.names = [
        "".join(rng.choice(list(string.ascii_lowercase), int(rng.integers(4, 10))))
        for _ in rig.names
    ]
    points = rig.points(original.fps)
    unit = str(rng.choice(list(CM_PER)))
    scale = 1.0 / CM_PER[unit]
    turn = Rotation.identity()
    if rng.random() < 0.5:
        changes.append("Z up")
        turn = Rotation.from_euler("x", 90.0, degrees=True)
    changes.append(unit)
    rest = points.meta["rest"]
    assert isinstance(rest, np.ndarray)
    points.positions = turn.apply(points.positions.reshape(-1, 3)).reshape(points.positions.shape)
    points.positions *= scale
    points.meta["rest"] = turn.apply(rest) * scale
    truth = turn.apply(truth.reshape(-1, 3)).reshape(truth.shape) * scale
    return Case(points=points, truth=truth, cm_per_unit=CM_PER[unit], changes=changes)


def _shorten(rig: Rig, leaf: int, fraction: float) -> None:
    """Move a leaf towards its parent: a chain that ends early, with a short End Site."""
    parent = rig.parents[leaf]
    for store in (rig.frames, rig.rest):
        store[leaf] = store[parent] + fraction * (store[leaf] - store[parent])


def _subtree(rig: Rig, top: int) -> list[int]:
    out, stack = [], [top]
    while stack:
        node = stack.pop()
        out.append(node)
        stack.extend(i for i, p in enumerate(rig.parents) if p == node)
    return out


def _errors_cm(case: Case, common: CommonMotion) -> np.ndarray:
    """Worst error per common joint over the frames, in cm."""
    assert common.report.table == "structure"
    gap = np.linalg.norm(common.positions - case.truth, axis=2) * case.cm_per_unit
    return np.asarray(gap.max(axis=0))


def _swapped(case: Case, common: CommonMotion) -> bool:
    left, right = skeleton.LEFT, skeleton.RIGHT
    own = np.linalg.norm(common.positions[:, left] - case.truth[:, left], axis=2).mean()
    other = np.linalg.norm(common.positions[:, left] - case.truth[:, right], axis=2).mean()
    return bool(other < own)


def test_the_untouched_sample_skeleton_agrees_with_its_table() -> None:
    rng = np.random.default_rng(0)
    points = forward_kinematics(generate_clip("walk", rng))
    table = map_to_common(points)
    points.names = [f"j{i}" for i in range(len(points.names))]
    structure = map_to_common(points)
    assert structure.report.table == "structure" and structure.report.confidence == 1.0
    np.testing.assert_allclose(structure.positions, table.positions, atol=1e-9)
    assert set(structure.report.origins.values()) == {"structure"}


def test_cut_chains_are_derived_and_flagged() -> None:
    rig = Rig(forward_kinematics(generate_clip("walk", np.random.default_rng(4))))
    for name in ("hand_l/End", "hand_r/End", "neck_01"):
        rig.remove(rig.index(name))
    rig.names = [f"j{i}" for i in range(len(rig.names))]
    common = map_to_common(rig.points(30.0))
    derived = {j for j, o in common.report.origins.items() if o == "derived"}
    assert derived == {"HandLeft", "HandRight", "ShoulderCenter"}
    assert all(common.tracking[:, skeleton.INDEX[j]].max() == 1 for j in derived)
    assert common.report.as_dict()["derived"] == sorted(derived)
    assert "along the forearm" in common.report.sources["HandLeft"]


def _sweep(n: int) -> tuple[float, int, list[str]]:
    """Share of the skeletons mapped within 3 cm on every frame, L/R swaps, the failures."""
    good, swapped, failures = 0, 0, []
    for seed in range(n):
        case = make_case(seed)
        common = map_to_common(case.points)
        swapped += _swapped(case, common)
        errors = _errors_cm(case, common)
        worst = int(np.argmax(errors))
        if errors[worst] <= TOLERANCE_CM:
            good += 1
        else:
            failures.append(
                f"seed {seed} {case.changes}: {skeleton.JOINTS[worst]} {errors[worst]:.1f} cm"
            )
    return good / n, swapped, failures


def test_two_hundred_renamed_and_reshaped_skeletons() -> None:
    share, swapped, failures = _sweep(200)
    assert swapped == 0
    assert share >= 0.99, "\n".join(failures[:20])


@pytest.mark.slow
def test_a_thousand_renamed_and_reshaped_skeletons() -> None:
    share, swapped, failures = _sweep(1000)
    assert swapped == 0
    assert share >= 0.99, f"{share:.3f}\n" + "\n".join(failures[:30])


@pytest.mark.parametrize("drop", ["a leg", "an arm and a leg"])
def test_what_is_not_a_humanoid_is_refused_with_the_reason(drop: str) -> None:
    rig = Rig(forward_kinematics(generate_clip("walk", np.random.default_rng(1))))
    for root in ["thigh_l"] + (["upperarm_r"] if drop != "a leg" else []):
        for i in sorted(_subtree(rig, rig.index(root)), reverse=True):
            rig.remove(i)
    rig.names = [f"j{i}" for i in range(len(rig.names))]
    with pytest.raises(SkeletonMappingError, match="by structure"):
        map_to_common(rig.points(30.0))


@st.composite
def _random_skeletons(draw: st.DrawFn) -> PointMotion:
    n = draw(st.integers(1, 40))
    parents = [-1] + [draw(st.integers(0, i - 1)) for i in range(1, n)]
    frames = draw(st.integers(1, 4))
    coordinate = st.floats(-1e4, 1e4, allow_nan=False) | st.sampled_from([0.0, 1.0, np.nan])
    values = draw(st.lists(coordinate, min_size=frames * n * 3, max_size=frames * n * 3))
    positions = np.asarray(values, dtype=np.float64).reshape(frames, n, 3)
    rest = positions[0] if draw(st.booleans()) else np.zeros((n, 3))
    return PointMotion(
        names=[f"p{i}" for i in range(n)],
        positions=positions,
        fps=30.0,
        parents=parents,
        meta={"rest": rest},
    )


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(points=_random_skeletons())
def test_any_hierarchy_maps_completely_or_fails_with_a_mapping_error(points: PointMotion) -> None:
    try:
        common = map_to_common(points)
    except SkeletonMappingError:
        return
    assert common.report.complete and common.positions.shape == (points.n_frames, 20, 3)


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 10_000), drop=st.integers(0, 26), extra=st.integers(0, 26))
def test_mangled_humanoids_map_or_fail_with_a_mapping_error(
    seed: int, drop: int, extra: int
) -> None:
    rig = Rig(forward_kinematics(generate_clip("walk", np.random.default_rng(seed))))
    rig.remove(drop % len(rig.names))
    host = extra % len(rig.names)
    rig.add("prop", host, rig.frames[host] + 50.0, rig.rest[host] + 50.0)
    rig.names = [f"j{i}" for i in range(len(rig.names))]
    try:
        common = map_to_common(rig.points(30.0))
    except SkeletonMappingError:
        return
    assert common.report.complete and np.isfinite(common.positions).all()


def _points(chains: dict[str, tuple[str | None, tuple[float, float, float]]]) -> PointMotion:
    """A point skeleton from ``name: (parent, position)``, two still frames."""
    names = list(chains)
    parents = [names.index(p) if p is not None else -1 for p, _ in chains.values()]
    pose = np.array([xyz for _, xyz in chains.values()], dtype=np.float64)
    return PointMotion(
        names=names,
        positions=np.stack([pose, pose]),
        fps=30.0,
        parents=parents,
        meta={"rest": pose},
    )


def _leg(prefix: str, top: str, x: float, z: float, y: float) -> dict[str, Any]:
    return {
        f"{prefix}hip": (top, (x, y, z)),
        f"{prefix}knee": (f"{prefix}hip", (x, y / 2, z + 2)),
        f"{prefix}ankle": (f"{prefix}knee", (x, 4.0, z)),
        f"{prefix}toe": (f"{prefix}ankle", (x, 0.0, z + 8)),
    }


def test_a_quadruped_is_refused_because_its_trunk_lies_flat() -> None:
    dog: dict[str, Any] = {
        "pelvis": (None, (0.0, 60.0, 0.0)),
        "chest": ("pelvis", (0.0, 60.0, 60.0)),
        "neck": ("chest", (0.0, 75.0, 75.0)),
        "head": ("neck", (0.0, 80.0, 95.0)),
        "tail": ("pelvis", (0.0, 62.0, -30.0)),
    }
    for prefix, top, x, z in (("hl", "pelvis", 10, 0), ("hr", "pelvis", -10, 0)):
        dog |= _leg(prefix, top, x, z, 55.0)
    for prefix, top, x, z in (("fl", "chest", 10, 60), ("fr", "chest", -10, 60)):
        dog |= _leg(prefix, top, x, z, 55.0)
    with pytest.raises(SkeletonMappingError, match="not an upright body"):
        map_to_common(_points(dog))


def test_a_single_chain_and_a_hand_are_refused_with_the_reason() -> None:
    chain = _points({f"j{i}": (f"j{i - 1}" if i else None, (0.0, 10.0 * i, 0.0)) for i in range(8)})
    with pytest.raises(SkeletonMappingError, match=r"five extremities.*1 end"):
        map_to_common(chain)
    hand: dict[str, Any] = {"wrist": (None, (0.0, 0.0, 0.0))}
    for f in range(5):
        hand |= {
            f"f{f}a": ("wrist", (f - 2.0, 8.0, 0.0)),
            f"f{f}b": (f"f{f}a", (f - 2.0, 11.0, 0.0)),
            f"f{f}c": (f"f{f}b", (f - 2.0, 13.0, 0.0)),
        }
    with pytest.raises(SkeletonMappingError, match="by structure: no chest"):
        map_to_common(_points(hand))


def test_names_that_contradict_the_geometry_make_the_mapping_unsure() -> None:
    points = forward_kinematics(generate_clip("walk", np.random.default_rng(2)))
    assert points.parents is not None
    swapped = [n.replace("_l", "_X").replace("_r", "_l").replace("_X", "_r") for n in points.names]
    rest = points.meta["rest"]
    assert isinstance(rest, np.ndarray)
    found = map_structure(points.names, points.parents, rest, points.positions)
    assert found.confidence == 1.0 and found.notes == []
    mirrored = map_structure(swapped, points.parents, rest, points.positions)
    assert mirrored.confidence < 0.5 and "left-handed" in mirrored.notes[-1]
    with pytest.raises(SkeletonMappingError, match="unsure in every pose"):
        map_structure_any(swapped, points.parents, [rest], points.positions)


def test_an_unmappable_file_is_named_in_the_error(tmp_path: Path) -> None:
    from motion.clip import BvhClip, BvhJoint
    from motion.formats.bvh import write_bvh
    from motion.pipeline import read_common

    joints = [
        BvhJoint("a", -1, np.zeros(3), ("Xposition", "Yposition", "Zposition")),
        BvhJoint("b", 0, np.array([0.0, 10.0, 0.0]), ("Zrotation",), np.array([0.0, 10.0, 0])),
    ]
    path = write_bvh(BvhClip(joints, np.zeros((3, 4)), 1 / 30), tmp_path / "stick.bvh")
    with pytest.raises(SkeletonMappingError, match=r"^stick\.bvh: .*five extremities") as caught:
        read_common(path)
    assert "HipCenter" in caught.value.missing
