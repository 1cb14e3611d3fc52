"""The structural mapper against the name tables on every real BVH rig we have (data tier).

With the names hidden, every Bandai-Namco (datasets 1 and 2) and CMU clip must map onto the same
source joints as its table, but for the hands: those tables' hand is degenerate (a zero-length
End Site at the wrist, 0.7-unit finger bones) and the mapper derives one a hand's length out.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from motion import skeleton
from motion.formats.bvh import read_bvh
from motion.kinematics import forward_kinematics
from motion.mapping import map_to_common

BODY = [i for i, name in enumerate(skeleton.JOINTS) if not name.startswith("Hand")]


@pytest.mark.data
def test_every_real_rig_maps_by_structure_as_its_table_does(shared_data: Path) -> None:
    files = sorted((shared_data / "bandai-namco").glob("dataset-*/data/*.bvh"))
    files += sorted((shared_data / "cmu-sample").glob("**/*.bvh"))
    assert len(files) >= 400
    disagree = []
    for path in files:
        points = forward_kinematics(read_bvh(path))
        table = map_to_common(points)
        points.names = [f"j{i}" for i in range(len(points.names))]
        structure = map_to_common(points)
        assert structure.report.table == "structure", path.name
        gap = np.abs(structure.positions[:, BODY] - table.positions[:, BODY]).max()
        if gap > 1e-9:
            disagree.append(f"{path.name}: {gap:.2f}")
    assert not disagree, disagree[:10]
