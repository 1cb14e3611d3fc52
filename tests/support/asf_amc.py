"""A CMU-style ASF skeleton written by hand, AMC text for it, and an independent kinematics.

The skeleton has CMU's 31 bone names, hierarchy and dof, ``:units length 0.45`` and
``angle deg``; its numbers are made up (proportions of an adult, Y up, the left side on +X).
:func:`reference_positions` follows the ASF/AMC description literally, one frame and one bone
at a time with hand-built elementary rotations, to check the vectorised reader.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from motion.clip import BvhClip


@dataclass(frozen=True)
class Bone:
    name: str
    parent: str
    direction: tuple[float, float, float]
    length: float
    axis: tuple[float, float, float] = (0.0, 0.0, 0.0)
    dofs: tuple[str, ...] = ()


def _left_and_right(bones: list[Bone]) -> list[Bone]:
    """The left-side bones (names starting ``l``) and their mirror images (``r``) after them."""

    def mirror(bone: Bone) -> Bone:
        x, y, z = bone.direction
        ax, ay, az = bone.axis
        parent = "r" + bone.parent[1:] if bone.parent.startswith("l") else bone.parent
        return Bone("r" + bone.name[1:], parent, (-x, y, z), bone.length, (ax, -ay, -az), bone.dofs)

    return bones + [mirror(b) for b in bones]


LEG = [
    Bone("lhipjoint", "root", (0.7, -0.65, 0.3), 2.4),
    Bone("lfemur", "lhipjoint", (0.34, -0.94, 0.0), 7.2, (0, 0, 20), ("rx", "ry", "rz")),
    Bone("ltibia", "lfemur", (0.34, -0.94, 0.0), 7.5, (0, 0, 20), ("rx",)),
    Bone("lfoot", "ltibia", (0.05, -0.15, 0.98), 2.3, (-90, 7, 20), ("rx", "rz")),
    Bone("ltoes", "lfoot", (0.0, -0.05, 1.0), 1.1, (-90, 7, 20), ("rx",)),
]
SPINE = [
    Bone("lowerback", "root", (0.0, 0.99, -0.1), 2.0, dofs=("rx", "ry", "rz")),
    Bone("upperback", "lowerback", (0.0, 1.0, 0.02), 2.0, dofs=("rx", "ry", "rz")),
    Bone("thorax", "upperback", (0.0, 1.0, 0.0), 2.0, dofs=("rx", "ry", "rz")),
    Bone("lowerneck", "thorax", (0.0, 0.95, 0.3), 1.7, dofs=("rx", "ry", "rz")),
    Bone("upperneck", "lowerneck", (0.0, 0.98, -0.2), 1.7, dofs=("rx", "ry", "rz")),
    Bone("head", "upperneck", (0.0, 0.99, -0.12), 1.7, dofs=("rx", "ry", "rz")),
]
ARM = [
    Bone("lclavicle", "thorax", (0.95, 0.32, 0.0), 3.6, (0, 0, -20), ("ry", "rz")),
    Bone("lhumerus", "lclavicle", (1.0, 0.0, 0.0), 5.1, (0, 0, -90), ("rx", "ry", "rz")),
    Bone("lradius", "lhumerus", (1.0, 0.0, 0.0), 3.4, (0, 0, -90), ("rx",)),
    Bone("lwrist", "lradius", (1.0, 0.0, 0.0), 1.7, (0, 0, -90), ("ry",)),
    Bone("lhand", "lwrist", (1.0, 0.0, 0.0), 0.7, (0, 0, -90), ("rx", "rz")),
    Bone("lfingers", "lhand", (1.0, 0.0, 0.0), 0.56, (0, 0, -90), ("rx",)),
    Bone("lthumb", "lhand", (0.7, 0.0, 0.7), 0.8, (-90, 0, -45), ("rx", "rz")),
]
CMU_BONES: list[Bone] = _left_and_right(LEG) + SPINE + _left_and_right(ARM)
"""CMU's 30 bones (the root aside), parents before children."""
ROOT_ORDER = ("TX", "TY", "TZ", "RX", "RY", "RZ")
LENGTH = 0.45


def _number(value: float) -> str:
    return repr(float(value))


def asf_text(
    bones: list[Bone] = CMU_BONES,
    *,
    length: float = LENGTH,
    angle: str = "deg",
    root_order: tuple[str, ...] = ROOT_ORDER,
) -> str:
    """An ASF file laid out as CMU's are (limits one per line, parenthesised)."""
    out = [
        "# ASF written by hand for the tests, laid out like CMU's",
        ":version 1.10",
        ":name VICON",
        ":units",
        "  mass 1.0",
        f"  length {length}",
        f"  angle {angle}",
        ":documentation",
        "   A made-up skeleton with the bone names of the CMU library.",
        "   # and a comment line in the documentation",
        ":root",
        f"   order {' '.join(root_order)}",
        "   axis XYZ",
        "   position 0 0 0",
        "   orientation 0 0 0",
        ":bonedata",
    ]
    for i, bone in enumerate(bones, start=1):
        out += [
            "  begin",
            f"     id {i}",
            f"     name {bone.name}",
            f"     direction {' '.join(_number(v) for v in bone.direction)}",
            f"     length {_number(bone.length)}",
            f"     axis {' '.join(_number(v) for v in bone.axis)}  XYZ",
        ]
        if bone.dofs:
            out.append(f"    dof {' '.join(bone.dofs)}")
            ranges = ["(-160.0 20.0)", "(-70.0 70.0)", "(-60.0 70.0)"][: len(bone.dofs)]
            out.append(f"    limits {ranges[0]}")
            out += [f"           {r}" for r in ranges[1:]]
        out.append("  end")
    children: dict[str, list[str]] = {}
    for bone in bones:
        children.setdefault(bone.parent, []).append(bone.name)
    out += [":hierarchy", "  begin"]
    out += [f"    {parent} {' '.join(kids)}" for parent, kids in children.items()]
    out.append("  end")
    return "\n".join(out) + "\n"


@dataclass
class Frames:
    """AMC values by bone: ``root`` (n_frames, len(root order)) and each bone with dofs."""

    values: dict[str, np.ndarray]

    @property
    def n_frames(self) -> int:
        return int(self.values["root"].shape[0])


def random_frames(
    bones: list[Bone], n_frames: int, seed: int = 0, *, root_order: tuple[str, ...] = ROOT_ORDER
) -> Frames:
    """Smooth random motion: root travel of a few units, joint angles within ±40°."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, n_frames)[:, None]

    def curves(count: int, amplitude: float) -> np.ndarray:
        phase = rng.uniform(0, 2 * math.pi, count)
        return np.asarray(amplitude * np.sin(2 * math.pi * t * rng.uniform(0.5, 2, count) + phase))

    root = curves(len(root_order), 40.0)
    for k, dof in enumerate(root_order):
        if dof.upper() == "TY":
            root[:, k] += 17.0
    values = {"root": root}
    for bone in bones:
        if bone.dofs:
            values[bone.name] = curves(len(bone.dofs), 40.0)
    return Frames(values)


def amc_text(
    frames: Frames,
    *,
    radians: bool = False,
    first: int = 1,
    root_order: tuple[str, ...] = ROOT_ORDER,
) -> str:
    """AMC text of ``frames`` (angles given in degrees; written in radians if asked)."""
    out = ["#!OML:ASF F:\\made\\up.asf", ":FULLY-SPECIFIED", ":RADIANS" if radians else ":DEGREES"]
    turns = np.array([d.lower().startswith("r") for d in root_order])
    for f in range(frames.n_frames):
        out.append(str(first + f))
        for name, block in frames.values.items():
            row = block[f].copy()
            if radians:
                turning = turns if name == "root" else np.ones(row.size, dtype=bool)
                row[turning] = np.radians(row[turning])
            out.append(f"{name} {' '.join(repr(float(v)) for v in row)}")
    return "\n".join(out) + "\n"


def _elementary(axis: str, degrees: float) -> np.ndarray:
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _about_fixed_axes(turns: list[tuple[str, float]]) -> np.ndarray:
    """Rotations applied one after the other about the fixed axes: the first is rightmost."""
    matrix = np.eye(3)
    for axis, degrees in turns:
        matrix = _elementary(axis, degrees) @ matrix
    return matrix


def reference_positions(
    bones: list[Bone],
    frames: Frames,
    *,
    length: float = LENGTH,
    root_order: tuple[str, ...] = ROOT_ORDER,
) -> tuple[list[str], np.ndarray]:
    """Names and positions (n_frames, 1 + n_bones, 3) in cm, frame by frame, bone by bone.

    Root: translation from its T values, rotation about the fixed axes in the order of its R
    values. Bone: ``C`` from ``axis`` (x, then y, then z about the fixed axes), ``M`` from its
    dof in dof order, ``L = C·M·Cᵀ``, ``G = G_parent·L``, end = parent's end + G·direction·length.
    """
    names = ["root", *(b.name for b in bones)]
    index = {name: i for i, name in enumerate(names)}
    positions = np.zeros((frames.n_frames, len(names), 3))
    for f in range(frames.n_frames):
        root = dict(zip((d.lower() for d in root_order), frames.values["root"][f], strict=True))
        world = [_about_fixed_axes([(d[1], v) for d, v in root.items() if d[0] == "r"])]
        positions[f, 0] = [root.get("tx", 0.0), root.get("ty", 0.0), root.get("tz", 0.0)]
        for k, bone in enumerate(bones, start=1):
            c = _about_fixed_axes(list(zip("xyz", bone.axis, strict=True)))
            m = np.eye(3)
            if bone.dofs:
                m = _about_fixed_axes(
                    [(d[1], v) for d, v in zip(bone.dofs, frames.values[bone.name][f], strict=True)]
                )
            parent = index[bone.parent]
            g = world[parent] @ c @ m @ c.T
            world.append(g)
            direction = np.array(bone.direction) / np.linalg.norm(bone.direction)
            positions[f, k] = positions[f, parent] + g @ (direction * bone.length)
    return names, positions * 2.54 / length


def at_rate(clip: BvhClip, fps: float) -> BvhClip:
    """``clip`` resampled (channels linearly interpolated) to ``fps``, a whole multiple of its own.

    AMC files are read at one assumed rate (120 fps): a generated clip written as AMC is
    brought to it first, so that it moves at its own speed when read back.
    """
    step = round(fps / clip.fps)
    assert step >= 1 and math.isclose(step * clip.fps, fps)
    t = np.arange((clip.n_frames - 1) * step + 1) / step
    values = np.stack(
        [np.interp(t, np.arange(clip.n_frames), column) for column in clip.values.T], axis=1
    )
    return BvhClip(clip.joints, values, frame_time=1.0 / fps)
