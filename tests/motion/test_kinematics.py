"""Forward kinematics against an independent reference, and the rotation conversions."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from motion.clip import BvhClip, BvhJoint
from motion.kinematics import (
    euler_matrices,
    euler_to_expmap,
    expmap_to_euler,
    forward_kinematics,
    global_transforms,
    local_rotations,
    local_translations,
    matrix_to_quaternion,
    quaternion_to_expmap,
)
from tests.support.kinematics import reference_fk

ORDERS = ["".join(p) for p in itertools.permutations("XYZ")]
ATOL = 1e-9

# ----------------------------------------------------------------------------- references


def elementary(axis: str, degrees: float) -> np.ndarray:
    """Rotation by ``degrees`` about one axis, acting on column vectors, written out by hand."""
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return {
        "X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
        "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
    }[axis]


def rodrigues(rotvec: np.ndarray) -> np.ndarray:
    """Matrix of a rotation vector (exponential map), by Rodrigues' formula."""
    theta = float(np.linalg.norm(rotvec))
    if theta == 0.0:
        return np.eye(3)
    x, y, z = rotvec / theta
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + np.sin(theta) * k + (1 - np.cos(theta)) * (k @ k)


def chain_clip(
    layouts: list[tuple[str, ...]], *, n_frames: int = 6, seed: int = 0, end_site: bool = True
) -> BvhClip:
    """A single chain with one joint per channel layout, random offsets and random values."""
    rng = np.random.default_rng(seed)
    joints = [
        BvhJoint(
            name=f"j{i}",
            parent=i - 1,
            offset=rng.uniform(-10, 10, 3),
            channels=layout,
            end_site=rng.uniform(-5, 5, 3) if end_site and i == len(layouts) - 1 else None,
        )
        for i, layout in enumerate(layouts)
    ]
    n_channels = sum(len(layout) for layout in layouts)
    values = rng.uniform(-180, 180, (n_frames, n_channels))
    return BvhClip(joints=joints, values=values, frame_time=1 / 120)


def assert_matches_reference(clip: BvhClip) -> None:
    names, expected_positions, expected_rotations = reference_fk(clip)
    motion = forward_kinematics(clip)
    assert motion.names == names
    np.testing.assert_allclose(motion.positions, expected_positions, rtol=0, atol=ATOL)
    rotations, _ = global_transforms(clip)
    np.testing.assert_allclose(rotations, expected_rotations, rtol=0, atol=ATOL)


def rotations_in(order: str) -> tuple[str, ...]:
    return tuple(f"{axis}rotation" for axis in order)


# ----------------------------------------------------------------------------- the convention


@pytest.mark.parametrize("order", ORDERS)
def test_scipy_intrinsic_sequence_is_the_product_of_axis_rotations_in_file_order(
    order: str,
) -> None:
    # Pins the convention the reference relies on: channels "A B C" give R = R_A · R_B · R_C.
    angles = [37.0, -71.0, 123.0]
    by_hand = elementary(order[0], angles[0]) @ elementary(order[1], angles[1])
    by_hand = by_hand @ elementary(order[2], angles[2])
    scipy_matrix = Rotation.from_euler(order, angles, degrees=True).as_matrix()
    np.testing.assert_allclose(scipy_matrix, by_hand, atol=1e-12)


@pytest.mark.parametrize(
    ("layout", "expected_root", "expected_child"),
    [
        # R = Rz(90)·Rx(90): Rx takes the child offset (0, 1, 0) to (0, 0, 1), Rz leaves it.
        (("Zrotation", "Xrotation"), (0, 0, 3), (0, 0, 4)),
        # R = Rx(90)·Rz(90): Rz takes (0, 1, 0) to (-1, 0, 0), Rx leaves it.
        (("Xrotation", "Zrotation"), (0, 0, 3), (-1, 0, 3)),
        # A position channel replaces only its own component of the offset (0, 0, 3).
        (("Yposition", "Zrotation"), (0, 5, 3), (-1, 5, 3)),
    ],
)
def test_fk_of_a_hand_computed_two_joint_chain(
    layout: tuple[str, ...], expected_root: tuple[float, ...], expected_child: tuple[float, ...]
) -> None:
    values = {"Zrotation": 90.0, "Xrotation": 90.0, "Yposition": 5.0}
    root = BvhJoint("root", -1, np.array([0.0, 0.0, 3.0]), layout)
    child = BvhJoint("child", 0, np.array([0.0, 1.0, 0.0]), ())
    clip = BvhClip([root, child], np.array([[values[c] for c in layout]]), 0.1)
    positions = forward_kinematics(clip).positions
    np.testing.assert_allclose(positions[0], [expected_root, expected_child], atol=1e-12)


# ----------------------------------------------------------------------------- FK vs reference


@pytest.mark.parametrize("order", [*ORDERS, "X", "ZY", "zxy", "XYX"])
def test_euler_matrices_equal_scipys_intrinsic_rotations(order: str) -> None:
    angles = np.random.default_rng(len(order)).uniform(-720, 720, (500, len(order)))
    expected = Rotation.from_euler(order.upper(), angles, degrees=True).as_matrix()
    np.testing.assert_allclose(euler_matrices(angles, order), expected, atol=1e-12)


def test_euler_matrices_of_no_axes_are_identities() -> None:
    np.testing.assert_array_equal(
        euler_matrices(np.zeros((4, 0)), ""), np.tile(np.eye(3), (4, 1, 1))
    )


@pytest.mark.parametrize("order", ORDERS)
def test_fk_through_numba_and_through_scipy_agree(order: str) -> None:
    root = ("Xposition", "Yposition", "Zposition", *rotations_in(order))
    clip = chain_clip([root, *[rotations_in(order)] * 4], seed=7)
    fast, reference = forward_kinematics(clip), forward_kinematics(clip, euler="scipy")
    np.testing.assert_allclose(fast.positions, reference.positions, atol=1e-9)


@pytest.mark.parametrize("order", ORDERS)
def test_fk_matches_the_reference_for_every_rotation_order(order: str) -> None:
    root = ("Xposition", "Yposition", "Zposition", *rotations_in(order))
    clip = chain_clip([root, *[rotations_in(order)] * 4], seed=ORDERS.index(order))
    assert_matches_reference(clip)


@pytest.mark.parametrize(
    "layout",
    [
        ("Zrotation", "Xposition", "Yrotation", "Zposition", "Xrotation", "Yposition"),
        ("Yrotation", "Zrotation", "Xrotation", "Zposition", "Yposition", "Xposition"),
        ("Zposition", "Xposition", "Yposition", "Xrotation", "Zrotation", "Yrotation"),
        ("Xrotation", "Yposition", "Zposition", "Xposition", "Zrotation", "Yrotation"),
    ],
    ids=lambda layout: "-".join(c[0] + c[1] for c in layout),
)
def test_fk_matches_the_reference_for_six_channel_joints_with_positions_in_odd_orders(
    layout: tuple[str, ...],
) -> None:
    clip = chain_clip([layout, layout, layout, rotations_in("ZYX")], seed=len(layout))
    assert_matches_reference(clip)


def test_fk_matches_the_reference_for_mixed_and_partial_channels() -> None:
    layouts = [
        ("Xposition", "Yposition", "Zposition", "Yrotation", "Xrotation", "Zrotation"),
        ("Zrotation",),
        (),
        ("Xrotation", "Yrotation"),
        ("Yposition",),
        ("Zposition", "Yrotation"),
        rotations_in("YZX"),
    ]
    assert_matches_reference(chain_clip(layouts, seed=7))


def test_fk_matches_the_reference_for_a_tree_with_several_roots() -> None:
    rng = np.random.default_rng(3)
    layout = rotations_in("ZXY")
    joints = [
        BvhJoint("hips", -1, np.zeros(3), ("Xposition", "Yposition", "Zposition", *layout)),
        BvhJoint("left", 0, rng.uniform(-5, 5, 3), layout, end_site=rng.uniform(-1, 1, 3)),
        BvhJoint("right", 0, rng.uniform(-5, 5, 3), layout),
        BvhJoint("right foot", 2, rng.uniform(-5, 5, 3), layout, end_site=rng.uniform(-1, 1, 3)),
        BvhJoint("prop", -1, rng.uniform(-5, 5, 3), rotations_in("XZY")),
        BvhJoint("prop:tip", 4, rng.uniform(-5, 5, 3), ()),
    ]
    values = rng.uniform(-180, 180, (5, 6 + 3 * 3 + 3))
    clip = BvhClip(joints, values, 1 / 30)
    assert_matches_reference(clip)
    motion = forward_kinematics(clip)
    assert motion.parents == [-1, 0, 0, 2, -1, 4, 1, 3]
    assert motion.names[-2:] == ["left/End", "right foot/End"]


def test_fk_without_end_sites_returns_only_joints() -> None:
    clip = chain_clip([rotations_in("XYZ")] * 3)
    motion = forward_kinematics(clip, end_sites=False)
    assert motion.names == ["j0", "j1", "j2"]
    assert motion.parents == [-1, 0, 1]
    assert motion.positions.shape == (clip.n_frames, 3, 3)
    np.testing.assert_allclose(motion.positions, forward_kinematics(clip).positions[:, :3])
    assert motion.fps == pytest.approx(120.0)


def test_local_transforms_of_a_joint_without_channels_are_its_offset_and_identity() -> None:
    clip = chain_clip([rotations_in("ZXY"), ()], n_frames=3)
    np.testing.assert_array_equal(
        local_rotations(clip)[:, 1], np.broadcast_to(np.eye(3), (3, 3, 3))
    )
    np.testing.assert_array_equal(
        local_translations(clip)[:, 1], np.broadcast_to(clip.joints[1].offset, (3, 3))
    )


def test_fk_of_a_zero_frame_clip_is_empty() -> None:
    clip = chain_clip([rotations_in("ZXY")] * 2, n_frames=0)
    assert forward_kinematics(clip).positions.shape == (0, 3, 3)


# ----------------------------------------------------------------------------- conversions


def canonical_euler(rng: np.random.Generator, n: int) -> np.ndarray:
    """Angles in the range scipy returns (outer in (-180, 180), middle in (-90, 90)), away from
    the wrap-around and from gimbal lock, so that the angles themselves round-trip."""
    outer = rng.uniform(-179, 179, (n, 2))
    middle = rng.uniform(-89, 89, n)
    return np.stack([outer[:, 0], middle, outer[:, 1]], axis=1)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_to_expmap_and_back_returns_the_angles(order: str) -> None:
    angles = canonical_euler(np.random.default_rng(11), 200)
    expmap = euler_to_expmap(angles, order)
    assert expmap.shape == (200, 3)
    assert np.all(np.linalg.norm(expmap, axis=1) <= np.pi + 1e-12)
    np.testing.assert_allclose(expmap_to_euler(expmap, order), angles, rtol=0, atol=1e-9)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_to_expmap_is_the_rotation_vector_of_the_intrinsic_product(order: str) -> None:
    for angles in canonical_euler(np.random.default_rng(5), 20):
        by_hand = elementary(order[0], angles[0]) @ elementary(order[1], angles[1])
        by_hand = by_hand @ elementary(order[2], angles[2])
        expmap = euler_to_expmap(angles[None, :], order)[0]
        np.testing.assert_allclose(rodrigues(expmap), by_hand, atol=1e-12)


def test_expmap_of_a_single_axis_rotation_is_that_axis_times_the_angle_in_radians() -> None:
    expmap = euler_to_expmap(np.array([[30.0, 0.0, 0.0]]), "ZXY")
    np.testing.assert_allclose(expmap, [[0.0, 0.0, np.radians(30.0)]], atol=1e-15)
    np.testing.assert_allclose(expmap_to_euler(expmap, "ZXY"), [[30.0, 0.0, 0.0]], atol=1e-12)


def test_lower_case_orders_are_read_as_the_same_intrinsic_sequence() -> None:
    angles = canonical_euler(np.random.default_rng(2), 10)
    np.testing.assert_array_equal(euler_to_expmap(angles, "zxy"), euler_to_expmap(angles, "ZXY"))
    np.testing.assert_array_equal(
        expmap_to_euler(euler_to_expmap(angles, "ZXY"), "zxy"),
        expmap_to_euler(euler_to_expmap(angles, "ZXY"), "ZXY"),
    )


def test_matrix_to_quaternion_is_scalar_last_and_keeps_leading_shape() -> None:
    q = matrix_to_quaternion(elementary("Z", 90.0))
    assert q.shape == (4,)
    half = np.sqrt(0.5)
    np.testing.assert_allclose(np.abs(q), [0.0, 0.0, half, half], atol=1e-12)
    assert q[2] * q[3] > 0  # rotation by +90 degrees about +Z
    batch = Rotation.random(24, random_state=1).as_matrix().reshape(4, 6, 3, 3)
    quats = matrix_to_quaternion(batch)
    assert quats.shape == (4, 6, 4)
    np.testing.assert_allclose(np.linalg.norm(quats, axis=-1), 1.0, atol=1e-12)


def test_matrix_to_quaternion_to_expmap_recovers_the_matrix() -> None:
    matrices = Rotation.random(50, random_state=4).as_matrix().reshape(5, 10, 3, 3)
    expmaps = quaternion_to_expmap(matrix_to_quaternion(matrices))
    assert expmaps.shape == (5, 10, 3)
    for matrix, expmap in zip(matrices.reshape(-1, 3, 3), expmaps.reshape(-1, 3), strict=True):
        np.testing.assert_allclose(rodrigues(expmap), matrix, atol=1e-12)


def test_quaternion_and_its_negation_give_the_same_expmap() -> None:
    quats = matrix_to_quaternion(Rotation.random(30, random_state=9).as_matrix())
    np.testing.assert_allclose(
        quaternion_to_expmap(quats), quaternion_to_expmap(-quats), atol=1e-12
    )


def test_expmap_from_euler_and_from_quaternion_agree() -> None:
    angles = canonical_euler(np.random.default_rng(8), 40)
    matrices = np.stack([Rotation.from_euler("YXZ", a, degrees=True).as_matrix() for a in angles])
    np.testing.assert_allclose(
        quaternion_to_expmap(matrix_to_quaternion(matrices)),
        euler_to_expmap(angles, "YXZ"),
        atol=1e-12,
    )


def test_warm_up_compiles_the_reading_kernels() -> None:
    from motion.formats.bvh import _frames_kernel
    from motion.kinematics import _fk_kernel
    from motion.normalise import _retarget_kernel
    from motion.pipeline import warm_up

    warm_up()
    for kernel in (_frames_kernel, _fk_kernel, _retarget_kernel):
        assert kernel.signatures, kernel
