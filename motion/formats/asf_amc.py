"""Acclaim ASF/AMC, the native format of the CMU and HDM05 mocap libraries: reader and writer.

An **ASF** file is a skeleton: ``:units`` (``mass``, ``length`` and ``angle deg|rad``), the
``:root`` (``order`` of its AMC values, ``axis`` order of its preset ``orientation``,
``position``), one ``begin … end`` block per bone in ``:bonedata`` (``id``, ``name``,
``direction`` and ``length`` in the rest pose, ``axis x y z XYZ`` giving the bone's local axes,
``dof`` and ``limits``) and the ``:hierarchy`` (``parent child child …`` lines). ``#`` starts a
comment; commas and parentheses are white space (``limits (-160 20)``).

An **AMC** file is the motion: an optional ``:FULLY-SPECIFIED`` and ``:DEGREES`` or
``:RADIANS`` (else the ASF's angle unit), then per frame its number on a line of its own and one
line ``bone values…`` per bone that has degrees of freedom, the values in the order of the bone's
``dof`` (of the root's ``order``). Frame numbers count up by one; every bone with degrees of
freedom appears once per frame, bones without are absent. The files carry no frame rate.

Kinematics (the usual one of ASF/AMC readers): a bone's local axes ``C`` come from its
``axis`` angles, applied about the fixed axes in the order of its token; its motion ``M`` from its
rotation dofs, applied about the fixed axes of ``C`` in dof order. Relative to its parent it turns
by ``L = C·M·C⁻¹``, in the world by ``G = G_parent·L``, and it ends at
``end_parent + G·direction·length`` (with an ``l`` dof added to the length and ``tx ty tz``
dofs, a translation along ``C``'s axes, added to the bone vector). The root turns by its preset
orientation times the rotation of its AMC values (fixed axes, in the order of ``order``) and
sits at ``position`` plus its AMC translation.

Units: the Acclaim ``:units length`` is a multiplier from inches to file units (its spec's
example: ``2.54``, data in cm); Vicon's exports, CMU's among them, write ``0.45``. Positions are
reported in **centimetres**: file value × 2.54 / length.

Each point of the result is named after the bone that *ends* there (the root is ``root``): the
point ``lhumerus`` is the elbow. AMC files name no frame rate: ``fps`` defaults to 120, CMU's and
HDM05's rate. Every malformed input raises :class:`~motion.errors.MotionFormatError` with the file
and line; sizes are bounded by :class:`~motion.limits.ReadLimits`.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from motion.clip import POSITION_CHANNELS, ROTATION_CHANNELS, BvhClip, FloatArray, PointMotion
from motion.errors import LimitExceededError, MotionFormatError
from motion.formats._text import Source, load_text
from motion.kinematics import END_SITE_SUFFIX, local_translations
from motion.limits import DEFAULT_LIMITS, MAX_FPS, MIN_FPS, ReadLimits

DEFAULT_FPS = 120.0
"""The frame rate of CMU and HDM05 captures; AMC files do not store one."""
CM_PER_INCH = 2.54
ROOT = "root"
UNITS = "cm"
ROOT_DOFS = ("tx", "ty", "tz", "rx", "ry", "rz")
BONE_DOFS = ("rx", "ry", "rz", "tx", "ty", "tz", "l")
ROTATION_DOFS = ("rx", "ry", "rz")
TRANSLATION_DOFS = ("tx", "ty", "tz")
ROOT_FIELDS = ("order", "axis", "position", "orientation")
BONE_FIELDS = ("id", "name", "direction", "length", "axis", "dof", "limits", "bodymass", "cofmass")
SKELETON_UPLOAD_NAME = "<skeleton>"
"""The name errors give an ASF skeleton passed as bytes."""
CMU_ASF_TABLE = "cmu_asf"
"""The mapping table of CMU/HDM05 bone names, declared when a skeleton has all its names."""

_ANGLE_UNITS = {"deg": "deg", "degree": "deg", "degrees": "deg", "rad": "rad", "radian": "rad",
                "radians": "rad"}  # fmt: skip
_ASF_PUNCTUATION = str.maketrans({"(": " ", ")": " ", ",": " "})
_ONCE = (":version", ":name", ":units", ":documentation", ":root", ":bonedata", ":hierarchy")
ASF_KEYWORDS = frozenset(_ONCE)
AMC_KEYWORDS = frozenset({":fully-specified", ":degrees", ":radians"})
_AXES = "xyz"


# ----------------------------------------------------------------------------- the skeleton


@dataclass(frozen=True)
class AsfRoot:
    """The root of an ASF skeleton.

    Attributes
    ----------
    order : tuple of str
        Lower-case ``tx ty tz rx ry rz`` in the order of the root's AMC values.
    position : ndarray of shape (3,)
        Preset position, in file units.
    orientation : ndarray of shape (3, 3)
        Preset orientation as a rotation matrix.
    """

    order: tuple[str, ...]
    position: FloatArray
    orientation: FloatArray


@dataclass(frozen=True)
class AsfBone:
    """One bone of an ASF skeleton.

    Attributes
    ----------
    name : str
    parent : int
        Index of the parent in :attr:`AsfSkeleton.names` (0 is the root).
    direction : ndarray of shape (3,)
        Unit vector from the bone's start to its end in the rest pose, world axes (zero when
        ``length`` is zero and the file gives no direction).
    length : float
        In file units.
    axis : ndarray of shape (3, 3)
        ``C``, the bone's local axes as columns in world axes.
    dofs : tuple of str
        Lower-case ``rx ry rz tx ty tz l`` in the order of the bone's AMC values.
    limits : tuple of (float, float)
        One range per dof (rotations in the ASF's angle unit); read and checked, not enforced.
    line : int
        Line of the bone's ``begin`` in the ASF file.
    """

    name: str
    parent: int
    direction: FloatArray
    length: float
    axis: FloatArray
    dofs: tuple[str, ...]
    limits: tuple[tuple[float, float], ...]
    line: int


@dataclass(frozen=True)
class AsfSkeleton:
    """An ASF skeleton, bones ordered so that a parent precedes its children.

    Attributes
    ----------
    name, version, documentation : str
        As written (empty when absent).
    length_multiplier : float
        ``:units length``: file units per inch.
    angle_unit : str
        ``"deg"`` or ``"rad"``, for the ASF's angles and, by default, the AMC's.
    root : AsfRoot
    bones : tuple of AsfBone
    file : str
        The ASF file (or the name of an in-memory one).
    """

    name: str
    version: str
    documentation: str
    length_multiplier: float
    angle_unit: str
    root: AsfRoot
    bones: tuple[AsfBone, ...]
    file: str

    @property
    def names(self) -> list[str]:
        """Point names: ``root``, then the bones."""
        return [ROOT, *(b.name for b in self.bones)]

    @property
    def parents(self) -> list[int]:
        """Parent index of every point of :attr:`names` (-1 for the root)."""
        return [-1, *(b.parent for b in self.bones)]

    def columns(self) -> dict[str, tuple[int, int]]:
        """``name → (first column, number of values)`` of one AMC frame, root first."""
        out = {ROOT: (0, len(self.root.order))}
        start = len(self.root.order)
        for bone in self.bones:
            out[bone.name] = (start, len(bone.dofs))
            start += len(bone.dofs)
        return out

    @property
    def n_values(self) -> int:
        """Values in one AMC frame."""
        return len(self.root.order) + sum(len(b.dofs) for b in self.bones)


@dataclass
class _RawBone:
    """A bone as ``:bonedata`` defines it, before the hierarchy links it."""

    name: str
    direction: FloatArray
    length: float
    axis: FloatArray
    dofs: tuple[str, ...]
    limits: tuple[tuple[float, float], ...]
    line: int


def _asf_tokens(line: str) -> list[str]:
    """Tokens of an ASF line: ``#`` comments dropped, commas and parentheses as white space."""
    cut = line.find("#")
    if cut >= 0:
        line = line[:cut]
    return line.translate(_ASF_PUNCTUATION).split()


def _amc_tokens(line: str) -> list[str]:
    cut = line.find("#")
    if cut >= 0:
        line = line[:cut]
    return line.split()


class _Lines:
    """The lines of one file with a cursor; line lengths are checked as lines are read."""

    def __init__(self, text: str, file: str, limits: ReadLimits):
        self.lines = text.split("\n")
        if len(self.lines) > 1 and self.lines[-1] == "":
            self.lines.pop()  # a final newline does not start another line
        self.file = file
        self.limits = limits
        self.i = 0

    @property
    def last(self) -> int:
        """1-based number of the last line."""
        return max(len(self.lines), 1)

    def error(self, reason: str, line: int) -> MotionFormatError:
        return MotionFormatError(reason, file=self.file, line=line)

    def limit(self, reason: str, line: int) -> LimitExceededError:
        return LimitExceededError(reason, file=self.file, line=line)

    def peek(self) -> str | None:
        """The line under the cursor (length-checked), or None at the end."""
        if self.i >= len(self.lines):
            return None
        line = self.lines[self.i]
        if len(line) > self.limits.max_line_chars:
            raise self.limit(
                f"line longer than {self.limits.max_line_chars} characters", self.i + 1
            )
        return line

    def section(self) -> Iterator[tuple[int, list[str]]]:
        """``(line number, tokens)`` of the non-blank lines up to the next keyword line."""
        while (line := self.peek()) is not None:
            tokens = _asf_tokens(line)
            if tokens and tokens[0].startswith(":"):
                return
            self.i += 1
            if tokens:
                yield self.i, tokens


def _finite(token: str, what: str, lines: _Lines, lineno: int, *, allow_inf: bool = False) -> float:
    try:
        value = float(token)
    except ValueError:
        raise lines.error(f"{what} must be a number, found {token[:40]!r}", lineno) from None
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise lines.error(f"{what} must be a finite number, found {token[:40]!r}", lineno)
    return value


def _vector(args: list[str], what: str, lines: _Lines, lineno: int) -> FloatArray:
    if len(args) != 3:
        raise lines.error(f"{what} needs 3 numbers, found {len(args)}", lineno)
    return np.array([_finite(a, what, lines, lineno) for a in args], dtype=np.float64)


def _axis_order(token: str, what: str, lines: _Lines, lineno: int) -> str:
    order = token.lower()
    if sorted(order) != list(_AXES):
        raise lines.error(f"{what} must be an order of X, Y and Z, found {token[:40]!r}", lineno)
    return order


def _euler_matrix(angles: FloatArray, order: str, degrees: bool) -> FloatArray:
    """Rotation by x, y, z ``angles`` applied about the fixed axes in ``order`` (lower case)."""
    if not angles.any():
        return np.eye(3)
    ordered = [angles[_AXES.index(axis)] for axis in order]
    return np.asarray(Rotation.from_euler(order, ordered, degrees=degrees).as_matrix())


def _unit(vector: FloatArray) -> tuple[FloatArray, float]:
    """``(vector / |vector|, |vector|)`` without overflow; a zero vector stays zero."""
    scale = float(np.abs(vector).max())
    if scale == 0.0:
        return np.zeros(3), 0.0
    scaled = vector / scale
    norm = float(np.linalg.norm(scaled))
    return scaled / norm, norm * scale


# ----------------------------------------------------------------------------- ASF sections


@dataclass
class _AsfParts:
    """What the sections of an ASF file declare, before they are checked together."""

    name: str = ""
    version: str = ""
    documentation: str = ""
    mass: float = 1.0
    length: float = 1.0
    angle: str = "deg"
    root: tuple[int, dict[str, tuple[int, list[str]]]] | None = None
    bones: list[tuple[int, dict[str, tuple[int, list[str]]]]] | None = None
    hierarchy: list[tuple[int, list[str]]] | None = None


def _read_sections(lines: _Lines) -> _AsfParts:
    parts = _AsfParts()
    seen: set[str] = set()
    while (line := lines.peek()) is not None:
        lines.i += 1
        tokens = _asf_tokens(line)
        if not tokens:
            continue
        lineno = lines.i
        key = tokens[0].lower()
        if not key.startswith(":"):
            found = tokens[0][:40]
            raise lines.error(f"expected a keyword such as ':root', found {found!r}", lineno)
        if key in seen and key in ASF_KEYWORDS:
            raise lines.error(f"a second {key} section", lineno)
        seen.add(key)
        if key in (":version", ":name"):
            setattr(parts, key[1:], " ".join(tokens[1:]))
            _no_more(lines, key)
        elif key == ":documentation":
            parts.documentation = _documentation(lines, line)
        elif key == ":units":
            _read_units(lines, parts)
        elif key == ":root":
            parts.root = (lineno, _fields(lines, ROOT_FIELDS, "the :root section"))
        elif key == ":bonedata":
            parts.bones = _read_bonedata(lines)
        elif key == ":hierarchy":
            parts.hierarchy = _read_hierarchy(lines, lineno)
        else:  # a section of a later version or another vendor (":skin" ...): skipped
            for _ in lines.section():
                pass
    return parts


def _no_more(lines: _Lines, key: str) -> None:
    for lineno, tokens in lines.section():
        raise lines.error(f"unexpected {tokens[0][:40]!r} after {key}", lineno)


def _documentation(lines: _Lines, first: str) -> str:
    """Free text up to the next line that starts with a keyword."""
    text = [first.strip()[len(":documentation") :].strip()]
    while (line := lines.peek()) is not None and not line.lstrip().startswith(":"):
        text.append(line.strip())
        lines.i += 1
    return "\n".join(t for t in text if t)


def _read_units(lines: _Lines, parts: _AsfParts) -> None:
    for lineno, tokens in lines.section():
        if len(tokens) != 2:
            raise lines.error("expected 'unit value' (mass 1.0, length 0.45, angle deg)", lineno)
        key, value = tokens[0].lower(), tokens[1]
        if key in ("mass", "length"):
            number = _finite(value, f"units {key}", lines, lineno)
            if number <= 0:
                raise lines.error(f"units {key} must be positive, found {value[:40]!r}", lineno)
            setattr(parts, key, number)
        elif key == "angle":
            angle = _ANGLE_UNITS.get(value.lower())
            if angle is None:
                raise lines.error(f"units angle must be deg or rad, found {value[:40]!r}", lineno)
            parts.angle = angle
        # Other units (a vendor's "time" ...) change nothing this reader computes.


def _fields(lines: _Lines, known: Sequence[str], where: str) -> dict[str, tuple[int, list[str]]]:
    """``key → (line, arguments)`` of a section's ``key args…`` lines, keys among ``known``."""
    fields: dict[str, tuple[int, list[str]]] = {}
    for lineno, tokens in lines.section():
        key = tokens[0].lower()
        if key not in known:
            raise lines.error(f"unknown field {tokens[0][:40]!r} in {where}", lineno)
        if key in fields:
            raise lines.error(f"{key!r} given twice in {where}", lineno)
        fields[key] = (lineno, tokens[1:])
    return fields


def _read_bonedata(lines: _Lines) -> list[tuple[int, dict[str, tuple[int, list[str]]]]]:
    """The ``begin … end`` blocks: ``(line of begin, key → (line, arguments))``."""
    bones: list[tuple[int, dict[str, tuple[int, list[str]]]]] = []
    current: dict[str, tuple[int, list[str]]] | None = None
    begin = 0
    last_key = ""
    for lineno, tokens in lines.section():
        head = tokens[0].lower()
        if current is None:
            if head != "begin" or len(tokens) > 1:
                raise lines.error(f"expected 'begin' of a bone, found {tokens[0][:40]!r}", lineno)
            if len(bones) + 2 > lines.limits.max_joints:
                raise lines.limit(f"more than {lines.limits.max_joints} joints", lineno)
            current, begin, last_key = {}, lineno, ""
        elif head == "end" and len(tokens) == 1:
            bones.append((begin, current))
            current = None
        elif head == "begin":
            raise lines.error(f"'begin' inside the bone that begins on line {begin}", lineno)
        elif head in BONE_FIELDS:
            if head in current:
                raise lines.error(f"bone field {head!r} given twice", lineno)
            current[head] = (lineno, tokens[1:])
            last_key = head
        elif last_key == "limits":  # limits continue over one line per dof
            current["limits"][1].extend(tokens)
        else:
            raise lines.error(f"unknown bone field {tokens[0][:40]!r}", lineno)
    if current is not None:
        raise lines.error(f"the bone that begins on line {begin} has no 'end'", lines.i or 1)
    return bones


def _read_hierarchy(lines: _Lines, keyword_line: int) -> list[tuple[int, list[str]]]:
    links: list[tuple[int, list[str]]] = []
    state = "before"
    for lineno, tokens in lines.section():
        word = tokens[0].lower() if len(tokens) == 1 else ""
        if state == "before":
            if word != "begin":
                raise lines.error(f"expected 'begin', found {tokens[0][:40]!r}", lineno)
            state = "inside"
        elif state == "inside":
            if word == "end":
                state = "after"
            elif len(tokens) < 2:
                raise lines.error("expected a parent followed by its children", lineno)
            else:
                links.append((lineno, tokens))
        else:
            raise lines.error(f"unexpected {tokens[0][:40]!r} after the hierarchy's 'end'", lineno)
    if state != "after":
        what = "'begin'" if state == "before" else "'end'"
        raise lines.error(f"the :hierarchy section has no {what}", lines.i or keyword_line)
    return links


# ----------------------------------------------------------------------------- ASF checks


def _build_root(lines: _Lines, parts: _AsfParts) -> AsfRoot:
    if parts.root is None:
        raise lines.error("no :root section", lines.last)
    root_line, fields = parts.root
    if "order" not in fields:
        raise lines.error("the :root section has no 'order'", root_line)
    order_line, order_args = fields["order"]
    order = tuple(t.lower() for t in order_args)
    _check_dofs(order, ROOT_DOFS, "root order", lines, order_line)
    axis = "xyz"
    if "axis" in fields:
        lineno, args = fields["axis"]
        if len(args) != 1:
            raise lines.error("root axis needs one token such as XYZ", lineno)
        axis = _axis_order(args[0], "root axis", lines, lineno)
    position = np.zeros(3)
    orientation = np.zeros(3)
    if "position" in fields:
        position = _vector(fields["position"][1], "root position", lines, fields["position"][0])
    if "orientation" in fields:
        lineno, args = fields["orientation"]
        orientation = _vector(args, "root orientation", lines, lineno)
    matrix = _euler_matrix(orientation, axis, degrees=parts.angle == "deg")
    return AsfRoot(order=order, position=position, orientation=matrix)


def _check_dofs(
    dofs: tuple[str, ...], allowed: tuple[str, ...], what: str, lines: _Lines, lineno: int
) -> None:
    for dof in dofs:
        if dof not in allowed:
            raise lines.error(
                f"unknown {what} {dof[:40]!r} (expected some of {' '.join(allowed)})", lineno
            )
    if len(set(dofs)) != len(dofs):
        raise lines.error(f"a {what} appears twice", lineno)
    if len(dofs) > lines.limits.max_channels_per_joint:
        raise lines.limit(
            f"{len(dofs)} degrees of freedom, at most {lines.limits.max_channels_per_joint}",
            lineno,
        )


def _build_bone(
    begin: int, fields: dict[str, tuple[int, list[str]]], lines: _Lines, angle: str
) -> _RawBone:
    for key in ("name", "direction", "length"):
        if key not in fields:
            raise lines.error(f"the bone that begins here has no {key!r}", begin)
    lineno, args = fields["name"]
    if len(args) != 1:
        raise lines.error("a bone name is one word", lineno)
    name = args[0]
    if name == ROOT:
        raise lines.error("a bone cannot be named 'root' (the root's name)", lineno)
    if name.startswith(":"):
        raise lines.error(f"a bone name cannot start with ':', found {name[:40]!r}", lineno)
    for key in ("id", "bodymass", "cofmass"):
        if key in fields:
            lineno, args = fields[key]
            if len(args) != 1:
                raise lines.error(f"{key} needs one number", lineno)
            _finite(args[0], key, lines, lineno)
    lineno, args = fields["length"]
    if len(args) != 1:
        raise lines.error("length needs one number", lineno)
    length = _finite(args[0], "length", lines, lineno)
    if length < 0:
        raise lines.error(f"length must not be negative, found {args[0][:40]!r}", lineno)
    direction_line, args = fields["direction"]
    direction, norm = _unit(_vector(args, "direction", lines, direction_line))
    if norm == 0.0 and length > 0:
        raise lines.error(f"bone {name!r} has a length but a zero direction", direction_line)
    axis = np.eye(3)
    if "axis" in fields:
        lineno, args = fields["axis"]
        if len(args) not in (3, 4):
            raise lines.error("axis needs 3 angles and an order such as XYZ", lineno)
        order = _axis_order(args[3], "axis order", lines, lineno) if len(args) == 4 else "xyz"
        axis = _euler_matrix(_vector(args[:3], "axis", lines, lineno), order, angle == "deg")
    dofs: tuple[str, ...] = ()
    if "dof" in fields:
        lineno, args = fields["dof"]
        dofs = tuple(a.lower() for a in args)
        _check_dofs(dofs, BONE_DOFS, "dof", lines, lineno)
    limits = _limits(fields.get("limits"), dofs, lines)
    return _RawBone(name, direction, length, axis, dofs, limits, begin)


def _limits(
    field: tuple[int, list[str]] | None, dofs: tuple[str, ...], lines: _Lines
) -> tuple[tuple[float, float], ...]:
    if field is None:
        return ()
    lineno, args = field
    if len(args) != 2 * len(dofs):
        raise lines.error(
            f"limits has {len(args)} numbers, the bone's {len(dofs)} dof need {2 * len(dofs)}",
            lineno,
        )
    values = [_finite(a, "a limit", lines, lineno, allow_inf=True) for a in args]
    return tuple((values[k], values[k + 1]) for k in range(0, len(values), 2))


def _link(
    bones: list[_RawBone], links: list[tuple[int, list[str]]], lines: _Lines
) -> tuple[AsfBone, ...]:
    """Check the hierarchy and order the bones depth first from the root."""
    index: dict[str, int] = {}
    for i, bone in enumerate(bones):
        if bone.name in index:
            raise lines.error(f"bone {bone.name!r} is defined twice", bone.line)
        index[bone.name] = i
    parent_of: dict[int, tuple[int, int]] = {}  # bone → (parent bone, -1 for the root; line)
    children: dict[int, list[int]] = {-1: []}
    for lineno, tokens in links:
        parent = -1 if tokens[0] == ROOT else index.get(tokens[0])
        if parent is None:
            raise lines.error(f"the hierarchy names bone {tokens[0][:40]!r}, never defined", lineno)
        for name in tokens[1:]:
            child = index.get(name)
            if name == ROOT:
                raise lines.error("'root' cannot be a child: the hierarchy has a cycle", lineno)
            if child is None:
                raise lines.error(f"the hierarchy names bone {name[:40]!r}, never defined", lineno)
            if child in parent_of:
                first = parent_of[child][1]
                raise lines.error(
                    f"bone {name!r} has a second parent (first on line {first})", lineno
                )
            parent_of[child] = (parent, lineno)
            children.setdefault(parent, []).append(child)
    order = _depth_first(children, parent_of, lines)
    if len(order) < len(bones):
        _unreached(bones, set(order), parent_of, lines)
    point = {b: k for k, b in enumerate(order, start=1)}
    return tuple(
        AsfBone(
            name=bones[b].name,
            parent=point.get(parent_of[b][0], 0),
            direction=bones[b].direction,
            length=bones[b].length,
            axis=bones[b].axis,
            dofs=bones[b].dofs,
            limits=bones[b].limits,
            line=bones[b].line,
        )
        for b in order
    )


def _depth_first(
    children: dict[int, list[int]], parent_of: dict[int, tuple[int, int]], lines: _Lines
) -> list[int]:
    order: list[int] = []
    stack = [(child, 2) for child in reversed(children[-1])]
    while stack:
        bone, depth = stack.pop()
        if depth > lines.limits.max_depth:
            raise lines.limit(
                f"hierarchy nested deeper than {lines.limits.max_depth}", parent_of[bone][1]
            )
        order.append(bone)
        stack.extend((child, depth + 1) for child in reversed(children.get(bone, [])))
    return order


def _unreached(
    bones: list[_RawBone], reached: set[int], parent_of: dict[int, tuple[int, int]], lines: _Lines
) -> None:
    """Raise for the first bone the root does not reach: a cycle, or a missing link."""
    for i in range(len(bones)):
        if i in reached:
            continue
        walk: list[int] = []
        current = i
        while current in parent_of and current not in walk:
            walk.append(current)
            current = parent_of[current][0]
        if current in walk:
            cycle = walk[walk.index(current) :]
            names = " → ".join(bones[b].name for b in [*cycle, current])
            raise lines.error(f"the hierarchy has a cycle: {names}", parent_of[current][1])
        raise lines.error(
            f"bone {bones[current].name!r} is not connected to the root (no hierarchy line has it "
            "as a child)",
            bones[current].line,
        )


def read_asf(
    source: Source, *, name: str | None = None, limits: ReadLimits = DEFAULT_LIMITS
) -> AsfSkeleton:
    """Read an ASF skeleton (a path, or the raw bytes of an upload).

    Parameters
    ----------
    source : path or bytes
    name : str, optional
        Name used in error messages (defaults to the path, or ``<upload>`` for bytes).
    limits : ReadLimits
        ``max_joints`` counts the root and the bones, ``max_depth`` the levels of the hierarchy,
        ``max_channels_per_joint`` a bone's dof.

    Returns
    -------
    AsfSkeleton

    Raises
    ------
    MotionFormatError
        Anything malformed, with file and line: an unknown dof, limits that do not fit the dof,
        a bone defined twice, a hierarchy naming an undefined bone, a bone with two parents, a
        cycle, a bone the root does not reach; :class:`LimitExceededError` for sizes.
    """
    text, file = load_text(source, name=name, limits=limits)
    lines = _Lines(text, file, limits)
    parts = _read_sections(lines)
    root = _build_root(lines, parts)
    raw = [_build_bone(line, fields, lines, parts.angle) for line, fields in parts.bones or []]
    if raw and parts.hierarchy is None:
        raise lines.error("no :hierarchy section: the bones are not connected", lines.last)
    bones = _link(raw, parts.hierarchy or [], lines)
    return AsfSkeleton(
        name=parts.name,
        version=parts.version,
        documentation=parts.documentation,
        length_multiplier=parts.length,
        angle_unit=parts.angle,
        root=root,
        bones=bones,
        file=file,
    )


# ----------------------------------------------------------------------------- AMC


@dataclass
class AmcFrames:
    """The values of an AMC file.

    Attributes
    ----------
    values : ndarray of shape (n_frames, n_values)
        Per frame, the root's values then each bone's, in :meth:`AsfSkeleton.columns` order.
    frame_numbers : ndarray of shape (n_frames,) of int64
    frame_lines : list of int
        Line of each frame's number.
    degrees : bool
        Whether rotations are in degrees.
    """

    values: FloatArray
    frame_numbers: NDArray[np.int64]
    frame_lines: list[int]
    degrees: bool


class _FrameTable:
    """Rows of AMC values, grown as frames arrive, with the checks of a finished frame."""

    def __init__(self, skeleton: AsfSkeleton, lines: _Lines, capacity: int):
        self.columns = skeleton.columns()
        self.required = [n for n, (_, count) in self.columns.items() if count]
        self.per_frame = max(skeleton.n_values, 3 * len(skeleton.names))
        self.lines = lines
        self.values = np.zeros((max(capacity, 1), skeleton.n_values))
        self.numbers: list[int] = []
        self.frame_lines: list[int] = []
        self.seen: set[str] = set()

    def start(self, number: int, lineno: int) -> None:
        self.finish()
        if self.numbers and number != self.numbers[-1] + 1:
            raise self.lines.error(
                f"frame {number} follows frame {self.numbers[-1]} (frames count up by one)", lineno
            )
        refused = self.lines.limits.check_frames(len(self.numbers) + 1, self.per_frame)
        if refused:
            raise self.lines.limit(refused.replace("declared", "found"), lineno)
        if len(self.numbers) == self.values.shape[0]:
            grown = np.zeros((2 * self.values.shape[0], self.values.shape[1]))
            grown[: len(self.numbers)] = self.values
            self.values = grown
        self.numbers.append(number)
        self.frame_lines.append(lineno)
        self.seen = set()

    def finish(self) -> None:
        """Check that the frame under way has every bone with degrees of freedom."""
        missing = next((n for n in self.required if n not in self.seen), None)
        if not self.numbers or missing is None:
            return
        raise self.lines.error(
            f"frame {self.numbers[-1]} has no values for {missing!r}", self.frame_lines[-1]
        )

    def put(self, tokens: list[str], lineno: int) -> None:
        name = tokens[0]
        if not self.numbers:
            raise self.lines.error(f"values of {name[:40]!r} before the first frame number", lineno)
        if name not in self.columns:
            raise self.lines.error(f"unknown bone {name[:40]!r} (not in the skeleton)", lineno)
        if name in self.seen:
            raise self.lines.error(
                f"bone {name!r} appears twice in frame {self.numbers[-1]}", lineno
            )
        start, count = self.columns[name]
        if len(tokens) - 1 != count:
            raise self.lines.error(
                f"bone {name!r} has {len(tokens) - 1} values, its dof declare {count}", lineno
            )
        numbers = [_finite(t, f"a value of {name!r}", self.lines, lineno) for t in tokens[1:]]
        self.values[len(self.numbers) - 1, start : start + count] = numbers
        self.seen.add(name)


def _frame_number(token: str) -> int | None:
    """The value of a plain ASCII digit string (10**18 beyond 18 digits), else None."""
    if not (token.isascii() and token.isdigit()):
        return None
    digits = token.lstrip("0") or "0"
    return int(digits) if len(digits) <= 18 else 10**18


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def read_amc(
    source: Source,
    skeleton: AsfSkeleton,
    *,
    name: str | None = None,
    limits: ReadLimits = DEFAULT_LIMITS,
) -> AmcFrames:
    """Read the values of an AMC file against its skeleton.

    Parameters
    ----------
    source : path or bytes
    skeleton : AsfSkeleton
    name : str, optional
        Name used in error messages.
    limits : ReadLimits
        ``max_frames`` and ``max_values`` bound the frames (counting, per frame, the larger of
        the values and three coordinates per point).

    Raises
    ------
    MotionFormatError
        An unknown keyword, bone or value, a wrong number of values, NaN or infinity, a missing
        or repeated bone in a frame, frame numbers that do not count up by one, no frame.
    """
    text, file = load_text(source, name=name, limits=limits)
    return _read_amc_text(text, file, skeleton, limits)


def _read_amc_text(text: str, file: str, skeleton: AsfSkeleton, limits: ReadLimits) -> AmcFrames:
    lines = _Lines(text, file, limits)
    # A frame takes at least its number line and two characters a value.
    capacity = min(limits.max_frames, len(text) // (2 + 2 * skeleton.n_values) + 1)
    table = _FrameTable(skeleton, lines, capacity)
    angle: str | None = None
    while (line := lines.peek()) is not None:
        lines.i += 1
        tokens = _amc_tokens(line)
        if not tokens:
            continue
        lineno = lines.i
        head = tokens[0]
        if head.startswith(":"):
            angle = _amc_keyword(tokens, lineno, lines, angle, started=bool(table.numbers))
        elif len(tokens) == 1 and (number := _frame_number(head)) is not None:
            table.start(number, lineno)
        elif len(tokens) == 1 and _is_number(head):
            raise lines.error(f"a frame number is a whole number, found {head[:40]!r}", lineno)
        else:
            table.put(tokens, lineno)
    table.finish()
    if not table.numbers:
        raise lines.error("no frames (expected a frame number, then a line per bone)", lines.last)
    n = len(table.numbers)
    return AmcFrames(
        values=np.ascontiguousarray(table.values[:n]),
        frame_numbers=np.array(table.numbers, dtype=np.int64),
        frame_lines=table.frame_lines,
        degrees=(angle or skeleton.angle_unit) == "deg",
    )


def _amc_keyword(
    tokens: list[str], lineno: int, lines: _Lines, angle: str | None, *, started: bool
) -> str | None:
    key = tokens[0].lower()
    if key not in AMC_KEYWORDS or len(tokens) > 1:
        raise lines.error(
            f"unknown AMC keyword {' '.join(tokens)[:40]!r} (expected :FULLY-SPECIFIED, "
            ":DEGREES or :RADIANS)",
            lineno,
        )
    if started:
        raise lines.error(f"{tokens[0]} after the first frame", lineno)
    if key == ":fully-specified":
        return angle
    unit = "deg" if key == ":degrees" else "rad"
    if angle is not None and angle != unit:
        raise lines.error("both :DEGREES and :RADIANS", lineno)
    return unit


# ----------------------------------------------------------------------------- kinematics


def _rotations(values: FloatArray, axes: str, degrees: bool) -> FloatArray:
    """(n_frames, 3, 3): rotations about the fixed axes in ``axes`` order, angles in columns."""
    return np.asarray(Rotation.from_euler(axes, values, degrees=degrees).as_matrix())


def _root_transform(
    skeleton: AsfSkeleton, values: FloatArray, degrees: bool
) -> tuple[FloatArray, FloatArray]:
    """World rotation (n_frames, 3, 3) and position (n_frames, 3) of the root."""
    n = values.shape[0]
    order = skeleton.root.order
    position = np.broadcast_to(skeleton.root.position, (n, 3)).copy()
    for k, dof in enumerate(order):
        if dof in TRANSLATION_DOFS:
            position[:, TRANSLATION_DOFS.index(dof)] += values[:, k]
    turns = [k for k, dof in enumerate(order) if dof in ROTATION_DOFS]
    if not turns:
        return np.broadcast_to(skeleton.root.orientation, (n, 3, 3)), position
    motion = _rotations(values[:, turns], "".join(order[k][1] for k in turns), degrees)
    return skeleton.root.orientation @ motion, position


def _bone_vector(bone: AsfBone, block: FloatArray) -> FloatArray:
    """The bone from its start to its end before the world rotation ``G``: (n_frames, 3)."""
    n = block.shape[0]
    length = np.full(n, bone.length)
    local = np.zeros((n, 3))
    for k, dof in enumerate(bone.dofs):
        if dof == "l":
            length = length + block[:, k]
        elif dof in TRANSLATION_DOFS:
            local[:, TRANSLATION_DOFS.index(dof)] = block[:, k]
    return np.asarray(length[:, None] * bone.direction + local @ bone.axis.T)


def world_positions(skeleton: AsfSkeleton, frames: AmcFrames) -> FloatArray:
    """Positions of the root and of every bone's end, in file units.

    Returns
    -------
    ndarray of shape (n_frames, n_points, 3)
        Points in :attr:`AsfSkeleton.names` order.
    """
    values = frames.values
    n = values.shape[0]
    columns = skeleton.columns()
    positions = np.empty((n, len(skeleton.names), 3))
    root_rotation, positions[:, 0] = _root_transform(skeleton, values, frames.degrees)
    world = [root_rotation]
    for k, bone in enumerate(skeleton.bones, start=1):
        start, count = columns[bone.name]
        block = values[:, start : start + count]
        turns = [i for i, dof in enumerate(bone.dofs) if dof in ROTATION_DOFS]
        rotation = world[bone.parent]
        if turns:
            motion = _rotations(
                block[:, turns], "".join(bone.dofs[i][1] for i in turns), frames.degrees
            )
            rotation = rotation @ (bone.axis @ motion @ bone.axis.T)
        world.append(rotation)  # a bone without rotation shares its parent's array
        if bone.dofs and set(bone.dofs) - set(ROTATION_DOFS):
            vector = _bone_vector(bone, block)
            positions[:, k] = positions[:, bone.parent] + np.einsum("fab,fb->fa", rotation, vector)
        else:
            positions[:, k] = positions[:, bone.parent] + rotation @ (bone.direction * bone.length)
    return positions


def rest_positions(skeleton: AsfSkeleton) -> FloatArray:
    """The rest pose (every dof zero), in file units.

    Returns
    -------
    ndarray of shape (n_points, 3)
    """
    points = np.empty((len(skeleton.names), 3))
    points[0] = skeleton.root.position
    for k, bone in enumerate(skeleton.bones, start=1):
        vector = skeleton.root.orientation @ (bone.direction * bone.length)
        points[k] = points[bone.parent] + vector
    return points


def _declared_table(names: list[str]) -> str | None:
    """:data:`CMU_ASF_TABLE` when the skeleton has a name for every joint of it, else None."""
    from motion.mapping import canonical_name, table_by_name

    table = table_by_name(CMU_ASF_TABLE)
    have = {canonical_name(n) for n in names}
    covered = all(
        any(all(canonical_name(a) in have for a in alt) for alt in alternatives)
        for alternatives in table.joints.values()
    )
    return table.name if covered else None


# ----------------------------------------------------------------------------- pairing


def skeleton_candidates(amc: Path) -> list[str]:
    """File names an AMC file's skeleton may have, most specific first.

    The AMC's own name, then its name cut at each ``_`` from the last: ``01_01.amc`` →
    ``01_01.asf``, ``01.asf``; ``HDM_bd_walk_001_120.amc`` → …, ``HDM_bd.asf``, ``HDM.asf``.
    """
    stem = amc.stem
    stems = [stem]
    while "_" in stem:
        stem = stem.rsplit("_", 1)[0]
        if stem:
            stems.append(stem)
    return [f"{s}.asf" for s in stems]


def find_skeleton(amc: str | os.PathLike[str], *, name: str | None = None) -> Path:
    """The ASF file of an AMC file: the first of :func:`skeleton_candidates` beside it, else the
    only ``.asf`` in its folder.

    Raises
    ------
    MotionFormatError
        Naming the AMC file (``name`` if given) and what was looked for, when no ``.asf`` fits
        or several do.
    """
    path = Path(amc)
    display = name or str(path)
    folder = path.parent
    try:
        found = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".asf" and p.is_file())
    except OSError as exc:
        raise MotionFormatError(
            f"cannot look for its ASF skeleton in {folder}: {exc.strerror or exc}", file=display
        ) from exc
    by_name = {p.stem + ".asf": p for p in found}
    wanted = skeleton_candidates(path)
    for candidate in wanted:
        if candidate in by_name:
            return by_name[candidate]
    if len(found) == 1:
        return found[0]
    looked = " or ".join(wanted)
    if not found:
        raise MotionFormatError(
            f"no ASF skeleton for this AMC file: looked for {looked} beside it, and its folder has "
            "no .asf file (give the skeleton explicitly)",
            file=display,
        )
    names = ", ".join(p.name for p in found[:5]) + (", ..." if len(found) > 5 else "")
    raise MotionFormatError(
        f"ambiguous ASF skeleton for this AMC file: no {looked} beside it, and its folder has "
        f"{len(found)} .asf files ({names}); give the skeleton explicitly",
        file=display,
    )


def _skeleton_for(
    source: Source, display: str, skeleton: Source | AsfSkeleton | None, limits: ReadLimits
) -> AsfSkeleton:
    if isinstance(skeleton, AsfSkeleton):
        return skeleton
    if skeleton is not None:
        shown = SKELETON_UPLOAD_NAME if isinstance(skeleton, bytes) else None
        return read_asf(skeleton, name=shown, limits=limits)
    if isinstance(source, bytes):
        raise MotionFormatError(
            "an AMC motion needs its ASF skeleton, and data that is not a file has no folder to "
            "find it in: give the skeleton (the .asf) with it",
            file=display,
        )
    return read_asf(find_skeleton(source, name=display), limits=limits)


def read_asf_amc(
    source: Source,
    *,
    name: str | None = None,
    limits: ReadLimits = DEFAULT_LIMITS,
    skeleton: Source | AsfSkeleton | None = None,
    fps: float = DEFAULT_FPS,
) -> PointMotion:
    """Read an AMC motion with its ASF skeleton and compute the joint positions.

    Parameters
    ----------
    source : path or bytes
        The AMC file.
    name : str, optional
        Name used in error messages (defaults to the path, or ``<upload>`` for bytes).
    limits : ReadLimits
        Applied to both files.
    skeleton : path, bytes or AsfSkeleton, optional
        The ASF file; by default :func:`find_skeleton` looks beside a path (bytes need it).
    fps : float
        The frame rate, which AMC files do not store (default 120, CMU's and HDM05's).

    Returns
    -------
    PointMotion
        ``names``: ``root`` then the bones, each point the bone's end; ``parents``;
        ``positions`` of shape (n_frames, n_points, 3) in centimetres (file units × 2.54 /
        ``:units length``); ``units="cm"``; ``skeleton="cmu_asf"`` when the bones have CMU's
        names, else None. ``meta``: ``rest`` (the rest pose, shape (n_points, 3), cm),
        ``frame_numbers`` (shape (n_frames,)), ``skeleton_file``, ``skeleton_name``,
        ``length_multiplier``, ``angle_unit`` (of the AMC values).

    Raises
    ------
    MotionFormatError
        No skeleton found (or several), and anything :func:`read_asf` or :func:`read_amc`
        refuses; positions that overflow.
    ValueError
        An ``fps`` outside the supported range.
    """
    if not MIN_FPS <= fps <= MAX_FPS:
        raise ValueError(f"fps must be within {MIN_FPS:g}..{MAX_FPS:g}, not {fps!r}")
    text, display = load_text(source, name=name, limits=limits)
    skel = _skeleton_for(source, display, skeleton, limits)
    frames = _read_amc_text(text, display, skel, limits)
    scale = CM_PER_INCH / skel.length_multiplier
    with np.errstate(over="ignore", invalid="ignore"):
        positions = world_positions(skel, frames) * scale
        rest = rest_positions(skel) * scale
    finite = np.isfinite(positions).all(axis=(1, 2))
    if not finite.all() or not np.isfinite(rest).all():
        bad = int(np.flatnonzero(~finite)[0]) if not finite.all() else 0
        raise MotionFormatError(
            "joint positions overflow: bone lengths or translations too large",
            file=display,
            line=frames.frame_lines[bad],
        )
    names = skel.names
    return PointMotion(
        names=names,
        positions=positions,
        fps=float(fps),
        parents=skel.parents,
        skeleton=_declared_table(names),
        units=UNITS,
        meta={
            "rest": rest,
            "frame_numbers": frames.frame_numbers,
            "skeleton_file": skel.file,
            "skeleton_name": skel.name,
            "length_multiplier": skel.length_multiplier,
            "angle_unit": "deg" if frames.degrees else "rad",
        },
    )


# ----------------------------------------------------------------------------- writer

_UNWRITABLE_NAME = re.compile(r"[\s#(),\x00]|^:|^$")


@dataclass(frozen=True)
class _PlannedBone:
    """A bone to write: its BVH offset, and the BVH joint whose rotation it carries."""

    name: str
    parent: str
    offset: FloatArray
    source: int | None


def _plan(clip: BvhClip) -> list[_PlannedBone]:
    """The ASF bones of a single-root BVH clip (see :func:`write_asf_amc`)."""
    roots = [j for j, joint in enumerate(clip.joints) if joint.parent < 0]
    if len(roots) != 1:
        raise ValueError(f"an ASF skeleton has one root; the clip has {len(roots)}")
    root = roots[0]
    for j, joint in enumerate(clip.joints):
        if j != root and set(joint.channels) & set(POSITION_CHANNELS):
            raise ValueError(f"joint {joint.name!r}: ASF bones have no position channels")
    if not np.all(np.isfinite(clip.values)):
        raise ValueError("values contain NaN or infinity")
    if not (math.isfinite(clip.frame_time) and clip.frame_time > 0):
        raise ValueError(f"frame time must be positive, not {clip.frame_time}")
    names = {root: clip.joints[root].name if clip.joints[root].name != ROOT else ROOT}
    bones: list[_PlannedBone] = []
    if names[root] != ROOT:  # the ASF root is always "root": keep the BVH name on a 0-length bone
        bones.append(_PlannedBone(names[root], ROOT, np.zeros(3), None))
    for j, joint in enumerate(clip.joints):
        if j != root:
            if joint.parent not in names:
                raise ValueError("joints must be in depth-first order (each parent first)")
            names[j] = joint.name
            rotated_by = joint.parent if joint.parent != root else None
            bones.append(_PlannedBone(joint.name, names[joint.parent], joint.offset, rotated_by))
    for j, joint in enumerate(clip.joints):
        if joint.end_site is not None:
            rotated_by = j if j != root else None
            bones.append(
                _PlannedBone(joint.name + END_SITE_SUFFIX, names[j], joint.end_site, rotated_by)
            )
    seen: set[str] = {ROOT}
    for bone in bones:
        if _UNWRITABLE_NAME.search(bone.name) or bone.name in seen:
            raise ValueError(f"joint name {bone.name!r} cannot be an ASF bone name")
        seen.add(bone.name)
    return bones


def _rotation_dofs(clip: BvhClip, joint: int | None) -> tuple[list[str], list[int]]:
    """ASF dof names for a BVH joint's rotation channels, and the value columns they read.

    BVH's intrinsic ``Z X Y`` is ASF's ``ry rx rz`` about fixed axes: the order reversed.
    """
    if joint is None:
        return [], []
    cols = clip.channel_slices()[joint]
    picks = [
        (f"r{c[0].lower()}", cols.start + k)
        for k, c in enumerate(clip.joints[joint].channels)
        if c in ROTATION_CHANNELS
    ][::-1]
    return [p[0] for p in picks], [p[1] for p in picks]


def _fmt(value: float) -> str:
    return repr(float(value))


def _length_multiplier(units: str) -> float:
    from motion.errors import NormalisationError
    from motion.units import CM_PER_UNIT, unit_name

    try:
        return CM_PER_INCH / CM_PER_UNIT[unit_name(units)]
    except NormalisationError as exc:
        raise ValueError(str(exc)) from exc


def format_asf(clip: BvhClip, *, units: str = "cm", name: str = "skeleton") -> str:
    """Render the skeleton of a BVH clip as ASF text (see :func:`write_asf_amc`).

    Raises
    ------
    ValueError
        For a clip ASF cannot carry (several roots, position channels below the root, names with
        white space, ``#``, ``(``, ``)`` or ``,``, repeated names), or unknown ``units``.
    """
    bones = _plan(clip)
    if not name.strip() or "\n" in name or "#" in name:
        raise ValueError(f"skeleton name {name!r} cannot be written to ASF")
    root_dofs, _ = _rotation_dofs(clip, next(j for j, b in enumerate(clip.joints) if b.parent < 0))
    out = [
        "# ASF written by motion.formats.asf_amc",
        ":version 1.10",
        f":name {name.strip()}",
        ":units",
        "  mass 1.0",
        f"  length {_fmt(_length_multiplier(units))}",
        "  angle deg",
        ":documentation",
        f"  Written from a BVH clip of {clip.n_frames} frames at {clip.fps:g} fps, lengths in "
        f"{units}; zero axes, so each bone carries its BVH parent's rotation.",
        ":root",
        f"  order TX TY TZ {' '.join(d.upper() for d in root_dofs)}".rstrip(),
        "  axis XYZ",
        "  position 0.0 0.0 0.0",
        "  orientation 0.0 0.0 0.0",
        ":bonedata",
    ]
    for i, bone in enumerate(bones, start=1):
        direction, length = _unit(np.asarray(bone.offset, dtype=np.float64))
        if length == 0.0:
            direction = np.array([0.0, 1.0, 0.0])
        dofs, _ = _rotation_dofs(clip, bone.source)
        out += [
            "  begin",
            f"    id {i}",
            f"    name {bone.name}",
            f"    direction {' '.join(_fmt(v) for v in direction)}",
            f"    length {_fmt(length)}",
            "    axis 0.0 0.0 0.0 XYZ",
            *([f"    dof {' '.join(dofs)}"] if dofs else []),
            "  end",
        ]
    children: dict[str, list[str]] = {}
    for bone in bones:
        children.setdefault(bone.parent, []).append(bone.name)
    out += [":hierarchy", "  begin"]
    out += [f"    {parent} {' '.join(kids)}" for parent, kids in children.items()]
    out.append("  end")
    return "\n".join(out) + "\n"


def format_amc(clip: BvhClip) -> str:
    """Render the motion of a BVH clip as AMC text for :func:`format_asf`'s skeleton.

    Raises
    ------
    ValueError
        As :func:`format_asf`.
    """
    bones = _plan(clip)
    root = next(j for j, b in enumerate(clip.joints) if b.parent < 0)
    _, root_cols = _rotation_dofs(clip, root)
    root_values = np.concatenate(
        [local_translations(clip)[:, root], clip.values[:, root_cols]], axis=1
    ).tolist()
    rows: list[tuple[str, list[list[float]]]] = []
    for bone in bones:
        dofs, cols = _rotation_dofs(clip, bone.source)
        if dofs:
            rows.append((bone.name, clip.values[:, cols].tolist()))
    out = [
        "# AMC written by motion.formats.asf_amc",
        f"# {clip.n_frames} frames at {clip.fps:g} fps (AMC files do not store the rate)",
        ":FULLY-SPECIFIED",
        ":DEGREES",
    ]
    for f in range(clip.n_frames):
        out.append(str(f + 1))
        out.append("root " + " ".join(map(repr, root_values[f])))
        out.extend(f"{bone} {' '.join(map(repr, values[f]))}" for bone, values in rows)
    return "\n".join(out) + "\n"


def write_asf_amc(
    clip: BvhClip,
    asf_path: str | os.PathLike[str],
    amc_path: str | os.PathLike[str],
    *,
    units: str = "cm",
) -> tuple[Path, Path]:
    """Write a single-root BVH clip as an ASF skeleton and an AMC motion.

    Every BVH joint but the root becomes a bone ending where the joint is, named after it, and
    every End Site a bone ``<joint>/End``; the ASF root keeps the BVH root's name on a bone of
    length 0. With zero ``axis`` angles, a bone carries the rotation of the BVH joint it hangs
    from, its dof the BVH channels in reverse order (intrinsic ``Z X Y`` is ``ry rx rz`` about
    fixed axes), so :func:`read_asf_amc` gives :func:`~motion.kinematics.forward_kinematics`'s
    positions, in centimetres.

    Parameters
    ----------
    clip : BvhClip
        One root; position channels on the root only.
    asf_path, amc_path : path
        The files to write (their folders must exist).
    units : str
        The clip's length unit (``cm``, ``mm``, ``m``, ``in``, ``cmu``), written as the
        ``:units length`` multiplier.

    Returns
    -------
    (Path, Path)
        The ASF and AMC paths.

    Raises
    ------
    ValueError
        For a clip ASF cannot carry (see :func:`format_asf`).
    """
    asf_text = format_asf(clip, units=units, name=Path(asf_path).stem or "skeleton")
    amc_text = format_amc(clip)
    asf, amc = Path(asf_path), Path(amc_path)
    asf.write_text(asf_text, encoding="utf-8")
    amc.write_text(amc_text, encoding="utf-8")
    return asf, amc
