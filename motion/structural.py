"""Find the 20 common joints of a humanoid skeleton from its structure, not its names.

Used by :func:`motion.mapping.map_to_common` when no name table covers a skeleton. Input: the
hierarchy (``parents``) and a reference pose (the rest pose, or the first frame when the rest
pose is degenerate). Steps:

1. **The five extremities.** A long-path decomposition of the tree (each node continues along
   the child with the longest reach): the five longest paths end at the two hands, the two feet
   and the head; fingers, face, twist leaves and props hang off them as shorter paths.
2. **Trunk.** The deepest node above exactly three of the five ends is the *chest* (the arms and
   the head leave it); the other two ends are the feet. ``HipCenter`` is the lowest common
   ancestor of all five; the two chest ends with the most similar path lengths are the hands.
3. **Up, forward, left.** Up points from the feet to the head; forward is where the feet point
   (ankle to toe, summed over both feet, so the hips' lateral offsets cancel); left is
   ``up × forward`` (a right-handed source, as everywhere in the project). Left and right come
   from that geometry; names are only checked against it.
4. **Along each chain.** A limb is (top, middle, end): the middle is the node nearest to the
   halfway point of the path between top and end, so twist bones inserted in a limb change
   nothing; the top is the candidate whose upper/lower segment ratio is closest to the human one
   (thigh/shank 1.05, upper arm/forearm 1.2). The ankle is the lower end of the leg's last long,
   mostly vertical bone; the wrist is where the fingers branch, else the joint before the tip.
5. **Derived joints.** A joint the skeleton does not have is derived from its neighbours (a hand
   along the forearm, a foot ahead of the ankle, a shoulder centre on the chest-to-head line, a
   spine joint above the pelvis) and flagged ``derived``.

A skeleton without five such extremities (a quadruped's four legs and tail would pass step 1, but
not step 3's up/forward check; a single chain or a hand rig fails step 1) is refused with a
:class:`~motion.errors.SkeletonMappingError` that says which step failed.
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass, field

import numpy as np

from motion.clip import FloatArray
from motion.errors import SkeletonMappingError

THIGH_OVER_SHANK = 1.05
UPPER_OVER_FOREARM = 1.2
HAND_OVER_FOREARM = 0.7
"""Wrist to hand tip over elbow to wrist (anthropometric tables: about 0.11 H over 0.15 H)."""
SHORT_END = 0.9
"""A hand or foot shorter than this fraction of the expected one ends early: the joint is derived
along it at the expected length rather than taken where the chain stops."""
ANKLE_TO_BALL = 0.175
"""Ankle to the ball of the foot over hip to ankle (anthropometric: about 0.08 H over 0.45 H)."""
NECK_BASE_ALONG_CHEST_TO_HEAD = 0.65
"""Where the neck starts on the line from the chest branch to the head joint, when a skeleton
has no joint there."""
SPINE_ALONG_PELVIS_TO_CHEST = 0.27
HEAD_TOP_OVER_TORSO = 0.58
"""Head joint (the skull's base) to the top of the head over the pelvis-to-chest path."""
VERTICAL = 0.7
"""|cos| with the up axis above which a bone counts as vertical."""
UPRIGHT = 0.85
"""cos of the largest angle (32°) between the trunk and the feet-to-head line of a standing body;
a quadruped's level spine and forward head stay below it."""
_TINY = 0.01
"""Bones shorter than this fraction of the body's size are treated as zero-length."""


@dataclass(frozen=True)
class Derivation:
    """A derived joint: ``Σ weights[k] · p[points[k]] + L · (forward · F_t − down · U)``.

    The weights sum to one (an affine combination, so it moves with the body); ``forward`` and
    ``down`` are in units of the leg's length ``L``, along the body's forward direction in frame
    ``t`` (``F_t``, from the hips) and the up axis ``U``.
    """

    points: tuple[int, ...]
    weights: tuple[float, ...]
    forward: float = 0.0
    down: float = 0.0
    toward: tuple[int, int] | None = None
    length: float = 0.0
    """With ``toward = (a, b)``: plus ``length`` (source units) along the direction a → b."""
    method: str = ""


@dataclass
class StructuralMapping:
    """Where each common joint comes from.

    Attributes
    ----------
    sources : dict of str to int
        Common joint name → source point index, for joints the skeleton has.
    derived : dict of str to Derivation
        Common joint name → how it is computed, for joints it lacks.
    confidence : float
        In [0, 1]; below 0.5 the mapping says it is unsure (see ``notes``).
    notes : list of str
    frame : dict of str to ndarray of shape (3,)
        ``up``, ``forward`` and ``left`` in the source's axes (reference pose).
    leg_length : float
        HipLeft to AnkleLeft path length, in the source's units.
    """

    sources: dict[str, int]
    derived: dict[str, Derivation]
    confidence: float
    notes: list[str] = field(default_factory=list)
    frame: dict[str, FloatArray] = field(default_factory=dict)
    leg_length: float = 0.0


class _Tree:
    def __init__(self, parents: list[int], pose: FloatArray) -> None:
        self.parents = parents
        self.pose = pose
        self.n = len(parents)
        self.children: list[list[int]] = [[] for _ in range(self.n)]
        roots = []
        for i, p in enumerate(parents):
            if p < 0:
                roots.append(i)
            elif not 0 <= p < self.n or p == i:
                raise SkeletonMappingError(f"point {i} has an invalid parent {p}")
            else:
                self.children[p].append(i)
        if len(roots) != 1:
            raise SkeletonMappingError(f"the hierarchy has {len(roots)} roots, expected one")
        self.root = roots[0]
        self.order = self._preorder()
        if len(self.order) != self.n:
            raise SkeletonMappingError("the hierarchy has a cycle")
        up = np.asarray([max(p, 0) for p in parents])
        self.bone = np.linalg.norm(pose - pose[up], axis=1)
        self.bone[self.root] = 0.0
        self.depth = np.zeros(self.n, dtype=np.int64)
        for i in self.order[1:]:
            self.depth[i] = self.depth[parents[i]] + 1
        self.passive = np.zeros(self.n, dtype=bool)  # see mark_twists
        self.reach = np.zeros(self.n)  # longest path length from the node down to a leaf
        self.heavy = np.full(self.n, -1, dtype=np.int64)
        for i in reversed(self.order):
            for c in self.children[i]:
                r = self.reach[c] + self.bone[c]
                if r > self.reach[i] or self.heavy[i] < 0:
                    self.reach[i], self.heavy[i] = r, c

    def mark_twists(self, frames: FloatArray, size: float) -> None:
        """Flag joints that stay on the line between their parent and only child in every
        frame: twist (roll) bones, which carry no bend, never an elbow, knee or wrist.

        Parameters
        ----------
        frames : ndarray of shape (n_frames, n_points, 3)
        """
        if frames.shape[0] < 2:
            return
        # The child must continue the chain: a joint before its End Site is an end, not a twist.
        nodes = [
            i
            for i in range(self.n)
            if self.parents[i] >= 0
            and len(self.children[i]) == 1
            and self.children[self.children[i][0]]
            and self.bone[i] > _TINY * size
            and self.bone[self.children[i][0]] > _TINY * size
        ]
        if not nodes:
            return
        idx = np.asarray(nodes)
        kids = np.asarray([self.children[i][0] for i in nodes])
        ups = np.asarray([self.parents[i] for i in nodes])
        a, b, c = frames[:, ups], frames[:, idx], frames[:, kids]
        line = c - a
        length2 = np.einsum("fkd,fkd->fk", line, line)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.einsum("fkd,fkd->fk", b - a, line) / length2
            off = np.linalg.norm(b - a - t[..., None] * line, axis=2)
        ok = np.all(length2 > (_TINY * size) ** 2, axis=0) & np.all(np.isfinite(off), axis=0)
        straight = ok & (np.where(np.isfinite(off), off, np.inf).max(axis=0) <= 0.002 * size)
        self.passive[idx[straight]] = True

    def _preorder(self) -> list[int]:
        out, stack = [], [self.root]
        seen = np.zeros(self.n, dtype=bool)
        while stack:
            i = stack.pop()
            if seen[i]:
                break
            seen[i] = True
            out.append(i)
            stack.extend(reversed(self.children[i]))
        return out

    def paths(self) -> list[tuple[float, int, int]]:
        """Long-path decomposition: (length, start, leaf) per leaf, longest first."""
        out = []
        starts = [(self.root, self.root, 0.0)]
        while starts:
            node, start, length = starts.pop()
            while True:
                for c in self.children[node]:
                    if c != self.heavy[node]:
                        starts.append((c, node, self.bone[c]))
                nxt = int(self.heavy[node])
                if nxt < 0:
                    break
                length += self.bone[nxt]
                node = nxt
            out.append((length, start, node))
        return sorted(out, reverse=True)

    def path_down(self, top: int, leaf: int) -> list[int]:
        """Nodes from ``top`` (excluded) down to ``leaf`` (included)."""
        out = []
        node = leaf
        while node != top:
            if node < 0:
                raise SkeletonMappingError("internal: leaf is not below top")
            out.append(node)
            node = self.parents[node]
        return out[::-1]

    def lca(self, a: int, b: int) -> int:
        while self.depth[a] > self.depth[b]:
            a = self.parents[a]
        while self.depth[b] > self.depth[a]:
            b = self.parents[b]
        while a != b:
            a, b = self.parents[a], self.parents[b]
        return a


def _pairs(items: list[int]) -> list[tuple[int, int]]:
    return [(a, b) for i, a in enumerate(items) for b in items[i + 1 :]]


def _unit(v: FloatArray) -> FloatArray:
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


Skip = list[bool] | None


def _cumulative(tree: _Tree, nodes: list[int]) -> FloatArray:
    return np.cumsum([0.0] + [tree.bone[n] for n in nodes[1:]])


def _middle(cum: FloatArray, top: int, end: int, skip: Skip = None) -> int | None:
    """Index in ``(top, end)`` nearest to the halfway path length (not a skipped one), or None."""
    inner = [k for k in range(top + 1, end) if skip is None or not skip[k]]
    if not inner:
        return None
    half = 0.5 * (cum[top] + cum[end])
    return min(inner, key=lambda k: abs(cum[k] - half))


def _limb(
    cum: FloatArray, end: int, ratio: float, first: int = 0, skip: Skip = None
) -> tuple[int, int, float]:
    """(top, middle, score) for the limb ending at index ``end``; lower score is better."""
    best: tuple[int, int, float] | None = None
    for top in range(first, end - 1):
        if skip is not None and skip[top]:
            continue
        mid = _middle(cum, top, end, skip)
        if mid is None:
            continue
        upper, lower = cum[mid] - cum[top], cum[end] - cum[mid]
        if upper <= 0 or lower <= 0:
            continue
        score = abs(math.log(upper / lower / ratio))
        if best is None or score < best[2] - 1e-9:
            best = (top, mid, score)
    if best is None:
        raise SkeletonMappingError("a limb has too few joints for three")
    return best


@dataclass
class _Leg:
    hip: int
    knee: int
    ankle: int
    foot: int | None
    tip: int | None = None
    tail: float = 0.0
    length: float = 0.0


def _leg(tree: _Tree, pelvis: int, end: int, up: FloatArray, size: float) -> _Leg:
    nodes = [pelvis, *tree.path_down(pelvis, end)]
    cum = _cumulative(tree, nodes)
    skip = [bool(tree.passive[n]) for n in nodes]
    # Thigh and shin are the leg's two longest segments (twist joints merged into them), in any
    # pose: the ankle ends the lower one. Without two, the last long vertical bone is the shin.
    joints = [k for k in range(len(nodes)) if not skip[k]]
    segments = sorted(((cum[b] - cum[a], b) for a, b in itertools.pairwise(joints)), reverse=True)
    ankle = None
    if len(segments) >= 3 and segments[1][0] > 0.1 * size:
        ankle = max(segments[0][1], segments[1][1])
    for k in range(len(nodes) - 1, 0, -1):
        if ankle is not None:
            break
        bone = tree.pose[nodes[k]] - tree.pose[nodes[k - 1]]
        length = float(np.linalg.norm(bone))
        if length > 0.1 * size and abs(float(_unit(bone) @ up)) >= VERTICAL:
            ankle = k
    if ankle is None:
        raise SkeletonMappingError("a leg has no long vertical bone (no shin)")
    try:
        top, mid, _ = _limb(cum, ankle, THIGH_OVER_SHANK, first=1, skip=skip)
    except SkeletonMappingError:
        top, mid, _ = _limb(cum, ankle, THIGH_OVER_SHANK, first=1)
    foot = next(
        (k for k in range(ankle + 1, len(nodes)) if cum[k] - cum[ankle] > _TINY * size), None
    )
    return _Leg(
        hip=nodes[top],
        knee=nodes[mid],
        ankle=nodes[ankle],
        foot=None if foot is None else nodes[foot],
        tip=nodes[-1] if ankle < len(nodes) - 1 else None,
        tail=float(cum[-1] - cum[ankle]),
        length=float(cum[ankle] - cum[top]),
    )


@dataclass
class _Arm:
    shoulder: int
    elbow: int
    wrist: int
    hand: int | None
    score: float
    tip: int | None = None
    forearm: float = 0.0
    tail: float = 0.0


def _branches(tree: _Tree, node: int, size: float) -> int:
    return sum(tree.reach[c] + tree.bone[c] > 0.02 * size for c in tree.children[node])


def _arm(tree: _Tree, chest: int, end: int, size: float) -> _Arm:
    nodes = [chest, *tree.path_down(chest, end)]
    cum = _cumulative(tree, nodes)
    options: list[_Arm] = []
    skip = [bool(tree.passive[n]) for n in nodes]
    for w in range(3, len(nodes)):
        if skip[w]:
            continue
        try:
            top, mid, score = _limb(cum, w, UPPER_OVER_FOREARM, first=1, skip=skip)
        except SkeletonMappingError:
            continue
        forearm = cum[w] - cum[mid]
        hand: int | None = None
        length = cum[-1] - cum[w]
        if w < len(nodes) - 1:
            half = _middle(cum, w, len(nodes) - 1)
            hand = nodes[half] if half is not None else nodes[-1]
        if length <= _TINY * size:
            score += 0.4  # a prior against a missing hand: most skeletons have one
        else:
            ratio = length / forearm
            score += min(0.3, 0.25 * abs(math.log(ratio / HAND_OVER_FOREARM)))
            score += 1.0 if ratio > 0.9 else 0.0  # no hand is nearly as long as a forearm
        if len(tree.children[nodes[w]]) > 1:
            score -= 0.3  # fingers (or a thumb) leave here: a wrist
        tip = nodes[-1] if w < len(nodes) - 1 else None
        options.append(_Arm(nodes[top], nodes[mid], nodes[w], hand, score, tip, forearm, length))
    if not options:
        raise SkeletonMappingError("an arm has too few joints")
    return min(options, key=lambda a: a.score)


# A side letter standing alone (``L_Arm``, ``arm.l``), the word, or a lower-case prefix before a
# capital (``lShldr``, Daz-style); case-sensitive for the last, or every name starting with "l"
# would vote left.
_LEFT = (re.compile(r"(^|[^a-z])l([^a-z]|$)|left", re.IGNORECASE), re.compile(r"^l(?=[A-Z])"))
_RIGHT = (re.compile(r"(^|[^a-z])r([^a-z]|$)|right", re.IGNORECASE), re.compile(r"^r(?=[A-Z])"))


def _name_side(names: list[str], nodes: list[int]) -> int:
    """+1 if the names of ``nodes`` say left, -1 right, 0 neither."""
    vote = 0
    for n in nodes:
        name = names[n].split(":")[-1]
        vote += any(p.search(name) for p in _LEFT) - any(p.search(name) for p in _RIGHT)
    return int(np.sign(vote))


def _forward_from_knees(
    legs: list[_Leg], up: FloatArray, pose: FloatArray, frames: FloatArray | None, leg_length: float
) -> FloatArray:
    """Forward in the reference pose, from knees that bend forward over the motion.

    Per frame, ``cross(hip_a − hip_b, up)`` points forward when leg ``a`` is the left one; the
    knees' offset from their hip-ankle line says whether it does, whatever the heading.
    """
    if frames is not None:
        across = frames[:, legs[0].hip] - frames[:, legs[1].hip]
        ahead = np.cross(across, up)
        vote = 0.0
        for g in legs:
            bend = frames[:, g.knee] - 0.5 * (frames[:, g.hip] + frames[:, g.ankle])
            dots = np.einsum("fd,fd->f", bend, ahead) / max(float(np.linalg.norm(across[0])), 1e-12)
            vote += float(np.nansum(dots))
        if abs(vote) > 0.005 * leg_length * len(frames):
            hips = pose[legs[0].hip] - pose[legs[1].hip]
            return np.asarray(np.sign(vote) * np.cross(hips, up), dtype=np.float64)
    raise SkeletonMappingError(
        "cannot tell front from back: the feet do not point forward in the reference pose and "
        "the knees do not bend"
    )


def map_structure_any(
    names: list[str],
    parents: list[int],
    poses: list[FloatArray],
    frames: FloatArray | None = None,
) -> StructuralMapping:
    """:func:`map_structure` on the first pose that gives a confident mapping.

    A rest pose is not always upright (some exporters keep every rotation in the channels), so
    the caller passes the rest pose and a few frames; the first confident result wins. An
    unsure mapping (confidence below 0.5) is never returned: the error says why it was unsure.
    """
    first_error: SkeletonMappingError | None = None
    unsure: StructuralMapping | None = None
    for pose in poses:
        if not (np.all(np.isfinite(pose)) and float(np.ptp(pose, axis=0).max()) > 0):
            continue
        try:
            mapping = map_structure(names, parents, pose, frames)
        except SkeletonMappingError as exc:
            first_error = first_error or exc
            continue
        if mapping.confidence >= 0.5:
            return mapping
        unsure = unsure or mapping
    if unsure is not None:
        raise SkeletonMappingError("unsure in every pose tried: " + "; ".join(unsure.notes))
    raise first_error or SkeletonMappingError("no pose to read the skeleton's structure from")


def map_structure(
    names: list[str], parents: list[int], pose: FloatArray, frames: FloatArray | None = None
) -> StructuralMapping:
    """Find the common joints of a humanoid hierarchy in a reference pose.

    Parameters
    ----------
    names : list of str
        Point names (hints only: checked against the geometry's left and right).
    parents : list of int
        Parent index per point, -1 for the root.
    pose : ndarray of shape (n_points, 3)
        A reference pose, standing (T-pose, A-pose or any upright rest pose).
    frames : ndarray of shape (n_frames, n_points, 3), optional
        The motion, to tell front from back by the knees when the feet cannot.

    Raises
    ------
    SkeletonMappingError
        Not a humanoid: no five extremities, no trunk, legs without a shin; the message says
        which.
    """
    tree = _Tree(parents, pose)
    paths = tree.paths()
    if len(paths) < 5:
        raise SkeletonMappingError(
            f"a humanoid has five extremities (two hands, two feet, a head); this hierarchy "
            f"has {len(paths)} end(s)"
        )
    ends = [leaf for _, _, leaf in paths[:5]]
    # The body's size from its extremities: a root far from the body (an exporter's origin
    # node) must not count.
    size = float(np.linalg.norm(np.ptp(pose[ends], axis=0)))
    if size <= 0:
        raise SkeletonMappingError("the reference pose is a single point")
    if frames is not None:
        tree.mark_twists(frames, size)
    notes: list[str] = []
    confidence = 1.0
    if len(paths) > 5 and paths[5][0] > 0.8 * paths[4][0]:
        confidence = min(confidence, 0.6)
        notes.append(
            f"a sixth long chain ({names[paths[5][2]]}) is nearly as long as the fifth "
            f"({names[paths[4][2]]})"
        )
    below: dict[int, set[int]] = {i: set() for i in range(tree.n)}
    for e in ends:
        node = e
        while node >= 0:
            below[node].add(e)
            node = tree.parents[node]
    three = [i for i in range(tree.n) if len(below[i]) == 3]
    if not three:
        raise SkeletonMappingError(
            "no chest: no joint from which exactly three of the five extremities (two arms "
            "and the head) leave"
        )
    chest = max(three, key=lambda i: tree.depth[i])
    upper = sorted(below[chest])
    feet = [e for e in ends if e not in below[chest]]
    pelvis = tree.lca(tree.lca(feet[0], feet[1]), chest)
    if pelvis == chest:
        raise SkeletonMappingError("the legs leave from the chest: not a humanoid trunk")
    lengths = {e: float(np.sum(tree.bone[tree.path_down(chest, e)])) for e in upper}
    pairs = [
        (abs(lengths[a] - lengths[b]), a, b) for i, a in enumerate(upper) for b in upper[i + 1 :]
    ]
    _, hand_a, hand_b = min(pairs)
    head_end = next(e for e in upper if e not in (hand_a, hand_b))

    up = _unit(pose[head_end] - 0.5 * (pose[feet[0]] + pose[feet[1]]))
    upright = float(_unit(pose[chest] - pose[pelvis]) @ up)
    if upright < UPRIGHT:
        raise SkeletonMappingError(
            f"the trunk (pelvis to chest) leans {math.degrees(math.acos(max(-1.0, upright))):.0f}° "
            "from the feet-to-head line in the reference pose: not an upright body (a quadruped, "
            "or a lying pose)"
        )
    legs = [_leg(tree, pelvis, f, up, size) for f in feet]
    forward = np.zeros(3)
    for leg, f in zip(legs, feet, strict=True):
        toe = pose[f] - pose[leg.ankle]
        forward += toe - (toe @ up) * up
    leg_length = float(
        np.mean(
            [
                np.linalg.norm(pose[g.knee] - pose[g.hip])
                + np.linalg.norm(pose[g.ankle] - pose[g.knee])
                for g in legs
            ]
        )
    )
    if float(np.linalg.norm(forward)) < 0.05 * leg_length:
        forward = _forward_from_knees(legs, up, pose, frames, leg_length)
        notes.append("front told from the knees' bend (the feet give no direction)")
    forward = _unit(forward)
    left = np.cross(up, forward)

    def side(node: int) -> float:
        return float(pose[node] @ left)

    legs.sort(key=lambda g: -side(g.hip))  # left first
    arms = [_arm(tree, chest, e, size) for e in (hand_a, hand_b)]
    arms.sort(key=lambda a: -side(a.shoulder))
    for tops, what in (([g.hip for g in legs], "hips"), ([a.shoulder for a in arms], "shoulders")):
        # The line between the two should run left-right, not front-back.
        across = _unit(pose[tops[0]] - pose[tops[1]])
        if float(across @ left) < 0.5:
            confidence = min(confidence, 0.3)
            notes.append(f"the {what} are not side by side: left and right are unsure")
    left_nodes = [legs[0].hip, legs[0].knee, arms[0].shoulder, arms[0].elbow]
    right_nodes = [legs[1].hip, legs[1].knee, arms[1].shoulder, arms[1].elbow]
    if _name_side(names, left_nodes) < 0 < _name_side(names, right_nodes):
        confidence = min(confidence, 0.3)
        notes.append(
            "the names call left what the geometry finds on the right (a left-handed source?)"
        )

    sources: dict[str, int] = {"HipCenter": pelvis}
    derived: dict[str, Derivation] = {}
    for leg, s in zip(legs, ("Left", "Right"), strict=True):
        sources[f"Hip{s}"], sources[f"Knee{s}"], sources[f"Ankle{s}"] = leg.hip, leg.knee, leg.ankle
        ahead = leg.foot is not None and float((pose[leg.foot] - pose[leg.ankle]) @ forward) > 0
        # A foot joint that the chain goes on from (a ball with its toe) is a whole foot, however
        # short; a lone End Site shorter than expected is a foot cut off.
        whole = leg.foot is not None and bool(tree.children[leg.foot])
        long_enough = leg.tail >= SHORT_END * ANKLE_TO_BALL * leg.length
        if leg.foot is not None and (whole or (ahead and long_enough)):
            sources[f"Foot{s}"] = leg.foot
        elif leg.tip is not None and ahead and leg.tail > _TINY * size:
            derived[f"Foot{s}"] = Derivation(
                (leg.ankle,),
                (1.0,),
                toward=(leg.ankle, leg.tip),
                length=ANKLE_TO_BALL * leg.length,
                method="along the foot's end",
            )
        else:
            derived[f"Foot{s}"] = Derivation(
                (leg.ankle,), (1.0,), forward=0.125, down=0.06, method="ahead of the ankle"
            )
    for arm, s in zip(arms, ("Left", "Right"), strict=True):
        sources[f"Shoulder{s}"], sources[f"Elbow{s}"], sources[f"Wrist{s}"] = (
            arm.shoulder,
            arm.elbow,
            arm.wrist,
        )
        hand_length = HAND_OVER_FOREARM * arm.forearm
        if arm.hand is not None and arm.tail >= SHORT_END * hand_length:
            sources[f"Hand{s}"] = arm.hand
        elif arm.tip is not None and arm.tail > _TINY * size:
            derived[f"Hand{s}"] = Derivation(
                (arm.wrist,),
                (1.0,),
                toward=(arm.wrist, arm.tip),
                length=hand_length,
                method="along the hand's end",
            )
        else:
            derived[f"Hand{s}"] = Derivation(
                (arm.wrist,),
                (1.0,),
                toward=(arm.elbow, arm.wrist),
                length=hand_length,
                method="along the forearm",
            )
    trunk = tree.path_down(pelvis, chest)
    spine = next((n for n in trunk if tree.bone[n] > _TINY * size or n == chest), chest)
    if spine != chest:
        sources["Spine"] = spine
    else:
        derived["Spine"] = Derivation(
            (pelvis, chest),
            (1.0 - SPINE_ALONG_PELVIS_TO_CHEST, SPINE_ALONG_PELVIS_TO_CHEST),
            method="on the pelvis-chest line",
        )
    torso = float(np.sum(tree.bone[trunk]))
    _head(tree, chest, head_end, size, torso, sources, derived)
    return StructuralMapping(
        sources=sources,
        derived=derived,
        confidence=confidence,
        notes=notes,
        frame={"up": up, "forward": forward, "left": left},
        leg_length=leg_length,
    )


def _head(
    tree: _Tree,
    chest: int,
    end: int,
    size: float,
    torso: float,
    sources: dict[str, int],
    derived: dict[str, Derivation],
) -> None:
    nodes = tree.path_down(chest, end)
    branch = next((k for k, n in enumerate(nodes[:-1]) if _branches(tree, n, size) > 1), None)
    if branch is not None:
        head = branch
    elif len(nodes) >= 2:
        head = len(nodes) - 2
    else:
        head = 0
    top = HEAD_TOP_OVER_TORSO * torso
    last = float(tree.bone[nodes[-1]]) if len(nodes) >= 2 else 0.0
    if branch is None and len(nodes) >= 2 and last > 1.3 * top:
        # The chain ends at the neck: its End Site reaches the top of a head that has no joint.
        derived["Head"] = Derivation(
            (nodes[-1],),
            (1.0,),
            toward=(nodes[-1], nodes[-2]),
            length=top,
            method="below the neck's end, a head's height",
        )
        head = len(nodes) - 1
    else:
        sources["Head"] = nodes[head]
    if head > 0:
        sources["ShoulderCenter"] = nodes[0]
    else:
        derived["ShoulderCenter"] = Derivation(
            (chest, nodes[head]),
            (1.0 - NECK_BASE_ALONG_CHEST_TO_HEAD, NECK_BASE_ALONG_CHEST_TO_HEAD),
            method="on the chest-head line",
        )


def derive_positions(
    positions: FloatArray, derivation: Derivation, mapping: StructuralMapping, hips: tuple[int, int]
) -> FloatArray:
    """A derived joint's positions in every frame.

    Parameters
    ----------
    positions : ndarray of shape (n_frames, n_points, 3)
    derivation : Derivation
    mapping : StructuralMapping
    hips : (int, int)
        Source indices of the left and right hips (the per-frame forward direction).

    Returns
    -------
    ndarray of shape (n_frames, 3)
    """
    out = np.einsum(
        "k,fkd->fd", np.asarray(derivation.weights), positions[:, list(derivation.points)]
    )
    if derivation.toward is not None:
        a, b = derivation.toward
        step = positions[:, b] - positions[:, a]
        norm = np.linalg.norm(step, axis=1, keepdims=True)
        step = np.divide(step, norm, out=np.zeros_like(step), where=norm > 0)
        out = out + derivation.length * step
    if derivation.down:
        out = out - derivation.down * mapping.leg_length * mapping.frame["up"]
    if derivation.forward:
        across = positions[:, hips[0]] - positions[:, hips[1]]
        forward: FloatArray = np.cross(across, mapping.frame["up"])
        norm = np.linalg.norm(forward, axis=1, keepdims=True)
        forward = np.divide(forward, norm, out=np.zeros_like(forward), where=norm > 0)
        out = out + derivation.forward * mapping.leg_length * forward
    return np.asarray(out, dtype=np.float64)


__all__ = [
    "Derivation",
    "StructuralMapping",
    "derive_positions",
    "map_structure",
    "map_structure_any",
]
