"""Joint centres from markers placed on generated motions by a documented placement (issue 12).

The placement is ``motion/sample_markers.py``'s table; the estimates are ``motion/markers.py``'s
methods (Harrington's hip regression, Plug-in Gait's chord function), which do not invert it.
"""

from __future__ import annotations

import numpy as np
import pytest

from motion import skeleton
from motion.errors import SkeletonMappingError
from motion.kinematics import forward_kinematics
from motion.mapping import map_to_common
from motion.markers import chord
from motion.sample_data import CLASSES, generate_clip
from motion.sample_markers import MEDIAL, place_markers


def _errors(seed: int, medial: frozenset[str], units: str = "cm") -> np.ndarray:
    clip = generate_clip(CLASSES[seed % len(CLASSES)], np.random.default_rng(seed))
    joints = map_to_common(forward_kinematics(clip)).positions
    scale = {"cm": 1.0, "mm": 10.0, "m": 0.01}[units]
    markers = place_markers(joints * scale, fps=clip.fps, cm=1.0 / scale, medial=medial)
    markers.units = units
    estimated = map_to_common(markers)
    assert estimated.report.table == "markers"
    assert set(estimated.report.origins.values()) == {"derived"}
    return np.asarray(np.linalg.norm(estimated.positions - joints * scale, axis=2) / scale)


@pytest.mark.parametrize(
    ("medial", "units"),
    [(MEDIAL, "cm"), (MEDIAL, "mm"), (frozenset({"elbow"}), "m")],
    ids=["medial markers", "millimetres", "knees and ankles by the chord function"],
)
def test_every_joint_centre_within_3_cm(medial: frozenset[str], units: str) -> None:
    worst = np.max([_errors(seed, medial, units).max(axis=0) for seed in range(16)], axis=0)
    assert worst.max() <= 3.0, dict(zip(skeleton.JOINTS, worst.round(2), strict=True))


def test_the_chord_function_keeps_its_right_angle_and_offset() -> None:
    top = np.array([[0.0, 0.0, 0.0]])
    lateral = np.array([[6.0, -40.0, 0.0]])
    wand = np.array([[8.0, -20.0, 0.0]])
    centre = chord(top, wand, lateral, 5.0)
    assert np.linalg.norm(centre - lateral) == pytest.approx(5.0)
    assert float(np.sum((top - centre) * (lateral - centre))) == pytest.approx(0.0, abs=1e-9)
    assert centre[0, 0] < lateral[0, 0]  # medial: away from the wand


def test_a_leg_only_marker_set_names_what_it_cannot_give() -> None:
    clip = generate_clip("walk", np.random.default_rng(5))
    markers = place_markers(map_to_common(forward_kinematics(clip)).positions, fps=clip.fps)
    keep = [
        i
        for i, n in enumerate(markers.names)
        if n[1:] in {"ASI", "PSI", "THI", "KNE", "TIB", "ANK", "TOE", "KNM", "MED"}
    ]
    markers.names = [markers.names[i] for i in keep]
    markers.positions = markers.positions[:, keep]
    with pytest.raises(SkeletonMappingError, match="ShoulderLeft") as caught:
        map_to_common(markers)
    assert "HipLeft" not in caught.value.missing and "KneeLeft" not in caught.value.missing
