"""The synthesis model on generated walks: fit, sample, export, persistence, typed errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pybvh
import pytest
from sklearn.base import clone

from motion.clip import BvhClip, BvhJoint
from motion.formats.bvh import read_bvh, write_bvh
from motion.kinematics import forward_kinematics, local_translations
from worker.synthesis.errors import (
    ClipTooShortError,
    ModelFileError,
    SkeletonMismatchError,
    TooFewClipsError,
)
from worker.synthesis.model import AMPLITUDE_WEIGHT, MotionSynthesisModel
from worker.synthesis.representation import build_structure, one_skeleton, represent

FAST: dict[str, Any] = {"max_iter": 15, "max_opt_rows": 200, "n_inducing": 20, "exact_max": 60}


@pytest.fixture(scope="module")
def model(walk_clips: list[BvhClip]) -> MotionSynthesisModel:
    return MotionSynthesisModel(**FAST).fit(walk_clips)


def test_partitions_follow_the_hierarchy(walk_clips: list[BvhClip]) -> None:
    s = build_structure(walk_clips, ["a", "b", "c", "d"])
    names = {s.joints[int(j)].name: int(p) for j, p in zip(s.modelled, s.partition, strict=True)}
    assert s.joints[s.pelvis].name == "pelvis"
    assert names["calf_l"] == names["foot_l"] == names["thigh_l"]
    assert names["calf_l"] != names["calf_r"]
    assert names["lowerarm_l"] == names["clavicle_l"] != names["spine_02"]
    # A_i: the wrist's ancestors are the elbow, shoulder and clavicle of its own arm
    k = [s.joints[int(j)].name for j in s.modelled].index("hand_l")
    assert [s.joints[int(s.modelled[a])].name for a in s.ancestors[k]] == [
        "clavicle_l",
        "upperarm_l",
        "lowerarm_l",
    ]


def test_representation_is_lossless_for_the_root_path(walk_clips: list[BvhClip]) -> None:
    s = build_structure(walk_clips, ["a", "b", "c", "d"])
    data = represent(walk_clips[1], s)
    steps = np.linalg.norm(data.root_motion[1:, :2], axis=1)
    truth = np.linalg.norm(np.diff(data.root_pos[:, [0, 2]], axis=0), axis=1)
    np.testing.assert_allclose(steps, truth, atol=1e-9)


def test_sample_is_reproducible_and_varies(model: MotionSynthesisModel) -> None:
    a = model.sample(60, np.random.default_rng(1))
    b = model.sample(60, np.random.default_rng(1))
    c = model.sample(60, np.random.default_rng(2))
    assert a.n_frames == 60 and np.isfinite(a.values).all()
    np.testing.assert_array_equal(a.values, b.values)
    assert np.abs(a.values - c.values).max() > 1.0


def test_variant_stays_in_the_training_range(
    model: MotionSynthesisModel, walk_clips: list[BvhClip]
) -> None:
    clip = model.sample(240, np.random.default_rng(3))
    pos = forward_kinematics(clip).positions
    train = np.concatenate([forward_kinematics(c).positions for c in walk_clips])
    height = pos[..., 1].max(axis=1) - pos[..., 1].min(axis=1)
    train_height = train[..., 1].max(axis=1) - train[..., 1].min(axis=1)
    assert 0.8 * train_height.min() < np.median(height) < 1.2 * train_height.max()
    root = pos[:, 0, [0, 2]]
    speed = np.linalg.norm(np.diff(root, axis=0), axis=1).mean() * clip.fps
    assert speed > 20.0  # a walk travels (cm/s)


def test_variant_opens_in_our_reader_and_in_pybvh(
    model: MotionSynthesisModel, tmp_path: Path
) -> None:
    clip = model.sample(50, np.random.default_rng(4))
    path = write_bvh(clip, tmp_path / "variant.bvh")
    again = read_bvh(path)
    assert again.joint_names == clip.joint_names and again.n_frames == 50
    np.testing.assert_allclose(again.values, clip.values)
    other = pybvh.read_bvh_file(path, warn_on_world_up_disagreement=False)
    pos = pybvh.frames_to_node_positions(other, centered="world")
    assert np.asarray(pos).shape[0] == 50
    ours = forward_kinematics(again, end_sites=False).positions
    assert np.asarray(pos).shape[1] >= ours.shape[1]


def test_save_load_round_trip(model: MotionSynthesisModel, tmp_path: Path) -> None:
    path = model.save(tmp_path / "m.npz")
    again = MotionSynthesisModel.load(path)
    np.testing.assert_allclose(
        again.sample(30, np.random.default_rng(5)).values,
        model.sample(30, np.random.default_rng(5)).values,
    )


def test_gait_phase_recovers_a_cycle() -> None:
    from worker.synthesis.model import gait_phase

    t = np.arange(200, dtype=np.float64)
    rng = np.random.default_rng(0)
    frames = []
    for rate, shift in ((0.20, 0.0), (0.25, 1.0)):
        a = rate * t + shift
        noise = 0.05 * rng.normal(size=t.size)
        cols = [np.cos(a), np.sin(a), 0.5 * np.cos(a + 0.3), 0.8 * np.sin(a) + noise]
        frames.append(np.stack(cols, 1))
    tempo, offset = gait_phase(frames, np.arange(4))
    # the same direction of rotation for both clips, at their own rates
    np.testing.assert_allclose(np.abs(tempo), [0.20, 0.25], atol=2e-3)
    assert np.sign(tempo[0]) == np.sign(tempo[1])
    # the phase difference between the clips at frame 0 is their shift
    diff = np.angle(np.exp(1j * (offset[1] - offset[0])))
    assert abs(abs(diff) - 1.0) < 0.05


def test_acceptance_test_uses_the_training_speeds(model: MotionSynthesisModel) -> None:
    lo, hi = model.speed_range_
    assert 0 <= lo <= hi
    width = model.width_
    rp0 = 6 * model.structure_.n_modelled
    fps = 1.0 / model.structure_.frame_time
    frames = np.zeros((90, width))
    frames[:, rp0 + 4] = 0.5 * (lo + hi) / fps  # cm per frame along x
    assert model.acceptance_violation(frames) == 0.0
    frames[30:, rp0 + 4] = 2.0 * hi / fps  # the last second twice the fastest training one
    # the last second is one of the windows
    assert model.acceptance_violation(frames) == pytest.approx(2.0 * hi - 1.1 * hi, rel=1e-6)
    np.testing.assert_allclose(model.window_speeds(frames)[-1], 2.0 * hi)
    if lo > 0:
        frames[30:, rp0 + 4] = 0.5 * lo / fps  # the last second half the slowest one
        assert model.acceptance_violation(frames) > 0.0
    clip, rejected, accepted = model.sample_checked(40, np.random.default_rng(9))
    assert clip.n_frames == 40 and rejected >= 0
    assert accepted or rejected == model.accept_retries
    strict = MotionSynthesisModel(**model.get_params())
    assert strict.get_params()["accept_retries"] == model.accept_retries


def test_clone_keeps_the_parameters_and_forgets_the_fit(model: MotionSynthesisModel) -> None:
    twin = clone(model)
    assert twin.get_params() == model.get_params()
    assert not hasattr(twin, "models_")


def test_corrupt_model_files(tmp_path: Path) -> None:
    with pytest.raises(ModelFileError, match="not found"):
        MotionSynthesisModel.load(tmp_path / "missing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a bundle at all")
    with pytest.raises(ModelFileError, match=r"junk\.npz"):
        MotionSynthesisModel.load(junk)
    other = tmp_path / "other.npz"
    np.savez(other, meta=np.array('{"format": "something-else", "version": 1}'))
    with pytest.raises(ModelFileError, match="something"):
        MotionSynthesisModel.load(other)


def test_bad_training_sets(walk_clips: list[BvhClip]) -> None:
    with pytest.raises(TooFewClipsError):
        MotionSynthesisModel(**FAST).fit(walk_clips[:1])
    short = BvhClip(
        joints=walk_clips[1].joints,
        values=walk_clips[1].values[:5],
        frame_time=walk_clips[1].frame_time,
    )
    with pytest.raises(ClipTooShortError, match=r"short\.bvh"):
        MotionSynthesisModel(**FAST).fit([walk_clips[0], short], ["a.bvh", "short.bvh"])
    renamed = [
        BvhJoint(j.name + "_x", j.parent, j.offset, j.channels, j.end_site)
        for j in walk_clips[1].joints
    ]
    other = BvhClip(
        joints=renamed, values=walk_clips[1].values, frame_time=walk_clips[1].frame_time
    )
    with pytest.raises(SkeletonMismatchError, match=r"b\.bvh"):
        MotionSynthesisModel(**FAST).fit([walk_clips[0], other], ["a.bvh", "b.bvh"])
    longer = [
        BvhJoint(j.name, j.parent, j.offset * 1.5, j.channels, j.end_site)
        for j in walk_clips[1].joints
    ]
    scaled = BvhClip(
        joints=longer, values=walk_clips[1].values, frame_time=walk_clips[1].frame_time
    )
    with pytest.raises(SkeletonMismatchError, match="different skeletons: 50%"):
        MotionSynthesisModel(**FAST).fit([walk_clips[0], scaled], ["a.bvh", "b.bvh"])


def _under_a_root(clip: BvhClip, pelvis_offset: np.ndarray) -> BvhClip:
    """The clip below a still ``joint_Root`` (as Bandai-Namco writes it), its pelvis offset set."""
    root = BvhJoint("joint_Root", -1, np.zeros(3), clip.joints[0].channels)
    pelvis = clip.joints[0]
    joints = [
        root,
        BvhJoint(pelvis.name, 0, pelvis_offset, pelvis.channels, pelvis.end_site),
        *(
            BvhJoint(j.name, j.parent + 1, j.offset, j.channels, j.end_site)
            for j in clip.joints[1:]
        ),
    ]
    still = np.zeros((clip.n_frames, len(root.channels)))
    return BvhClip(
        joints=joints, values=np.hstack([still, clip.values]), frame_time=clip.frame_time
    )


def test_an_offset_that_position_channels_override_is_not_the_skeleton(
    walk_clips: list[BvhClip],
) -> None:
    a = _under_a_root(walk_clips[0], np.array([0.0, 93.9, -3.0]))
    b = _under_a_root(walk_clips[1], np.array([0.8, 94.0, -452.2]))
    clips, notes = one_skeleton([a, b], ["a.bvh", "b.bvh"])
    assert notes == [] and clips[1] is b
    assert MotionSynthesisModel(**FAST).fit([a, b]).training_notes_ == []


def test_one_actors_slightly_longer_bones_are_retargeted_with_a_note(
    walk_clips: list[BvhClip],
) -> None:
    a = walk_clips[0]
    longer = [
        BvhJoint(j.name, j.parent, j.offset * 1.03, j.channels, j.end_site)
        for j in walk_clips[1].joints
    ]
    b = BvhClip(joints=longer, values=walk_clips[1].values, frame_time=a.frame_time)
    clips, notes = one_skeleton([a, b], ["a.bvh", "b.bvh"])
    assert len(notes) == 1 and "b.bvh" in notes[0] and "3.0%" in notes[0]
    assert clips[0] is a
    bones = slice(1, None)  # the root's translation is the motion's own
    np.testing.assert_allclose(
        local_translations(clips[1])[0, bones], local_translations(a)[0, bones], atol=1e-9
    )
    np.testing.assert_array_equal(clips[1].values, b.values)  # rotations and root motion kept
    assert MotionSynthesisModel(**FAST).fit([a, b], ["a.bvh", "b.bvh"]).training_notes_ == notes


def test_compact_export_keeps_the_motion(model: MotionSynthesisModel) -> None:
    full = model.sample(40, np.random.default_rng(8))
    compact = model.sample(40, np.random.default_rng(8), compact=True)
    assert compact.joints[0].parent == -1
    assert all(not any(c.endswith("position") for c in j.channels) for j in compact.joints[1:])
    a, b = forward_kinematics(full), forward_kinematics(compact)
    for name in ("pelvis", "head", "foot_l", "hand_r"):
        np.testing.assert_allclose(
            a.positions[:, a.names.index(name)], b.positions[:, b.names.index(name)], atol=1e-6
        )


def test_clock_harmonics_add_columns_and_inputs() -> None:
    from worker.synthesis.model import _clock_columns

    angle = np.linspace(0.0, 4.0, 9)
    one, three = _clock_columns(angle, 0.3, 1), _clock_columns(angle, 0.3, 3)
    assert one.shape == (9, 3) and three.shape == (9, 7)
    np.testing.assert_allclose(three[:, :2], one[:, :2])
    np.testing.assert_allclose(three[:, 4], np.cos(3 * angle))
    np.testing.assert_allclose(three[:, 5], np.sin(3 * angle))
    assert np.all(three[:, -1] == 0.3)


def test_a_bundle_without_harmonics_loads_with_one(
    walk_clips: list[BvhClip], tmp_path: Path
) -> None:
    import json

    first = MotionSynthesisModel(**FAST, phase_harmonics=1).fit(walk_clips)
    path = first.save(tmp_path / "m.npz")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"]))
    del meta["params"]["phase_harmonics"]  # as written before the parameter existed
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "old.npz", **arrays)
    old = MotionSynthesisModel.load(tmp_path / "old.npz")
    assert old.phase_harmonics == 1 and old.width_ == first.width_
    np.testing.assert_allclose(
        old.sample(30, np.random.default_rng(2)).values,
        first.sample(30, np.random.default_rng(2)).values,
    )


def test_harmonics_widen_the_frame_and_sample(walk_clips: list[BvhClip]) -> None:
    one = MotionSynthesisModel(**FAST, phase_harmonics=1).fit(walk_clips)
    three = MotionSynthesisModel(**FAST, phase_harmonics=3).fit(walk_clips)
    assert three.width_ == one.width_ + 4
    clip = three.sample(40, np.random.default_rng(0))
    assert clip.n_frames == 40 and np.isfinite(clip.values).all()


def test_acceptance_test_asks_the_takes_amplitude(
    model: MotionSynthesisModel, walk_clips: list[BvhClip], tmp_path: Path
) -> None:
    import json

    _, _, _, _, frames = model.training_frames(walk_clips)
    lo, hi = model.amplitude_range_ or (0.0, 0.0)
    takes = [model.frames_amplitude(f) for f in frames]
    assert 0 < lo <= hi and min(takes) == pytest.approx(lo) and max(takes) == pytest.approx(hi)
    take = frames[int(np.argmin(takes))]
    damped = take.copy()
    damped[:, : 3 * model.structure_.n_modelled] *= 0.5  # every joint half-way to its mean
    assert model.frames_amplitude(damped) < 0.8 * lo
    saved = model.accept_amplitude_margin
    try:
        model.set_params(accept_amplitude_margin=-1.0)  # off: the speeds alone decide
        off = model.acceptance_violation(damped)
        model.set_params(accept_amplitude_margin=0.0)
        assert model.acceptance_violation(take) == pytest.approx(off, abs=1e-9)
        short = (lo - model.frames_amplitude(damped)) / lo * model.pace_range_[0]
        assert model.acceptance_violation(damped) == pytest.approx(off + AMPLITUDE_WEIGHT * short)
        assert model.acceptance_violation(damped) > off
        # a piece of a long variant is not asked for it
        assert model.acceptance_violation(damped, amplitude=False) == pytest.approx(off)
        model.set_params(accept_amplitude_margin=0.9)  # a floor of a tenth of the takes'
        assert model.acceptance_violation(damped) == pytest.approx(off, abs=1e-9)
    finally:
        model.set_params(accept_amplitude_margin=saved)
    again = MotionSynthesisModel.load(model.save(tmp_path / "m.npz"))
    assert again.amplitude_range_ == pytest.approx(model.amplitude_range_)
    assert again.frames_amplitude(damped) == pytest.approx(model.frames_amplitude(damped))
    # a bundle written before the amplitude statistics: loads, and the check is off
    with np.load(tmp_path / "m.npz") as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"]))
    del meta["amplitude"]
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "old.npz", **arrays)
    old = MotionSynthesisModel.load(tmp_path / "old.npz")
    assert old.amplitude_range_ is None
    old.set_params(accept_amplitude_margin=0.0)
    assert old.acceptance_violation(damped) == pytest.approx(off, abs=1e-9)


def test_phase_anchor_pulls_the_draw_to_the_takes_cycle(
    model: MotionSynthesisModel, walk_clips: list[BvhClip]
) -> None:
    _, _, _, _, frames = model.training_frames(walk_clips)
    coef = model.anchor_coef_
    assert coef is not None
    out = np.concatenate([u.out for u in model.units_])
    assert coef.shape == (2 * model.phase_anchor_harmonics + 1, out.size)
    # the mean cycle reproduces the takes' mean over the phase and explains part of the swing
    allf = np.concatenate(frames)
    np.testing.assert_allclose(coef[0], allf[:, out].mean(0), atol=0.2 * allf[:, out].std(0).max())
    saved = (model.phase_anchor, model.phase_anchor_band)
    try:
        n = 90
        model.set_params(phase_anchor=0.0)
        off = model.sample_motion(n, np.random.default_rng(4)).frames
        # the mean function replaced by the cycle at every frame
        model.set_params(phase_anchor=1.0, phase_anchor_band=0.0)
        full = model.sample_motion(n, np.random.default_rng(4)).frames
    finally:
        model.set_params(phase_anchor=saved[0], phase_anchor_band=saved[1])
    anchor, gain, _, _ = model._anchor(full, 3)
    root_motion = next(i for i, u in enumerate(model.units_) if u.name == "root_motion")
    offsets = np.cumsum([0] + [u.out.size for u in model.units_])
    assert np.all(gain[offsets[root_motion] : offsets[root_motion + 1]] == 0)
    joints = slice(offsets[2], offsets[-1])
    # with gain 1 a joint's draw is the cycle plus the (learned, coloured) noise only
    resid_full = np.abs(full[3:, out][:, joints] - anchor[3:, joints]).mean()
    resid_off = np.abs(off[3:, out][:, joints] - model._anchor(off, 3)[0][3:, joints]).mean()
    assert resid_full < resid_off
    assert np.isfinite(full).all()


def test_a_bundle_without_the_cycle_loads_with_the_anchor_off(
    walk_clips: list[BvhClip], tmp_path: Path
) -> None:
    import json

    first = MotionSynthesisModel(**FAST, phase_anchor=0.0).fit(walk_clips)
    path = first.save(tmp_path / "m.npz")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files if k != "anchor_coef"}
    meta = json.loads(str(arrays["meta"]))
    for key in ("phase_anchor", "phase_anchor_harmonics"):
        del meta["params"][key]  # as written before the parameters existed
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "old.npz", **arrays)
    old = MotionSynthesisModel.load(tmp_path / "old.npz")
    assert old.anchor_coef_ is None and old.phase_anchor == 0.0
    old.set_params(phase_anchor=0.5)  # no cycle: nothing to pull towards
    np.testing.assert_allclose(
        old.sample(30, np.random.default_rng(2)).values,
        first.sample(30, np.random.default_rng(2)).values,
    )
    again = MotionSynthesisModel.load(path)
    saved, loaded = first.anchor_coef_, again.anchor_coef_
    assert saved is not None and loaded is not None
    np.testing.assert_allclose(loaded, saved)


def test_a_tracked_anchor_pulls_below_its_level_only(model: MotionSynthesisModel) -> None:
    saved = (model.phase_anchor, model.phase_anchor_band, model.phase_anchor_level)
    settings = {
        "off": (0.0, 0.0, 1.0),
        "constant": (0.3, 0.0, 1.0),
        "always": (0.3, 0.05, 1e3),  # the coherence is always far below the level
        "never": (0.3, 0.05, -1e3),
        "tracked": (0.3, 0.05, 1.0),
    }
    draws = {}
    try:
        for key, (gain, band, level) in settings.items():
            model.set_params(phase_anchor=gain, phase_anchor_band=band, phase_anchor_level=level)
            draws[key] = model.sample_motion(60, np.random.default_rng(3)).frames
        _, _, _, track = model._anchor(draws["tracked"], 3)
    finally:
        model.set_params(
            phase_anchor=saved[0], phase_anchor_band=saved[1], phase_anchor_level=saved[2]
        )
    assert track[0] > 0 and track[1] == pytest.approx(0.05) and track[3] > 0
    np.testing.assert_allclose(draws["always"], draws["constant"])
    np.testing.assert_allclose(draws["never"], draws["off"])
    assert np.isfinite(draws["tracked"]).all()
    np.testing.assert_allclose(draws["tracked"][:3], draws["off"][:3])
