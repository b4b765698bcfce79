"""Finding a human skeleton's roles when no role-table entry matches: joint names, then topology.

The role table (:mod:`.skeletons`) stays the source of truth and a user's ``--skeletons`` file the
override; this module is the fallback for everything else.

1. **Names.** Each joint name is tokenised (namespace, separators, camelCase, digits) into a side
   (``Left``/``L``/``l_``/``_l``/``.L``/``Bip01 L``/``lfemur``...) and a bone word (``upleg``,
   ``thigh``, ``forearm``...). Bone words map to roles through :data:`BONE_WORDS`. Twist, IK,
   helper and end bones never match because their bone word is not exactly a synonym.
2. **Topology confirms** the named joints: per side a hip above a knee above an ankle, a shoulder
   above an elbow above a wrist (the nearest named candidates along the chain, so ``LeftShoulder``
   as a clavicle loses to ``LeftArm`` right above the elbow); the root is the hips' common
   ancestor; the spine runs from it to the shoulders' common ancestor and must point away from the
   legs.
3. **Topology alone** when names say too little: two mirrored limb chains of three or more bones
   hang from the root (legs) and two from a joint up the spine (arms); in each chain the two
   longest consecutive bones are the limb. Left and right come from names when any joint of the
   chain has a side, else from geometry: the toes point forward, and left = up x forward.

Everything works on the rest pose (joint OFFSETs), never on the motion.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import MocapError

#: Bone word -> the joint role it names (for a joint carrying a side). The word is the joint's
#: name with side marker, namespace, digits and rig prefixes removed, letters only, lower case.
BONE_WORDS = {
    "hip": ("hip", "thigh", "upleg", "upperleg", "femur"),
    "knee": ("knee", "shin", "calf", "leg", "lowleg", "lowerleg", "tibia"),
    "ankle": ("ankle", "foot"),
    "shoulder": ("shoulder", "upperarm", "uparm", "humerus", "arm", "shldr"),
    "elbow": ("elbow", "forearm", "lowerarm", "lowarm", "radius", "ulna"),
    "wrist": ("wrist", "hand"),
}
_WORD_ROLE = {word: role for role, words in BONE_WORDS.items() for word in words}
#: Rig prefixes that carry no meaning (Character Creator ``CC_Base_``, Biped ``Bip01``, Blender
#: ``DEF-``/``ORG-``/``MCH-``, common ``jnt``/``bn`` tags).
_NOISE = {"cc", "base", "bip", "def", "org", "mch", "jnt", "bn", "bone", "mixamorig", "valvebiped"}
_SIDES = {"l": 1, "left": 1, "r": -1, "right": -1}
_CAMEL = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")
_SMPL_PREFIX = re.compile(r"^[mf]_avg_", re.IGNORECASE)
#: a spine joint counts as the top of the lower back once it is this far (in leg lengths) above the root
SPINE_STEP = 0.05
#: limb start joints closer together than this fraction of the next joints' spacing sit on the midline
MIDLINE = 0.25


@dataclass(frozen=True)
class NameParts:
    """A joint name split into its side (-1 right, 0 none, +1 left) and bone word."""

    side: int
    word: str
    side_token: str = ""


def parse_name(name: str) -> NameParts:
    """Tokenise one joint name (see the module docstring).

    ``"Bip01 L UpperArm"`` -> (+1, ``"upperarm"``); ``"thigh.L"`` -> (+1, ``"thigh"``);
    ``"CC_Base_R_Calf"`` -> (-1, ``"calf"``); ``"lfemur"`` -> (+1, ``"femur"``);
    ``"L5"`` (an Xsens vertebra) -> (0, ``""``): a letter glued to digits is no side.
    """
    name = _SMPL_PREFIX.sub("", name.rsplit(":", 1)[-1].strip())
    words: list[str] = []
    side, side_token = 0, ""
    for part in re.split(r"[^A-Za-z0-9]+", name):
        if not part:
            continue
        low = part.lower()
        if low in _SIDES and not side:
            side, side_token = _SIDES[low], part
            continue
        tokens = _CAMEL.findall(part)
        if not side and len(tokens) > 1 and tokens[0].lower() in _SIDES and tokens[1].isalpha():
            side, side_token = _SIDES[tokens[0].lower()], tokens[0]
            tokens = tokens[1:]
        elif not side and len(tokens) == 1 and low[:1] in "lr":
            # glued lower-case prefix: "lfemur", "rthigh", "lefthand"
            for prefix in ("left", "right", "l", "r"):
                if low.startswith(prefix) and low[len(prefix):] in _WORD_ROLE:
                    side, side_token, tokens = _SIDES[prefix], part[:len(prefix)], [low[len(prefix):]]
                    break
        words.extend(t.lower() for t in tokens if t.isalpha() and t.lower() not in _NOISE)
    return NameParts(side, "".join(words), side_token)


@dataclass
class Detection:
    """What detection found: role -> joint index, and role -> why (for ``mocapsphere skeleton``)."""

    joints: dict[str, int] = field(default_factory=dict)
    reasons: dict[str, str] = field(default_factory=dict)
    method: str = ""


def rest_positions(parents: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """``(joints, 3)`` rest-pose positions: OFFSETs summed down the tree (parents come first)."""
    pos = np.zeros((len(parents), 3))
    for j, p in enumerate(parents):
        pos[j] = offsets[j] + (pos[p] if p >= 0 else 0.0)
    return pos


class _Tree:
    def __init__(self, parents: np.ndarray):
        self.reach: np.ndarray | None = None  # see _reach
        self.parents = [int(p) for p in parents]
        self.children: list[list[int]] = [[] for _ in self.parents]
        self.depth = [0] * len(self.parents)
        for j, p in enumerate(self.parents):
            if p >= 0:
                self.children[p].append(j)
                self.depth[j] = self.depth[p] + 1

    def ancestors(self, j: int) -> list[int]:
        """``j``'s strict ancestors, nearest first."""
        out = []
        j = self.parents[j]
        while j >= 0:
            out.append(j)
            j = self.parents[j]
        return out

    def descendants(self, j: int) -> list[int]:
        """``j``'s strict descendants, nearest (breadth first) first."""
        out, frontier = [], list(self.children[j])
        while frontier:
            out.extend(frontier)
            frontier = [c for f in frontier for c in self.children[f]]
        return out

    def lca(self, a: int, b: int) -> int:
        chain = [a, *self.ancestors(a)]
        seen = set(chain)
        for j in [b, *self.ancestors(b)]:
            if j in seen:
                return j
        return -1

    def path(self, a: int, b: int) -> list[int]:
        """Joints from ``a`` to ``b`` through their common ancestor (both ends included)."""
        top = self.lca(a, b)
        up = [a, *self.ancestors(a)]
        down = [b, *self.ancestors(b)]
        return up[:up.index(top) + 1] + list(reversed(down[:down.index(top)]))


def detect_human(names: Sequence[str], parents: np.ndarray, offsets: np.ndarray | None = None, *,
                 path: str | None = None, pose: np.ndarray | None = None) -> Detection:
    """Roles of a human skeleton from names confirmed by topology, else from topology alone.

    Args:
        names: ``(joints,)`` joint names.
        parents: ``(joints,)`` parent indices, -1 for roots, parents first.
        offsets: ``(joints, 3)`` rest OFFSETs (geometry: spine top, left/right without names);
            ``None`` allows names only.
        pose: ``(joints, 3)`` world positions of one real frame, tried by topology when the rest
            pose fails (rigs whose OFFSETs lie along each joint's own axis, such as Bandai Namco's,
            only look human once their rotations are applied).
    Raises:
        MocapError: ``"not a human skeleton: ..."`` naming what was missing.
    """
    parents = np.asarray(parents)
    tree = _Tree(parents)
    rest = rest_positions(parents, np.asarray(offsets, float)) if offsets is not None else None
    parts = [parse_name(n) for n in names]
    by_names, missing = _from_names(tree, names, parts)
    problems = []
    if by_names is not None:
        try:
            return _finish(tree, names, rest, by_names, "names", path)
        except _NotHuman as exc:
            problems.append(f"named limbs found but {exc}")
    else:
        problems.append(f"names give no {', '.join(missing)}")
    if rest is None:
        raise MocapError(f"not a human skeleton: {'; '.join(problems)}", path)
    for label, geometry in (("rest pose", rest), ("first frame", pose)):
        if geometry is None:
            continue
        tree.reach = None  # reach depends on the geometry
        try:
            by_tree = _from_topology(tree, names, parts, np.asarray(geometry, float), geometry is pose)
            return _finish(tree, names, np.asarray(geometry, float), by_tree, "topology", path)
        except _NotHuman as exc:
            problems.append(f"{label}: {exc}" if pose is not None else str(exc))
    raise MocapError(f"not a human skeleton: {'; '.join(problems)}", path)


class _NotHuman(Exception):
    pass


def _from_names(tree: _Tree, names, parts) -> tuple[Detection | None, list[str]]:
    """Limb roles from bone words and sides, each chain confirmed along the tree."""
    cands: dict[tuple[str, int], list[int]] = {}
    for j, p in enumerate(parts):
        role = _WORD_ROLE.get(p.word)
        if role and p.side:
            cands.setdefault((role, p.side), []).append(j)
    det, missing = Detection(method="names"), []
    for side, side_name in ((1, "left"), (-1, "right")):
        for top, mid, end in (("hip", "knee", "ankle"), ("shoulder", "elbow", "wrist")):
            found = None
            for m in cands.get((mid, side), []):
                above = [a for a in tree.ancestors(m) if a in cands.get((top, side), [])]
                below = [d for d in tree.descendants(m) if d in cands.get((end, side), [])]
                if above and below:
                    found = (above[0], m, below[0])
                    break
            if found is None:
                missing.append(f"{side_name} {top}-{mid}-{end} chain")
                continue
            for role, j in zip((top, mid, end), found):
                det.joints[f"{role}_{side_name}"] = j
                p = parts[j]
                det.reasons[f"{role}_{side_name}"] = (f"name: side {p.side_token!r}, bone {p.word!r}"
                                                      + (", nearest above the " + mid if role == top else
                                                         ", nearest below the " + mid if role == end else ""))
    return (det if not missing else None), missing


def _finish(tree: _Tree, names, rest, det: Detection, method: str, path) -> Detection:
    """Root and spine top from topology, then the human checks (distinct chains, spine up)."""
    j = det.joints
    limbs = [j[f"{r}_{s}"] for r in ("hip", "knee", "ankle", "shoulder", "elbow", "wrist")
             for s in ("left", "right")]
    if len(set(limbs)) != len(limbs):
        raise _NotHuman("one joint plays two limb roles")
    root = tree.lca(j["hip_left"], j["hip_right"])
    chest = tree.lca(j["shoulder_left"], j["shoulder_right"])
    if root < 0 or chest < 0:
        raise _NotHuman("the limbs are not in one tree")
    if root in (j["hip_left"], j["hip_right"]) or chest in (j["shoulder_left"], j["shoulder_right"]):
        raise _NotHuman("one leg (or arm) hangs from the other")
    limb_set = set(limbs)
    spine = tree.path(root, chest)
    if limb_set & set(spine):
        raise _NotHuman("the arms hang from a leg (or the legs from an arm)")
    det.joints["root"] = root
    det.reasons["root"] = "topology: common ancestor of the two hips"
    top, why = spine[min(1, len(spine) - 1)], "topology: next joint up the spine"
    if rest is not None:
        leg = np.linalg.norm(rest[j["hip_left"]] - rest[j["knee_left"]]) + \
            np.linalg.norm(rest[j["knee_left"]] - rest[j["ankle_left"]])
        if leg <= 1e-9:
            raise _NotHuman("the legs have zero length in the rest pose")
        up = rest[chest] - rest[root]
        down = (rest[j["ankle_left"]] + rest[j["ankle_right"]]) / 2 - rest[root]
        cos = float(up @ down / max(np.linalg.norm(up) * np.linalg.norm(down), 1e-12))
        if np.linalg.norm(up) < SPINE_STEP * leg or cos > -0.5:
            raise _NotHuman(f"the spine does not rise opposite the legs (angle "
                            f"{np.degrees(np.arccos(np.clip(cos, -1, 1))):.0f} deg, a human's is near 180)")
        for k in spine[1:]:
            height = float(np.linalg.norm(rest[k] - rest[root]))
            if height >= SPINE_STEP * leg:
                top, why = k, f"topology: first joint up the spine {height / leg:.2f} leg lengths above the root"
                break
    det.joints["spine_top"] = top
    det.reasons["spine_top"] = why
    det.method = method
    return det


def _segments(rest: np.ndarray, chain: list[int]) -> list[float]:
    return [float(np.linalg.norm(rest[b] - rest[a])) for a, b in zip(chain, chain[1:])]


def _main_chain(tree: _Tree, rest: np.ndarray, start: int) -> list[int]:
    """From ``start`` down, always to the child whose subtree reaches farthest (rest distance)."""
    reach = _reach(tree, rest)
    chain = [start]
    while tree.children[chain[-1]]:
        j = chain[-1]
        chain.append(max(tree.children[j], key=lambda c: reach[c] + np.linalg.norm(rest[c] - rest[j])))
    return chain


def _reach(tree: _Tree, rest: np.ndarray) -> np.ndarray:
    """``(joints,)`` longest rest-pose path from each joint down to a leaf, computed once per tree
    (children come after parents, so one backward pass)."""
    if getattr(tree, "reach", None) is None:
        bone = np.linalg.norm(rest - rest[np.maximum(tree.parents, 0)], axis=1)
        reach = np.zeros(len(tree.parents))
        for j in range(len(tree.parents) - 1, 0, -1):
            p = tree.parents[j]
            if p >= 0:
                reach[p] = max(reach[p], reach[j] + bone[j])
        tree.reach = reach
    assert tree.reach is not None  # set just above when it was not
    return tree.reach


def _limbs_of(rest: np.ndarray, ca: list[int], cb: list[int]):
    """The limbs (three joints each) of two mirrored chains: the two consecutive bones with the
    largest sum whose start joints are not on the midline (at least :data:`MIDLINE` times as far
    apart as the next joints). That skips clavicles starting at the chest and cgspeed's
    ``LHipJoint`` at the root, and takes the thigh and shin over the shin and foot. Zero-length
    bones are skipped.
    Returns ``(limb_a, limb_b)`` or ``None``."""
    n = min(len(ca), len(cb))
    keep = [0] + [k for k in range(1, n) if np.linalg.norm(rest[ca[k]] - rest[ca[k - 1]]) > 1e-9]
    ja, jb = [ca[k] for k in keep], [cb[k] for k in keep]
    if len(ja) < 3:
        return None
    seg = _segments(rest, ja)
    width = np.linalg.norm(rest[ja] - rest[jb], axis=1)
    starts = [i for i in range(len(ja) - 2) if width[i] >= MIDLINE * width[i + 1] and width[i] > 0]
    if not starts:
        return None
    best = max(starts, key=lambda i: seg[i] + seg[i + 1])
    return tuple(ja[best:best + 3]), tuple(jb[best:best + 3])


def rest_offsets(offsets: np.ndarray, channels, first_frame: np.ndarray) -> np.ndarray:
    """``(joints, 3)`` rest-pose bone vectors: OFFSETs, with the components that carry a position
    channel taken from the first frame (files such as Bandai Namco's put every bone's length in
    position channels, and their OFFSETs need not be the bones)."""
    out = np.array(offsets, dtype=float)
    col = 0
    for j, chans in enumerate(channels):
        for name in chans:
            if name.endswith("position") and j > 0:
                out[j, "XYZ".index(name[0])] = first_frame[col]
            col += 1
    return out


def _mirror_pairs(tree: _Tree, rest: np.ndarray, posed: bool = False) -> list[tuple[int, int, int]]:
    """(attachment, child a, child b): sibling subtrees whose limbs (:func:`_limbs_of` on their main
    chains) have the same bone lengths within 15 %, sit apart, and mirror each other.

    ``posed`` (a real frame, where the limbs need not mirror each other): bone lengths within 5 %
    instead, and only the limbs' first joints must sit symmetrically about the attachment.
    """
    pairs = []
    for node, kids in enumerate(tree.children):
        chains = {c: _main_chain(tree, rest, c) for c in kids}
        for i, a in enumerate(kids):
            for b in kids[i + 1:]:
                limbs = _limbs_of(rest, chains[a], chains[b])
                if limbs is None:
                    continue
                la, lb = limbs
                sa, sb = _segments(rest, list(la)), _segments(rest, list(lb))
                if not all(abs(x - y) <= (0.05 if posed else 0.15) * max(x, y) for x, y in zip(sa, sb)):
                    continue
                across = rest[la[0]] - rest[lb[0]]
                width = float(np.linalg.norm(across))
                if width <= 0.1 * sum(sa):
                    continue
                # bilateral symmetry: a's joints mirrored across the plane between the two chains
                # land on b's (a random tree of similar bone lengths does not do that)
                normal, middle = across / width, (rest[la[0]] + rest[lb[0]]) / 2
                if posed:
                    if np.linalg.norm(middle - rest[node]) <= 0.5 * sum(sa):
                        pairs.append((node, a, b))
                    continue
                pa = rest[list(la)]
                mirrored = pa - 2 * ((pa - middle) @ normal)[:, None] * normal
                if np.linalg.norm(mirrored - rest[list(lb)], axis=1).max() > 0.15 * sum(sa):
                    continue
                pairs.append((node, a, b))
    return pairs


def _from_topology(tree: _Tree, names, parts, rest: np.ndarray, posed: bool = False) -> Detection:
    pairs = _mirror_pairs(tree, rest, posed)
    if len(pairs) < 2:
        raise _NotHuman(f"topology finds {len(pairs)} pair(s) of mirrored limb chains of three or "
                        "more bones, a human has two (legs and arms)")
    pairs.sort(key=lambda p: tree.depth[p[0]])
    legs = pairs[0]
    leg_joints = {d for c in legs[1:] for d in [c, *tree.descendants(c)]}
    arms = next((p for p in pairs[1:] if p[0] not in leg_joints and p[0] != legs[0]), None)
    if arms is None:
        raise _NotHuman("topology finds legs but no second pair of limbs up the spine")
    det = Detection(method="topology")
    chains = {}
    for kind, (roles, (node, a, b)) in {"leg": (("hip", "knee", "ankle"), legs),
                                        "arm": (("shoulder", "elbow", "wrist"), arms)}.items():
        la, lb = _limbs_of(rest, _main_chain(tree, rest, a), _main_chain(tree, rest, b))
        chains[kind] = (roles, a, b, la, lb)
    # Sides: names of any joint in a chain's subtree, else geometry.
    sides = {}
    for kind, (roles, a, b, la, lb) in chains.items():
        votes = [sum(parts[j].side for j in [c, *tree.descendants(c)]) for c in (a, b)]
        if votes[0] * votes[1] < 0:
            sides[kind] = (1 if votes[0] > 0 else -1, "names of the chain's joints")
    if len(sides) < 2:
        left = _left_axis(tree, rest, chains)
        if left is None:
            raise _NotHuman("left and right cannot be told apart: no side in the names and no toe "
                            "joints to show which way the body faces")
        for kind, (roles, a, b, la, lb) in chains.items():
            if kind not in sides:
                ahead = float((rest[la[0]] - rest[lb[0]]) @ left)
                sides[kind] = (1 if ahead > 0 else -1, "geometry (the toes point forward; left = up x forward)")
    for kind, (roles, a, b, la, lb) in chains.items():
        sign, why = sides[kind]
        left_limb, right_limb = (la, lb) if sign > 0 else (lb, la)
        for side_name, limb in (("left", left_limb), ("right", right_limb)):
            for role, j in zip(roles, limb):
                det.joints[f"{role}_{side_name}"] = j
                det.reasons[f"{role}_{side_name}"] = (f"topology: {role} of a mirrored {kind} chain "
                                                      f"(its two long bones); side from {why}")
    return det


def _left_axis(tree: _Tree, rest: np.ndarray, chains) -> np.ndarray | None:
    """The body's left direction in the rest pose: up x forward, forward = ankle -> toes."""
    roles, a, b, la, lb = chains["leg"]
    root = tree.lca(la[0], lb[0])
    arms = chains["arm"]
    chest = tree.lca(arms[3][0], arms[4][0])
    up = rest[chest] - rest[root]
    toes = [rest[tree.descendants(ankle)].mean(axis=0) - rest[ankle]
            for ankle in (la[2], lb[2]) if tree.descendants(ankle)]
    if not toes or np.linalg.norm(up) < 1e-9:
        return None
    forward = np.mean(toes, axis=0)
    forward = forward - up * (forward @ up) / (up @ up)
    if np.linalg.norm(forward) < 1e-9:
        return None
    return np.cross(up, forward)
