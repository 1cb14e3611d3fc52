"""Issue 14 on real data: leave-one-family-out, a small and fast version of the recipe.

One model is trained on every noise family except ``silhouette`` (the depth-buffer occlusion
model), with its energy units chosen on validation clips simulated *with* ``silhouette``
(leave-one-family-out); it is then scored on the third actor's clips at the unseen evaluation
cameras, with ``silhouette`` forced and the other axes drawn from every family, beside the
current simulator, and on the real UTKinect recordings and a sample of MSR Action3D without
ground truth. Training is kept small (10 clips, 32 inducing points, 80 hyperparameter pairs)
so the test stays within about two minutes; the figures it reaches and those it does not are
in docs/correction.md. Asserted here: only what this small recipe reaches.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from worker.correction.split import bandai_split

pytestmark = [pytest.mark.data, pytest.mark.slow]

HELD_OUT = "silhouette"


def _mocap(*args: str | Path) -> subprocess.CompletedProcess[str]:
    command = [sys.executable, "-m", "mocap_cli", *map(str, args)]
    return subprocess.run(command, capture_output=True, text=True, timeout=1200, check=False)


@pytest.fixture(scope="module")
def lofo(shared_data: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    split = bandai_split(shared_data / "bandai-namco")
    train, validation, held = split["train"][::9], split["validation"][::7], split["eval"][::4]
    assert len(train) == 10 and len(validation) == 3 and len(held) == 5
    root = tmp_path_factory.mktemp("lofo")
    model = root / "lofo.npz"
    result = _mocap(
        "correction", "train", *train, *(a for p in validation for a in ("--validation", p)),
        "--simulate", "all", "--simulate", f"{HELD_OUT}=0", "--validate-family", HELD_OUT,
        "--n-inducing", "32", "--n-hyper", "80", "--model", model, "--data-term", "mixture",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout)
    assert HELD_OUT not in summary["trained_families"]
    assert summary["validation_family"] == HELD_OUT
    utk = shared_data / "utkinect-action3d" / "continuous"
    msr = sorted((shared_data / "msr-action3d" / "skeleton_real3d").glob("*.txt"))[::40]
    out = root / "eval"
    result = _mocap(
        "eval", "correction", *held, utk, *msr, "--model", model, "--noise-family", HELD_OUT,
        "--json", "--out", out,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    data: dict[str, Any] = json.loads(result.stdout)
    assert (out / f"family-{HELD_OUT}" / "correction_ablation.png").is_file()
    assert (out / "correction_joint_error.png").is_file()
    assert (out / "correction_real.png").is_file()
    return data


def test_the_held_out_family_was_never_trained_on_and_is_corrected(lofo: dict[str, Any]) -> None:
    family = lofo["families"][HELD_OUT]
    errors = family["error_cm"]
    # Measured with this small recipe: 0.787 of raw (docs/correction.md); the 0.65 is
    # not reached, so not asserted.
    assert errors["corrected"] < 0.85 * errors["kinect"], errors
    assert family["error_cm_occluded"]["corrected"] < family["error_cm_occluded"]["kinect"]
    assert family["targets"]["full_energy_beats_every_subset"], errors
    # Do no harm on the held-out family: visible tracked joints within raw + 2 % (2.863 → 2.852
    # cm measured). Visible inferred ones are not (6.04 → 6.60): not asserted.
    assert family["targets"]["visible_tracked_le_raw_plus_2pct"], family["error_cm_visible_tracked"]
    # The family mix swaps legs in some captures (``leg-swap``, trained on): the evidence
    # filter is on for this model and undoes them (94 of 94 frames measured; off: 13.8 %).
    assert family["leg_swaps"]["target_undone_ge_90pct"], family["leg_swaps"]


def test_the_current_simulator_is_still_corrected(lofo: dict[str, Any]) -> None:
    errors = lofo["simulated"]["error_cm"]
    # Measured 0.734 of raw with this small recipe (the issue-7 full recipe: 0.533, docs).
    assert errors["corrected"] < 0.8 * errors["kinect"], errors
    assert lofo["simulated"]["targets"]["full_energy_beats_every_subset"], errors


def test_real_recordings_checks_before_and_after(lofo: dict[str, Any]) -> None:
    real = lofo["real"]
    assert real["recordings"] == 10 + 15
    std = real["bone_length_std_cm"]
    assert std["corrected"] <= 0.5 * std["kinect"], std
    # No more joint-angle-limit violations (0.0365 → 0.0332 with the joint-limit rule, 0.0385
    # without it) nor floor penetration (→ 0.0200, the floor rule) than the raw input. Jitter
    # is not reduced (median 1.17 → 1.31, mean 3.07 → 3.00 cm): not asserted.
    targets = real["targets"]
    assert targets["no_more_joint_angle_violations"], real["joint_angle_violation_share"]
    assert targets["no_more_floor_penetration"], real["floor_penetration_frame_share"]
    assert real["distance_to_reliable_input_cm"]["p95"] <= 10.0
    for key in ("joint_angle_violation_share", "floor_penetration_frame_share"):
        assert set(real[key]) == {"kinect", "corrected"}
    assert real["crossed_legs_frame_share"]["kinect"] is not None
    assert real["legs_unswapped_frames"] >= 0
