"""Humanoid detection from a rig's hierarchy and rest geometry; bone names only break ties.

    detect_structure(RigGeometry) -> StructureMatch   # joint -> bone, confidence per joint

:class:`RigGeometry` holds every bone's name, parent index and rest head/tail, in one space whose
``up`` axis is given (Blender world: Z).  The detector finds

* the legs: the two mirror-symmetric chains of three or more bones that descend from one bone to
  the lowest points of the rig (thigh, shin, foot, toes);
* the hips: the nearest bone above the legs' branch point with a chain rising from it; the spine
  is the chain from the hips to the highest point (chest = where the arms branch, head by height);
* the arms: the two chains branching off the spine that reach furthest sideways.

Left and right come from geometry: forward is where the toes (or feet) point, left = up x forward,
and a chain is left when it lies on that side.  Names only rank near-equal candidates: helper
words (twist, roll, end, ik, ...) and segment numbers (``.001``) count against a bone.
"""
from __future__ import annotations

import dataclasses
import re

import numpy as np

from ..skeleton import SKELETON

HELPER_WORDS = frozenset((
    "twist", "roll", "share", "part", "helper", "ik", "pole", "target", "ctrl", "control", "mch", "org", "prop",
    "weapon", "nub", "end", "tip", "top", "adj", "sec", "hair", "eye", "jaw", "tongue", "teeth", "breast", "bust",
    "skirt", "cloth", "tail", "heel", "corrective", "dummy"))
"""Words (case-insensitive, split at separators and camelCase) that make a bone read like a helper."""
_TOKEN = re.compile(r"[A-Z]?[a-z]+|[A-Z]+(?![a-z])")
SEGMENT_NUMBER = re.compile(r"\.\d{3}$")


def helper_penalty(name: str) -> float:
    """0 for an ordinary bone name, up to 1 for names that read like helpers or segments."""
    words = {w.lower() for w in _TOKEN.findall(name)}
    return 0.5 * bool(words & HELPER_WORDS) + 0.5 * bool(SEGMENT_NUMBER.search(name))


@dataclasses.dataclass(frozen=True, eq=False)
class RigGeometry:
    """names (B,); parents (B,) index or -1; heads, tails (B, 3) rest positions; up (3,) unit vector."""

    names: tuple[str, ...]
    parents: tuple[int, ...]
    heads: np.ndarray
    tails: np.ndarray
    up: np.ndarray = dataclasses.field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    def __post_init__(self):
        B = len(self.names)
        heads = np.asarray(self.heads, np.float64).reshape(B, 3)
        tails = np.asarray(self.tails, np.float64).reshape(B, 3)
        up = np.asarray(self.up, np.float64)
        object.__setattr__(self, "names", tuple(self.names))
        object.__setattr__(self, "parents", tuple(int(p) for p in self.parents))
        object.__setattr__(self, "heads", heads)
        object.__setattr__(self, "tails", tails)
        object.__setattr__(self, "up", up / max(np.linalg.norm(up), 1e-12))
        if len(self.parents) != B:
            raise ValueError(f"{B} bone names but {len(self.parents)} parents")


@dataclasses.dataclass(frozen=True)
class StructureMatch:
    """bones: canonical joint -> bone name or None; confidence: joint -> 0..1 (mapped joints only);
    notes: why a confidence is below 1 (for the UI)."""

    bones: dict[str, str | None]
    confidence: dict[str, float]
    notes: tuple[str, ...] = ()


class _Tree:
    """Children, subtree extremes and depths of a RigGeometry."""

    def __init__(self, g: RigGeometry):
        self.g = g
        B = len(g.names)
        self.children = [[] for _ in range(B)]
        for b, p in enumerate(g.parents):
            if p >= 0:
                self.children[p].append(b)
        self.z = g.heads @ g.up
        order = self._post_order()
        leaf_tail_z = g.tails @ g.up
        self.low = self.z.copy()
        self.high = np.maximum(self.z, leaf_tail_z)
        self.depth = np.ones(B, int)
        for b in order:
            for c in self.children[b]:
                self.low[b] = min(self.low[b], self.low[c])
                self.high[b] = max(self.high[b], self.high[c])
                self.depth[b] = max(self.depth[b], self.depth[c] + 1)
        roots = [b for b in range(B) if g.parents[b] < 0]
        size = {r: self._size(r) for r in roots}
        main = max(roots, key=lambda r: size[r]) if roots else -1
        inside = self.subtree(main) if main >= 0 else []
        self.height = max(float(np.ptp(self.z[inside])) if inside else 0.0, 1e-9)

    def _post_order(self):
        out, stack = [], [b for b, p in enumerate(self.g.parents) if p < 0]
        while stack:
            b = stack.pop()
            out.append(b)
            stack.extend(self.children[b])
        return out[::-1]

    def _size(self, r):
        return len(self.subtree(r))

    def subtree(self, b) -> list[int]:
        out, stack = [], [b]
        while stack:
            x = stack.pop()
            out.append(x)
            stack.extend(self.children[x])
        return out

    def ancestors(self, b) -> list[int]:
        out, p = [], self.g.parents[b]
        while p >= 0:
            out.append(p)
            p = self.g.parents[p]
        return out

    def follow(self, b, key) -> list[int]:
        """Path from b, at each bone into the child with the largest key(child)."""
        path = [b]
        while self.children[path[-1]]:
            path.append(max(self.children[path[-1]], key=key))
        return path

    def name_rank(self, b) -> float:
        return -helper_penalty(self.g.names[b])


def _horizontal(v, up):
    return v - np.outer(v @ up, up) if v.ndim == 2 else v - np.dot(v, up) * up


# ------------------------------------------------------------------ legs
def _leg_paths(t: _Tree):
    """Best (branch bone, path_a, path_b, margin) of two symmetric descending chains."""
    H = t.height
    cands = []
    for a in range(len(t.g.names)):
        kids = t.children[a]
        if len(kids) < 2:
            continue
        down = []
        for c in kids:
            path = t.follow(c, lambda k: (-round(t.low[k] / (0.02 * H)), t.depth[k], t.name_rank(k)))
            drop_self = t.z[c] - t.low[c]
            if len(path) >= 3 and drop_self >= 0.2 * H and t.z[a] - t.low[c] >= 0.25 * H:
                down.append((c, path))
        for i in range(len(down)):
            for j in range(i + 1, len(down)):
                (c1, p1), (c2, p2) = down[i], down[j]
                apart = np.linalg.norm(_horizontal(t.g.heads[c1] - t.g.heads[c2], t.g.up))
                if apart < 0.02 * H:
                    continue
                len1 = np.linalg.norm(np.diff(t.g.heads[p1], axis=0), axis=1).sum() + 1e-9
                len2 = np.linalg.norm(np.diff(t.g.heads[p2], axis=0), axis=1).sum() + 1e-9
                score = ((t.z[a] - t.low[c1]) + (t.z[a] - t.low[c2])) / H
                score -= 5.0 * abs(t.low[c1] - t.low[c2]) / H + 2.0 * abs(np.log(len1 / len2))
                score -= 0.1 * (helper_penalty(t.g.names[c1]) + helper_penalty(t.g.names[c2]))
                score += 0.001 * len(t.ancestors(a))    # the deform chain rather than a helper copy of it
                cands.append((score, a, p1, p2))
    if not cands:
        return None
    cands.sort(key=lambda c: -c[0])
    margin = cands[0][0] - cands[1][0] if len(cands) > 1 else 1.0
    return cands[0][1], cands[0][2], cands[0][3], margin


def _segment_leg(t: _Tree, path):
    """Leg path -> (upper, lower, foot, toes or None) bone indices."""
    g, up = t.g, t.g.up
    pts = [g.heads[b] for b in path] + [g.tails[path[-1]]]
    top_z, low_z = t.z[path[0]], min(t.low[path[-1]], t.z[path[-1]])
    span = max(top_z - low_z, 1e-9)
    # upper leg: the first bone that runs down more than sideways
    upper_i = 0
    for i in range(len(path)):
        d = pts[i + 1] - pts[i]
        if -np.dot(d, up) > np.linalg.norm(_horizontal(d, up)):
            upper_i = i
            break
    # foot: the first bone below the upper leg whose head is in the lowest fifth of the leg
    foot_i = None
    for i in range(upper_i + 2, len(path)):
        if t.z[path[i]] - low_z < 0.2 * span:
            foot_i = i
            break
    if foot_i is None:
        foot_i = len(path) - 1
    if foot_i - upper_i < 2:   # no room for a knee
        return None
    hip, ankle = g.heads[path[upper_i]], g.heads[path[foot_i]]
    mid = 0.5 * (np.dot(hip, up) + np.dot(ankle, up))
    knee_i = min(range(upper_i + 1, foot_i),
                 key=lambda i: abs(t.z[path[i]] - mid) / span + 0.1 * helper_penalty(g.names[path[i]]))
    # upper leg among the bones between its first candidate and the knee: the one a thigh's length above it
    thigh = np.linalg.norm(g.heads[path[knee_i]] - ankle)
    upper_i = min(range(upper_i, knee_i),
                  key=lambda i: abs(np.linalg.norm(g.heads[path[knee_i]] - g.heads[path[i]]) - thigh) / thigh
                  + 0.1 * helper_penalty(g.names[path[i]]))
    toes = path[foot_i + 1] if foot_i + 1 < len(path) else None
    return path[upper_i], path[knee_i], path[foot_i], toes


# ------------------------------------------------------------------ spine
def _hips_and_spine(t: _Tree, branch, legs):
    """(hips bone, spine path from the hips' rising child to the top) or None."""
    H = t.height
    below = {b for p in legs for b in p}
    x, came_from = branch, None
    chain = [branch] + t.ancestors(branch)
    for x in chain:
        best = None
        for c in t.children[x]:
            if c in below or c == came_from or (came_from is not None and c in t.subtree(came_from)):
                continue
            rise = t.high[c] - t.z[x]
            if rise >= 0.2 * H and (best is None or t.high[c] > t.high[best]):
                best = c
        if best is not None:
            path = t.follow(best, lambda k: (round(t.high[k] / (0.02 * H)), t.depth[k], t.name_rank(k)))
            return x, path
        came_from = x
    return None


# ------------------------------------------------------------------ arms
def _arm_paths(t: _Tree, hips, spine, left):
    """(path_left, path_right) of the two chains off the spine reaching furthest sideways, or None."""
    g = t.g
    on_spine = set(spine)
    origin = g.heads[hips]

    def lateral(b):
        pts = np.concatenate([g.heads[t.subtree(b)], g.tails[[b]]])
        return (pts - origin) @ left

    sides = {1: [], -1: []}
    for s in spine:
        for c in t.children[s]:
            if c in on_spine or t.depth[c] < 3:
                continue
            lat = lateral(c)
            for sign in (1, -1):
                reach = float(np.max(sign * lat))
                if reach > 0.1 * t.height:
                    def key(k, sign=sign):
                        return (round(float(np.max(sign * lateral(k))) / (0.02 * t.height)), t.depth[k],
                                t.name_rank(k))
                    sides[sign].append((reach, s, t.follow(c, key)))
    if not sides[1] or not sides[-1]:
        return None
    best = None
    for r1, s1, p1 in sides[1]:
        for r2, s2, p2 in sides[-1]:
            if p1[0] == p2[0]:
                continue
            score = (r1 + r2) / t.height - 3.0 * abs(r1 - r2) / t.height - 0.5 * abs(t.z[s1] - t.z[s2]) / t.height
            if best is None or score > best[0]:
                best = (score, p1, p2)
    return None if best is None else (best[1], best[2])


def _segment_arm(t: _Tree, path):
    """Arm path -> (shoulder or None, upper, lower, hand) bone indices."""
    g = t.g
    if len(path) < 3:
        return None
    pts = np.array([g.heads[b] for b in path] + [g.tails[path[-1]]])
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    total = max(along[-1], 1e-9)
    # hand: the first bone from which two or more chains (fingers) branch, else by its place along the arm
    hand_i = None
    for i in range(2, len(path)):
        if sum(t.depth[c] >= 2 for c in t.children[path[i]]) >= 2:
            hand_i = i
            break
    if hand_i is None:
        hand_i = min(range(2, len(path)),
                     key=lambda i: abs(along[i] / total - 0.8) + 0.1 * helper_penalty(g.names[path[i]]))
    wrist = pts[hand_i]
    best = None
    for e in range(1, hand_i):
        forearm = np.linalg.norm(wrist - pts[e])
        for s in range(0, e):
            ratio = np.linalg.norm(pts[e] - pts[s]) / max(forearm, 1e-9)
            score = abs(np.log(ratio / 1.1)) + 0.3 * (helper_penalty(g.names[path[e]]) +
                                                      helper_penalty(g.names[path[s]]))
            if best is None or score < best[0]:
                best = (score, s, e)
    _, upper_i, lower_i = best
    shoulder = path[upper_i - 1] if upper_i >= 1 else None
    return shoulder, path[upper_i], path[lower_i], path[hand_i]


def _pick_head(t: _Tree, hips, chest_i, spine, arm_height):
    """Index in ``spine`` of the head bone: the bone above the chest nearest the head's usual height."""
    g = t.g
    torso = max(arm_height - t.z[hips], 1e-9)
    target = t.z[hips] + 1.3 * torso
    cands = range(chest_i + 1, len(spine)) if chest_i + 1 < len(spine) else range(chest_i, len(spine))
    return min(cands, key=lambda i: abs(t.z[spine[i]] - target) / torso + 0.1 * helper_penalty(g.names[spine[i]]))


# ------------------------------------------------------------------ the whole body
def detect_structure(geometry: RigGeometry) -> StructureMatch:
    """Map the canonical joints onto a humanoid found by structure (see module docstring)."""
    t = _Tree(geometry)
    g = geometry
    empty = StructureMatch({n: None for n in SKELETON.names}, {}, ("no two symmetric leg chains found",))
    found = _leg_paths(t) if len(g.names) >= 8 else None
    if found is None:
        return empty
    branch, path_a, path_b, leg_margin = found
    legs = [_segment_leg(t, p) for p in (path_a, path_b)]
    if None in legs:
        return empty
    notes = []
    conf = 1.0 if leg_margin > 0.1 else 0.6
    if conf < 1:
        notes.append("another pair of chains looks almost as much like legs")
    # facing from the toes (or the feet's own direction)
    fwd = np.zeros(3)
    for _upper, _lower, foot, toes in legs:
        tip = g.heads[toes] if toes is not None else g.tails[foot]
        fwd += _horizontal(tip - g.heads[foot], g.up)
    facing_conf = 1.0
    if np.linalg.norm(fwd) < 1e-6 * t.height:
        fwd = _horizontal(np.cross(g.up, g.heads[legs[0][0]] - g.heads[legs[1][0]]), g.up)
        facing_conf = 0.3
        notes.append("the feet do not point anywhere: left and right are a guess")
    fwd /= np.linalg.norm(fwd) + 1e-12
    left = np.cross(g.up, fwd)
    spine_found = _hips_and_spine(t, branch, [path_a, path_b])
    if spine_found is None:
        return empty
    hips, spine = spine_found
    origin = g.heads[hips]
    side_of = lambda b: np.dot(g.heads[b] - origin, left)   # noqa: E731
    if side_of(legs[0][0]) < side_of(legs[1][0]):
        legs = legs[::-1]
    bones: dict[str, str | None] = {n: None for n in SKELETON.names}
    confidence: dict[str, float] = {}

    def put(joint, b, c=1.0):
        if b is not None:
            bones[joint] = g.names[b]
            confidence[joint] = float(c)

    put("Hips", hips, conf)
    for side, (upper, lower, foot, toes) in zip("LR", legs, strict=False):
        side_conf = conf * facing_conf
        put(f"UpperLeg_{side}", upper, side_conf)
        put(f"LowerLeg_{side}", lower, side_conf)
        put(f"Foot_{side}", foot, side_conf)
        put(f"Toes_{side}", toes, side_conf)
    arms = _arm_paths(t, hips, spine, left)
    chest_i = 0
    if arms is not None:
        arm_joints = [_segment_arm(t, p) for p in arms]
        branch_idx = [spine.index(t.g.parents[p[0]]) for p in arms]
        chest_i = min(branch_idx)
        arm_height = float(np.mean([t.z[p[0]] for p in arms]))
        for side, seg in zip("LR", arm_joints, strict=False):
            if seg is None:
                continue
            shoulder, upper, lower, hand = seg
            put(f"Shoulder_{side}", shoulder, facing_conf)
            put(f"UpperArm_{side}", upper, facing_conf)
            put(f"LowerArm_{side}", lower, facing_conf)
            put(f"Hand_{side}", hand, facing_conf)
    else:
        notes.append("no arms found")
        arm_height = t.z[hips] + 0.35 * t.height
    put("Spine", spine[0])
    if chest_i > 0:
        put("Chest", spine[chest_i])
    head_i = _pick_head(t, hips, chest_i, spine, arm_height)
    put("Head", spine[head_i])
    if head_i > chest_i + 1:
        put("Neck", spine[chest_i + 1])
    _check_names(bones, confidence, notes)
    _check_symmetry(g, bones, confidence, notes)
    return StructureMatch(bones, confidence, tuple(notes))


_SIDE_WORDS = {"l": "L", "left": "L", "r": "R", "right": "R"}
_DAZ_SIDE = re.compile(r"^([lr])[A-Z]")


def name_side(name: str) -> str | None:
    """"L" / "R" where a bone's name spells a side (a separate l/r/left/right word, ``lThigh``, 左/右)."""
    for ch, side in (("左", "L"), ("右", "R")):
        if ch in name:
            return side
    m = _DAZ_SIDE.match(name)
    if m:
        return m.group(1).upper()
    words = re.split(r"[\s._\-:|]+", name)
    words += [w for part in words for w in re.findall(r"Left|Right", part)]
    sides = {_SIDE_WORDS[w.lower()] for w in words if w.lower() in _SIDE_WORDS}
    return sides.pop() if len(sides) == 1 else None


def _check_names(bones, confidence, notes) -> None:
    """Lower the confidence where a bone's name says the other side."""
    for joint, bone in bones.items():
        if bone is None:
            continue
        if joint.endswith(("_L", "_R")):
            side = name_side(bone)
            if side is not None and side != joint[-1]:
                confidence[joint] = min(confidence[joint], 0.4)
                notes.append(f"{joint}: the name '{bone}' says the other side")


def _check_symmetry(g, bones, confidence, notes) -> None:
    """Left and right limb lengths should match: lower both sides' confidence where they do not."""
    idx = {n: i for i, n in enumerate(g.names)}
    for chain in (("UpperLeg", "LowerLeg", "Foot"), ("UpperArm", "LowerArm", "Hand")):
        lens = []
        for s in "LR":
            names = [bones[f"{c}_{s}"] for c in chain]
            if None in names:
                break
            p = g.heads[[idx[n] for n in names]]
            lens.append(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())
        if len(lens) == 2 and abs(np.log(lens[0] / max(lens[1], 1e-12))) > 0.1:
            notes.append(f"left and right {chain[0]} chains differ in length")
            for s in "LR":
                for c in chain:
                    confidence[f"{c}_{s}"] = min(confidence[f"{c}_{s}"], 0.5)
