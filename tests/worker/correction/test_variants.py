"""The variant runner behind the do-no-harm table (``worker.correction.variants``)."""

from __future__ import annotations

from worker.correction.model import CorrectionModel
from worker.correction.simulator import SimulatedRecording
from worker.correction.stats import Recording
from worker.correction.variants import VARIANTS, score_pairs, score_real


def test_variants_change_what_they_name_and_are_scored_raw_against_corrected(
    small_model: CorrectionModel, train_pairs: list[SimulatedRecording]
) -> None:
    pairs = train_pairs[:2]
    quadratic = VARIANTS["u_R=0.4-quadratic"](small_model, True)
    assert (
        quadratic.weights.data_term == "quadratic" and quadratic.weights.reliability_unit_cm == 0.4
    )
    assert VARIANTS["no-length-projection"](small_model, True).settings.length_iterations == 0
    assert not VARIANTS["as-trained"](small_model, False).settings.floor_from_input
    base = score_pairs(pairs, VARIANTS["as-trained"](small_model, True))
    off = score_pairs(pairs, VARIANTS["no-length-projection"](small_model, True))
    assert base["kinect"] == off["kinect"] and base["ratio"] != off["ratio"]
    raw, corrected = base["visible_tracked"]
    assert raw > 0 and corrected > 0 and 0 <= base["vetoed_share"] <= 1
    recs = [Recording(p.kinect, p.tracking, p.fps, p.name) for p in pairs]
    real = score_real(recs, VARIANTS["as-trained"](small_model, True))
    assert real["bone_length_std_cm"][1] < real["bone_length_std_cm"][0]
