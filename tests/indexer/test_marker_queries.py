"""A marker TRC, through the TRC reader and the marker estimates, finds its own clip (issue 12)."""

from __future__ import annotations

from pathlib import Path

import pytest

from indexer.library_index import LibraryIndex
from motion.formats.bvh import read_bvh
from motion.formats.trc import write_trc
from motion.kinematics import forward_kinematics
from motion.mapping import map_to_common
from motion.pipeline import read_common, read_normalised
from motion.sample_markers import place_markers


@pytest.mark.parametrize("clip", ["kick_01.bvh", "wave_02.bvh", "walk_00.bvh"])
def test_a_marker_recording_of_a_clip_finds_that_clip(
    built: tuple[Path, Path], tmp_path: Path, clip: str
) -> None:
    lib, index = built
    source = read_bvh(lib / clip)
    joints = map_to_common(forward_kinematics(source)).positions
    markers = place_markers(joints, fps=source.fps)
    markers.units = "cm"
    trc = write_trc(markers, tmp_path / "markers.trc", units="mm")
    assert read_common(trc).report.table == "markers"
    query = read_normalised(trc)
    with LibraryIndex(index) as library:
        hits, _ = library.search(query, k=3)
    assert hits[0].source_path.endswith(clip)
