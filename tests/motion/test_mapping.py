"""Mapping source skeletons onto the 20 common joints: tables, prefixes, heuristic, errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from motion import skeleton
from motion.clip import PointMotion
from motion.errors import SkeletonMappingError
from motion.mapping import builtin_tables, heuristic_mapping, load_table, map_to_common


def _points(names: list[str], frames: int = 3) -> PointMotion:
    rng = np.random.default_rng(0)
    return PointMotion(names=names, positions=rng.normal(size=(frames, len(names), 3)), fps=30.0)


def _first_names(table_name: str) -> list[str]:
    table = next(t for t in builtin_tables() if t.name == table_name)
    return [alts[0][0] for alts in table.joints.values()]


def test_every_shipped_table_covers_all_twenty_joints() -> None:
    names = {t.name for t in builtin_tables()}
    assert {
        "bandai_namco",
        "cmu",
        "hdm05",
        "mixamo",
        "kinect_v1",
        "kinect_v2",
        "msr_action3d",
        "unreal",
    } <= names
    for table in builtin_tables():
        assert set(table.joints) == set(skeleton.JOINTS), table.name


@pytest.mark.parametrize("table", ["bandai_namco", "cmu", "hdm05", "unreal", "kinect_v2"])
def test_a_skeleton_is_recognised_by_its_own_table(table: str) -> None:
    names = [*_first_names(table), "SomeExtraJoint"]
    common = map_to_common(_points(names))
    assert common.report.table == table
    assert common.report.complete
    assert common.report.unused == ["SomeExtraJoint"]


def test_positions_follow_the_table_and_keep_the_source_values() -> None:
    names = _first_names("cmu")[::-1]
    points = _points(names)
    common = map_to_common(points, table="cmu")
    j = names.index("LeftForeArm")
    np.testing.assert_array_equal(
        common.positions[:, skeleton.INDEX["ElbowLeft"]], points.positions[:, j]
    )


def test_namespace_prefix_and_case_are_ignored() -> None:
    names = ["mixamorig:" + n.upper() for n in _first_names("mixamo")]
    common = map_to_common(_points(names))
    assert common.report.table == "mixamo"


def test_centroid_alternatives_average_several_markers(tmp_path: Path) -> None:
    table = {"name": "markers", "joints": {j: [[f"{j}_a", f"{j}_b"]] for j in skeleton.JOINTS}}
    path = tmp_path / "markers.json"
    path.write_text(json.dumps(table))
    names = [f"{j}_{s}" for j in skeleton.JOINTS for s in "ab"]
    points = _points(names)
    common = map_to_common(points, table=load_table(path))
    expected = points.positions[:, 0:2].mean(axis=1)
    np.testing.assert_allclose(common.positions[:, 0], expected)
    assert common.report.sources["HipCenter"] == "HipCenter_a+HipCenter_b"


def test_tracking_of_a_mapped_joint_is_the_worst_of_its_sources() -> None:
    names = list(skeleton.JOINTS)
    points = _points(names)
    points.tracking = np.full((3, 20), 2, dtype=np.int8)
    points.tracking[1, 5] = 1
    common = map_to_common(points)
    assert common.tracking[1, 5] == 1 and common.tracking[0, 5] == 2


def test_heuristic_maps_an_unknown_but_conventional_rig() -> None:
    names = [
        "Root",
        "Pelvis",
        "Spine1",
        "NeckBase",
        "HeadJoint",
        "L_UpperArm",
        "L_Elbow",
        "L_Wrist",
        "L_HandTip",
        "R_UpperArm",
        "R_Elbow",
        "R_Wrist",
        "R_HandTip",
        "L_Thigh",
        "L_Knee",
        "L_Ankle",
        "L_Toe",
        "R_Thigh",
        "R_Knee",
        "R_Ankle",
        "R_Toe",
    ]
    mapping = heuristic_mapping(names)
    assert names[mapping["ElbowLeft"]] == "L_Elbow"
    assert names[mapping["KneeRight"]] == "R_Knee"
    assert names[mapping["FootLeft"]] == "L_Toe"
    common = map_to_common(_points(names))
    assert common.report.table == "heuristic"
    assert common.report.complete


def test_an_unmappable_skeleton_is_an_error_listing_the_missing_joints() -> None:
    names = ["Hips", "Spine", "Neck", "Head", "Tail1", "Tail2"]
    with pytest.raises(SkeletonMappingError) as info:
        map_to_common(_points(names))
    assert "ElbowLeft" in info.value.missing
    assert "ElbowLeft" in str(info.value)


def test_an_unknown_table_name_is_an_error() -> None:
    with pytest.raises(SkeletonMappingError, match="no mapping table named"):
        map_to_common(_points(list(skeleton.JOINTS)), table="nope")


def test_a_malformed_user_table_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"name": "bad", "joints": {"Elbow": ["x"]}}))
    with pytest.raises(SkeletonMappingError, match="unknown joints"):
        load_table(path)
    path.write_text("{not json")
    with pytest.raises(SkeletonMappingError, match="cannot read"):
        load_table(path)
