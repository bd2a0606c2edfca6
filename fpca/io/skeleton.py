"""Finding the arm in any BVH rig: by the skeleton's topology and the geometry of its first frame.

Rigs differ in names (``mixamorig:RightArm``, ``Shoulder_R``, ``Bip01 R UpperArm``), in meanings
(``RightShoulder`` is the clavicle in CMU and Mixamo rigs, the upper arm where the clavicle is
``RightCollar``), in where the chain ends (a hand with fingers, or a wrist), in the up axis, the length unit
and the rotation orders. What they share is the body: an arm is a chain that branches off the spine and
ends in two long segments of similar length (upper arm and forearm), after which only short ones follow
(hand, fingers). The search, in order:

1. **Limbs.** Every chain ``shoulder -> upper arm -> forearm -> hand`` whose last two segments are long
   (at least :data:`LONG_SEGMENT` of the body's size) and within a factor :data:`MAX_SEGMENT_RATIO` of
   each other, with nothing as long below the hand (:data:`TIP_FRACTION`). On one branch only the most
   balanced pair is kept (so a CMU clavicle as long as the forearm does not pass for an upper arm).
2. **Arms, not legs.** Limbs are grouped by their branch point (the nearest ancestor with two or more
   children). The spine runs from the legs' branch point up to the arms', so a group whose branch point
   lies above another's in the tree holds the legs; the remaining groups hold the arms (names such as
   leg/thigh/foot exclude a group when the tree cannot tell).
3. **Up, forward, sides.** Up is the spine's direction (root to the arms' branch point) in the first
   frame; forward is the direction the feet point (foot to toe, perpendicular to up); the right side is
   ``forward x up``. An arm whose upper-arm joint lies on the right of its branch point is the right arm.
   Without feet, the side comes from the joint names (``Right``, ``R``, ``_r``, ...).
4. **One answer or a clear error.** Several arms on the requested side are told apart by the joint names
   (role words: clavicle/collar/shoulder, arm/upperarm/humerus, forearm/lowerarm/elbow, hand/wrist); if
   that does not settle it, :class:`ArmDetectionError` names the candidate chains and the option to choose.

The zero-rotation pose is not used for geometry: in rigs such as Bandai's, the joints' local frames are
bone-aligned, so the skeleton is folded up when every rotation is zero; the first recorded frame is a body.
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from fpca.arrays import FloatArray
from fpca.errors import InputError
from fpca.io.bvh import POSITION_CHANNELS, BvhMotion, Skeleton

LONG_SEGMENT = 0.08  # an upper arm or forearm is at least this fraction of the body's size (fingers: ~0.03)
MAX_SEGMENT_RATIO = 2.0  # upper arm / forearm (people: 1.1-1.5)
TIP_FRACTION = 0.6  # below the hand, no segment longer than this fraction of the longer arm segment
SIDE_MARGIN = 0.02  # an arm nearer than this fraction of the body's size to the mid-plane has no side
AXES = "XYZ"

ROLE_WORDS = {
    "shoulder": ("clavicle", "collar", "shoulder", "clav"),
    "upper_arm": ("upperarm", "arm", "humerus", "uparm", "uarm", "shldr", "shoulder"),
    "forearm": ("forearm", "lowerarm", "elbow", "lowarm", "farm", "radius"),
    "hand": ("hand", "wrist"),
}
LEG_WORDS = ("leg", "upleg", "thigh", "knee", "shin", "calf", "foot", "ankle", "toe", "hip")
SIDE_WORDS = {"right": ("right", "r", "rt", "rgt"), "left": ("left", "l", "lt", "lft")}


class ArmDetectionError(InputError):
    """No arm, or more than one, matches the requested side; the message names the candidates and the option."""


@dataclass(frozen=True)
class Limb:
    """A candidate arm: joint indices of the chain and its two long segments (file unit)."""

    shoulder: int
    upper_arm: int
    forearm: int
    hand: int
    branch: int
    upper_length: float
    forearm_length: float


@dataclass(frozen=True)
class ArmFinding:
    """What the search found: the chain (joint indices), why, and the body's frame in the first frame.

    ``up`` / ``forward`` are unit vectors in world coordinates (``forward`` None without feet);
    ``found_by`` is ``"geometry"`` or ``"names"`` (what decided the side), ``reasons`` the evidence in words.
    """

    limb: Limb
    side: str
    up: FloatArray | None
    forward: FloatArray | None
    found_by: str
    reasons: tuple[str, ...]
    warnings: tuple[str, ...] = ()
    counterpart: Limb | None = None


@dataclass(frozen=True)
class _Pose:
    """The first frame: world positions (n_joints, 3), rotations, local segment lengths and the body's size."""

    positions: FloatArray
    rotations: FloatArray
    segments: FloatArray
    tips: dict[int, FloatArray] = field(default_factory=dict)
    size: float = 1.0


# ------------------------------------------------------------------------------------------------- names


@functools.lru_cache(maxsize=4096)
def name_tokens(name: str) -> tuple[str, ...]:
    """Lower-case words of a joint name without its namespace: ``mixamorig:RightForeArm`` -> right, fore, arm."""
    base = re.split(r"[:|]", name)[-1]
    words = re.findall(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+", base)
    return tuple(w.lower() for w in words)


def compact_name(name: str) -> str:
    """The name without namespace, separators and case: ``mixamorig:Right_Fore Arm`` -> ``rightforearm``."""
    return "".join(name_tokens(name))


@functools.lru_cache(maxsize=4096)
def name_side(name: str) -> str | None:
    """``"right"`` / ``"left"`` when the name says so (a side word, or a name starting or ending with one)."""
    tokens = name_tokens(name)
    compact = "".join(tokens)
    for side, words in SIDE_WORDS.items():
        if any(t in words for t in tokens) or compact.startswith(side) or compact.endswith(side):
            return side
    return None


def role_score(names: Sequence[str]) -> int:
    """How many of the four joints (shoulder, upper arm, forearm, hand) carry a word of their role."""
    score = 0
    side_words = {w for words in SIDE_WORDS.values() for w in words}
    for name, words in zip(names, ROLE_WORDS.values(), strict=True):
        core = "".join(t for t in name_tokens(name) if t not in side_words)
        for side in SIDE_WORDS:
            core = core.removeprefix(side).removesuffix(side)
        score += any(core == w or core.endswith(w) for w in words)
    return score


def is_leg_name(name: str) -> bool:
    return any(w in LEG_WORDS or w.endswith(("leg", "thigh", "foot", "toe")) for w in name_tokens(name))


# ------------------------------------------------------------------------------------------------- geometry


@dataclass(frozen=True)
class _PosePlan:
    """What the first-frame pose needs from a skeleton: where its channels go, by Euler order, and its levels."""

    offsets: FloatArray  # (n, 3)
    position_at: tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]]  # joint, axis, column of position channels
    orders: tuple[tuple[str, tuple[int, ...], FloatArray], ...]  # Euler order, its joints, their columns (m, 3)
    parents: tuple[int, ...]
    ends: tuple[tuple[int, FloatArray], ...]
    levels: tuple[tuple[list[int], list[int]], ...]  # per depth below the roots: (joints, their parents)


def _pose_plan(sk: Skeleton) -> _PosePlan:
    joints_at, axes_at, cols_at = [], [], []
    by_order: dict[str, tuple[list[int], list[list[int]]]] = {}
    for i, j in enumerate(sk.joints):
        start = sk.columns[i]
        cols = []
        for k, c in enumerate(j.channels):
            if c in POSITION_CHANNELS:
                joints_at.append(i)
                axes_at.append(POSITION_CHANNELS.index(c))
                cols_at.append(start + k)
            else:
                cols.append(start + k)
        if cols:
            order = "".join(j.channels[c - start][0] for c in cols)
            joints, columns = by_order.setdefault(order, ([], []))
            joints.append(i)
            columns.append(cols)
    offsets = np.array([j.offset for j in sk.joints], dtype=np.float64).reshape(len(sk.joints), 3)
    depth: list[int] = []
    for j in sk.joints:
        depth.append(0 if j.parent < 0 else depth[j.parent] + 1)
    levels = tuple(([i for i, d in enumerate(depth) if d == level],
                    [sk.joints[i].parent for i, d in enumerate(depth) if d == level])
                   for level in range(1, max(depth) + 1))
    return _PosePlan(offsets, (tuple(joints_at), tuple(axes_at), tuple(cols_at)),
                     tuple((o, tuple(js), np.asarray(cs)) for o, (js, cs) in by_order.items()),
                     tuple(j.parent for j in sk.joints),
                     tuple((i, np.asarray(j.end_site)) for i, j in enumerate(sk.joints) if j.end_site is not None),
                     levels)


def _first_frame_pose(motion: BvhMotion) -> _Pose:
    """World positions and rotations of every joint in the first frame, end sites, segment lengths, body size.

    The local rotations of all joints with one Euler order are made in one call and the chain products level by
    level (the search runs on every file read).
    """
    plan = _pose_plan(motion.skeleton)
    row = motion.frames[0]
    n = len(plan.parents)
    local_r = np.tile(np.eye(3), (n, 1, 1))
    local_t = plan.offsets.copy()
    joints_at, axes_at, cols_at = plan.position_at
    local_t[list(joints_at), list(axes_at)] = row[list(cols_at)]
    for order, same_order, columns in plan.orders:
        local_r[list(same_order)] = Rotation.from_euler(order, row[columns], degrees=True).as_matrix()
    pos, rots = local_t.copy(), local_r.copy()  # roots: their own; below, level by level
    for level, parents in plan.levels:
        pos[level] = pos[parents] + np.einsum("nij,nj->ni", rots[parents], local_t[level])
        rots[level] = rots[parents] @ local_r[level]
    segments = np.linalg.norm(local_t, axis=1)
    segments[[i for i, p in enumerate(plan.parents) if p < 0]] = 0.0
    tips = {i: pos[i] + rots[i] @ end for i, end in plan.ends}
    points = np.vstack([pos, *tips.values()]) if tips else pos
    size = float(np.max(np.ptp(points, axis=0)))
    return _Pose(pos, rots, segments, tips, size if size > 0 and math.isfinite(size) else 1.0)


def _subtree_max_segment(sk: Skeleton, segments: FloatArray) -> FloatArray:
    """Per joint, the longest segment strictly below it (0 for a leaf)."""
    out = np.zeros(len(sk.joints))
    for i in range(len(sk.joints) - 1, 0, -1):  # parents come before children in BVH order
        p = sk.joints[i].parent
        if p >= 0:
            out[p] = max(out[p], segments[i], out[i])
    return out


def _branch_point(sk: Skeleton, joint: int, n_children: list[int]) -> int:
    """Nearest strict ancestor with two or more children (the root when the chain never branches)."""
    i = sk.joints[joint].parent
    while i >= 0:
        if n_children[i] >= 2 or sk.joints[i].parent < 0:
            return i
        i = sk.joints[i].parent
    return 0


def find_limbs(motion: BvhMotion, pose: _Pose | None = None) -> list[Limb]:
    """Every chain ending in two long segments of similar length (see the module docstring, step 1)."""
    pose = pose or _first_frame_pose(motion)
    sk = motion.skeleton
    n_children = [0] * len(sk.joints)
    for j in sk.joints:
        if j.parent >= 0:
            n_children[j.parent] += 1
    below = _subtree_max_segment(sk, pose.segments)
    long = LONG_SEGMENT * pose.size
    found: list[Limb] = []
    for h, jh in enumerate(sk.joints):
        f = jh.parent
        u = sk.joints[f].parent if f >= 0 else -1
        s = sk.joints[u].parent if u >= 0 else -1
        if s < 0:
            continue
        a, b = pose.segments[f], pose.segments[h]
        if min(a, b) < long or max(a, b) > MAX_SEGMENT_RATIO * min(a, b) or below[h] >= TIP_FRACTION * max(a, b):
            continue
        found.append(Limb(s, u, f, h, _branch_point(sk, u, n_children), float(a), float(b)))
    return _one_per_branch(sk, found)


def _one_per_branch(sk: Skeleton, limbs: list[Limb]) -> list[Limb]:
    """Of nested limbs on one branch (one's upper arm an ancestor of the other's), the most balanced pair."""
    kept: list[Limb] = []
    for limb in sorted(limbs, key=lambda x: -min(x.upper_length, x.forearm_length)):
        chain = set(sk.chain(limb.hand))
        if not any(k.branch == limb.branch and (k.upper_arm in chain or limb.upper_arm in sk.chain(k.hand))
                   for k in kept):
            kept.append(limb)
    return sorted(kept, key=lambda x: x.upper_arm)


def _descendants(sk: Skeleton, joint: int) -> set[int]:
    out: set[int] = set()
    for i in range(joint + 1, len(sk.joints)):  # parents come before children
        if sk.joints[i].parent == joint or sk.joints[i].parent in out:
            out.add(i)
    return out


def _is_ancestor(sk: Skeleton, a: int, b: int) -> bool:
    """Whether joint ``a`` lies strictly above joint ``b``."""
    return a != b and a in sk.chain(b)


def split_arms_legs(motion: BvhMotion, limbs: list[Limb]) -> tuple[list[Limb], list[Limb]]:
    """(arms, legs): step 2 of the module docstring."""
    sk = motion.skeleton
    branches = {limb.branch for limb in limbs}
    lower = {b for b in branches if any(_is_ancestor(sk, b, other) for other in branches)}
    arms = [limb for limb in limbs if limb.branch not in lower]
    legs = [limb for limb in limbs if limb.branch in lower]
    if not legs:  # one group: names may still say these are legs
        named_legs = [limb for limb in arms if all(is_leg_name(sk.joints[i].name)
                                                   for i in (limb.upper_arm, limb.forearm, limb.hand))]
        if named_legs and len(named_legs) < len(arms):
            arms = [limb for limb in arms if limb not in named_legs]
            legs = named_legs
    # a "limb" along the spine (its hand above an arm) is not a leg: it must not say where the feet point
    arm_joints = {limb.upper_arm for limb in arms}
    legs = [leg for leg in legs if not any(_is_ancestor(sk, leg.hand, u) for u in arm_joints)]
    return arms, legs


def _unit_or_none(v: FloatArray, minimum: float) -> FloatArray | None:
    norm = float(np.linalg.norm(v))
    return None if not np.isfinite(norm) or norm < minimum else np.asarray(v / norm, dtype=np.float64)


def _up_vector(motion: BvhMotion, pose: _Pose, arms: list[Limb], legs: list[Limb]) -> FloatArray | None:
    """The spine's direction in the first frame: root to the arms' branch point (or feet to it)."""
    if not arms:
        return None
    minimum = 0.05 * pose.size
    top = np.mean([pose.positions[a.branch] for a in arms], axis=0)
    up = _unit_or_none(top - pose.positions[0], minimum)
    if up is None and legs:
        up = _unit_or_none(top - np.mean([pose.positions[leg.hand] for leg in legs], axis=0), minimum)
    return up


def _farthest_point_below(sk: Skeleton, pose: _Pose, joint: int) -> FloatArray:
    """The joint or end site below ``joint`` farthest from it (the toe tip below a foot)."""
    below = _descendants(sk, joint)
    points = [pose.positions[k] for k in below]
    points += [p for k, p in pose.tips.items() if k == joint or k in below]
    if not points:
        return np.asarray(pose.positions[joint], dtype=np.float64)
    base = pose.positions[joint]
    return np.asarray(max(points, key=lambda p: float(np.linalg.norm(p - base))), dtype=np.float64)


def _forward_vector(motion: BvhMotion, pose: _Pose, legs: list[Limb], up: FloatArray | None) -> FloatArray | None:
    """Where the feet point in the first frame, perpendicular to up (None without feet)."""
    if up is None or not legs:
        return None
    sk = motion.skeleton
    toes = [_farthest_point_below(sk, pose, leg.hand) - pose.positions[leg.hand] for leg in legs]
    mean = np.mean(toes, axis=0)
    return _unit_or_none(mean - up * (mean @ up), 0.02 * pose.size)


def axis_name(v: FloatArray) -> str:
    """The coordinate axis (``"X"``, ``"Y"``, ``"Z"``) closest to a direction."""
    return AXES[int(np.argmax(np.abs(v)))]


# ------------------------------------------------------------------------------------------------- the search


def chain_text(sk: Skeleton, limb: Limb) -> str:
    return ">".join(sk.joints[i].name for i in (limb.shoulder, limb.upper_arm, limb.forearm, limb.hand))


def _name_side_of(sk: Skeleton, limb: Limb) -> str | None:
    sides = {name_side(sk.joints[i].name) for i in (limb.shoulder, limb.upper_arm, limb.forearm, limb.hand)}
    sides.discard(None)
    return sides.pop() if len(sides) == 1 else None


def _geometric_side(pose: _Pose, limb: Limb, up: FloatArray | None, forward: FloatArray | None) -> str | None:
    if up is None or forward is None:
        return None
    right = np.cross(forward, up)
    offset = float((pose.positions[limb.upper_arm] - pose.positions[limb.branch]) @ right)
    if abs(offset) < SIDE_MARGIN * pose.size:
        return None
    return "right" if offset > 0 else "left"


def find_arm(motion: BvhMotion, side: str = "right") -> ArmFinding:
    """The arm chain on ``side`` (``"right"`` or ``"left"``) of a recording; see the module docstring.

    Raises
    ------
    ArmDetectionError
        No arm, or several on that side that neither geometry nor names tell apart; one line naming the
        candidates and the ``--arm`` option.
    """
    if side not in SIDE_WORDS:
        raise InputError(f"side must be 'right' or 'left', got {side!r}", field="side")
    sk = motion.skeleton
    pose = _first_frame_pose(motion)
    arms, legs = split_arms_legs(motion, find_limbs(motion, pose))
    if not arms:
        raise ArmDetectionError("no arm found: no chain ends in two long segments of similar length (upper arm "
                                "and forearm); choose one with --arm SHOULDER,UPPER_ARM,FOREARM,HAND",
                                source=motion.source)
    up = _up_vector(motion, pose, arms, legs)
    if up is not None:  # legs hang down from their branch point (a neck and head can pass for a limb)
        legs = [leg for leg in legs if (pose.positions[leg.hand] - pose.positions[leg.branch]) @ up < 0]
    forward = _forward_vector(motion, pose, legs, up)
    sides: dict[int, tuple[str | None, str]] = {}
    warnings: list[str] = []
    for k, limb in enumerate(arms):
        geometric, named = _geometric_side(pose, limb, up, forward), _name_side_of(sk, limb)
        if geometric is not None:
            sides[k] = (geometric, "geometry")
            if named is not None and named != geometric:
                warnings.append(f"joint names of {chain_text(sk, limb)} say {named}, the body's geometry says "
                                f"{geometric}; using geometry (choose with --arm to override)")
        elif named is not None:
            sides[k] = (named, "names")
        else:
            sides[k] = (None, "")
    on_side = [k for k, (s, _) in sides.items() if s == side]
    if len(on_side) > 1:
        scores = {k: role_score([sk.joints[i].name for i in (arms[k].shoulder, arms[k].upper_arm,
                                                                arms[k].forearm, arms[k].hand)]) for k in on_side}
        best = max(scores.values())
        on_side = [k for k in on_side if scores[k] == best]
    if len(on_side) != 1:
        raise _ambiguity(motion, side, arms, sides, on_side)
    k = on_side[0]
    limb, found_by = arms[k], sides[k][1]
    others = [arms[j] for j, (s, _) in sides.items() if s is not None and s != side]
    reasons = _reasons(motion, pose, limb, side, found_by, up, forward)
    return ArmFinding(limb, side, up, forward, found_by, reasons, tuple(warnings),
                      others[0] if len(others) == 1 else None)


def _ambiguity(motion: BvhMotion, side: str, arms: list[Limb], sides: dict[int, tuple[str | None, str]],
               on_side: list[int]) -> ArmDetectionError:
    sk = motion.skeleton
    option = "choose one with --arm SHOULDER,UPPER_ARM,FOREARM,HAND"
    if on_side:
        listed = "; ".join(chain_text(sk, arms[k]) for k in on_side)
        return ArmDetectionError(f"ambiguous {side} arm: {len(on_side)} candidate chains ({listed}); {option}",
                                 source=motion.source)
    unknown = [k for k, (s, _) in sides.items() if s is None]
    listed = "; ".join(f"{chain_text(sk, a)} ({sides[k][0] or 'side unknown'})" for k, a in enumerate(arms))
    if unknown:
        return ArmDetectionError(f"cannot tell the {side} arm: no feet to tell forward from and no side in the "
                                 f"joint names; candidate chains: {listed}; {option}", source=motion.source)
    return ArmDetectionError(f"no {side} arm found; candidate chains: {listed}; {option} or --side",
                             source=motion.source)


def _reasons(motion: BvhMotion, pose: _Pose, limb: Limb, side: str, found_by: str, up: FloatArray | None,
             forward: FloatArray | None) -> tuple[str, ...]:
    sk = motion.skeleton
    names = [sk.joints[i].name for i in (limb.shoulder, limb.upper_arm, limb.forearm, limb.hand)]
    out = [f"two long segments {limb.upper_length:.4g} and {limb.forearm_length:.4g} (file unit) below "
           f"{sk.joints[limb.branch].name}, nothing as long below {names[3]}"]
    if found_by == "geometry" and up is not None and forward is not None:
        out.append(f"on the {side}: up {axis_name(up)} (spine), forward {axis_name(forward)} (feet), "
                   f"right = forward x up")
    else:
        out.append(f"side from the joint names ({side})")
    score = role_score(names)
    out.append(f"names agree with {score} of 4 roles (shoulder, upper arm, forearm, hand)")
    return tuple(out)


# ------------------------------------------------------------------------------------------------- mirroring

_REFLECTIONS = ((-1.0, 1.0, 1.0), (1.0, -1.0, 1.0), (1.0, 1.0, -1.0), (-1.0, -1.0, -1.0))


def mirror_reflection(motion: BvhMotion, left: Limb, right: Limb | None) -> tuple[float, float, float]:
    """The reflection ``S`` (a diagonal of +-1, det -1) relating the left arm's joint frames to the right's.

    A left-arm rotation ``R`` mirrored is ``S R S``: the rotation the right arm would make in the mirror
    image. ``S`` maps the right arm's segment offsets onto the left's: ``diag(-1, 1, 1)``-type reflections for
    rigs whose joint frames are aligned with the world (CMU, Mixamo, Biovision), ``-I`` for rigs whose left
    frames are the right's turned half a turn ("mirror behaviour", Bandai). When both fit (bones along one
    axis), the reflection of the axis along which the two clavicles' offsets differ is taken if it fits,
    else ``-I``. Without a right arm, the world's lateral axis seen from the upper arm's parent frame.
    """
    sk = motion.skeleton
    pose = _first_frame_pose(motion)
    if right is None:
        lateral_world = pose.positions[left.upper_arm] - pose.positions[left.branch]
        local = pose.rotations[left.shoulder].T @ lateral_world
        axis = int(np.argmax(np.abs(local)))
        signs = [-1.0 if d == axis else 1.0 for d in range(3)]
        return signs[0], signs[1], signs[2]
    first = motion.with_frames(motion.frames[:1])
    pairs = [(first.local_translations(r)[0], first.local_translations(le)[0])
             for r, le in ((right.upper_arm, left.upper_arm), (right.forearm, left.forearm),
                           (right.hand, left.hand))]
    scale = sum(float(np.linalg.norm(o)) for o, _ in pairs) or 1.0
    residual = {s: sum(float(np.linalg.norm(np.asarray(s) * o_r - o_l)) for o_r, o_l in pairs) / scale
                for s in _REFLECTIONS}
    fitting = [s for s in _REFLECTIONS if residual[s] < 0.1]
    if len(fitting) == 1:
        return fitting[0]
    if not fitting:
        return min(_REFLECTIONS, key=lambda s: residual[s])
    clavicle_axis = None
    if sk.joints[left.shoulder].parent == sk.joints[right.shoulder].parent >= 0:
        d = first.local_translations(left.shoulder)[0] - first.local_translations(right.shoulder)[0]
        clavicle_axis = int(np.argmax(np.abs(d)))
    for s in fitting:
        if clavicle_axis is not None and s[clavicle_axis] < 0 and sum(s) == 1.0:
            return s
    return (-1.0, -1.0, -1.0) if (-1.0, -1.0, -1.0) in fitting else fitting[0]
