"""The joint-role table: which joints of a skeleton play root, spine, hip and limb roles.

This is the one place that knows joint names. Each entry names, for one skeleton dialect, the
joints that build the paper's body frame and its eight limb vectors. Users extend it with a JSON
or TOML file of the same shape (see :func:`load_role_table`).

Roles use bone *ends*, not the joints the paper names: in the CMU cgspeed files ``LowerBack``,
``LHipJoint`` and ``RHipJoint`` have zero OFFSETs, so "root to LowerBack" and "right hip to left
hip" taken literally are zero vectors. The up axis runs from the root to the top of the
lower-back bone (``Spine``), the hip axis between the upper-leg joints.
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import MocapError
from .safe_io import parse_json, read_text  # one reader: no FIFO hang, size cap, depth limit

#: Order of the eight limb vectors in the 24-D feature (3 values each).
LIMB_ORDER = (
    "upper_leg_left", "upper_leg_right", "lower_leg_left", "lower_leg_right",
    "upper_arm_left", "upper_arm_right", "lower_arm_left", "lower_arm_right",
)
#: Joint roles: root (origin), spine_top (end of the up axis), hips (hip axis), and the limb joints.
JOINT_ROLES = (
    "root", "spine_top", "hip_left", "hip_right", "knee_left", "knee_right", "ankle_left",
    "ankle_right", "shoulder_left", "shoulder_right", "elbow_left", "elbow_right",
    "wrist_left", "wrist_right",
)
#: Each limb vector runs from one role to another.
LIMB_ROLES = {
    "upper_leg_left": ("hip_left", "knee_left"), "upper_leg_right": ("hip_right", "knee_right"),
    "lower_leg_left": ("knee_left", "ankle_left"), "lower_leg_right": ("knee_right", "ankle_right"),
    "upper_arm_left": ("shoulder_left", "elbow_left"), "upper_arm_right": ("shoulder_right", "elbow_right"),
    "lower_arm_left": ("elbow_left", "wrist_left"), "lower_arm_right": ("elbow_right", "wrist_right"),
}


@dataclass(frozen=True)
class SkeletonKind:
    """One row of the role table.

    Attributes:
        name: identifier stored in indexes (``"cmu_cgspeed_mb"``).
        roles: role -> joint name, for every role in :data:`JOINT_ROLES`.
        signature: further joint names that must be present for detection (to tell apart
            dialects that share role names).
        synthetic_first_frame: frame 0 is a T-pose added by a converter, not captured motion.
        description: where the dialect comes from.
    """

    name: str
    roles: Mapping[str, str]
    signature: tuple[str, ...] = ()
    synthetic_first_frame: bool = False
    description: str = ""

    def required_names(self) -> set[str]:
        return {normalise_name(n) for n in (*self.roles.values(), *self.signature)}


def _kind(name, description, root, spine_top, hips, knees, ankles, shoulders, elbows, wrists,
          signature=(), synthetic_first_frame=False) -> SkeletonKind:
    pairs = {"hip": hips, "knee": knees, "ankle": ankles, "shoulder": shoulders,
             "elbow": elbows, "wrist": wrists}
    roles = {"root": root, "spine_top": spine_top}
    for role, (left, right) in pairs.items():
        roles[f"{role}_left"], roles[f"{role}_right"] = left, right
    return SkeletonKind(name, roles, tuple(signature), synthetic_first_frame, description)


#: Built-in dialects, most specific first (detection takes the first whose names all occur).
BUILTIN_KINDS: tuple[SkeletonKind, ...] = (
    _kind("cmu_cgspeed_mb", "CMU, cgspeed 2010 'MotionBuilder-friendly' BVH (frame 0 is a T-pose)",
          "Hips", "Spine", ("LeftUpLeg", "RightUpLeg"), ("LeftLeg", "RightLeg"),
          ("LeftFoot", "RightFoot"), ("LeftArm", "RightArm"), ("LeftForeArm", "RightForeArm"),
          ("LeftHand", "RightHand"), signature=("LHipJoint", "RHipJoint", "LowerBack"),
          synthetic_first_frame=True),
    _kind("bandai_namco", "Bandai Namco Research Motiondataset (joint_Root on the floor, Hips pelvis)",
          "Hips", "Spine", ("UpperLeg_L", "UpperLeg_R"), ("LowerLeg_L", "LowerLeg_R"),
          ("Foot_L", "Foot_R"), ("UpperArm_L", "UpperArm_R"), ("LowerArm_L", "LowerArm_R"),
          ("Hand_L", "Hand_R")),
    _kind("cmu_cgspeed_daz", "CMU, cgspeed 'Daz-friendly' BVH (abdomen sits on the hip)",
          "hip", "chest", ("lThigh", "rThigh"), ("lShin", "rShin"), ("lFoot", "rFoot"),
          ("lShldr", "rShldr"), ("lForeArm", "rForeArm"), ("lHand", "rHand"),
          signature=("abdomen",)),
    _kind("cmu_amc2bvh", "CMU ASF bone names as written by amc2bvh (often claims 30 fps: override it)",
          "hip", "upperback", ("lfemur", "rfemur"), ("ltibia", "rtibia"), ("lfoot", "rfoot"),
          ("lhumerus", "rhumerus"), ("lradius", "rradius"), ("lwrist", "rwrist"),
          signature=("lowerback",)),
    _kind("cmu_asf", "CMU ASF/AMC, the database's native format (bones named as in the ASF)",
          "root", "upperback", ("lfemur", "rfemur"), ("ltibia", "rtibia"), ("lfoot", "rfoot"),
          ("lhumerus", "rhumerus"), ("lradius", "rradius"), ("lwrist", "rwrist"),
          signature=("lowerback", "lhipjoint")),
    _kind("mixamo", "Mixamo / generic humanoid names (any 'prefix:' namespace is ignored)",
          "Hips", "Spine", ("LeftUpLeg", "RightUpLeg"), ("LeftLeg", "RightLeg"),
          ("LeftFoot", "RightFoot"), ("LeftArm", "RightArm"), ("LeftForeArm", "RightForeArm"),
          ("LeftHand", "RightHand")),
)


@dataclass(frozen=True)
class SkeletonRoles:
    """Role joints resolved to indices in one file's hierarchy.

    Attributes:
        kind: the table entry's name.
        joints: role -> joint index.
        limbs: ``(8, 2)`` int64 (start, end) joint index of each limb vector, in :data:`LIMB_ORDER`.
        side: ``(joints,)`` int8 per joint: -1 right, 0 centre, +1 left.
        synthetic_first_frame: frame 0 is a converter's T-pose.
        reasons: role -> why that joint was chosen (table entry, name, topology), for
            ``mocapsphere skeleton``.
    """

    kind: str
    joints: Mapping[str, int]
    limbs: np.ndarray
    side: np.ndarray
    synthetic_first_frame: bool = False
    reasons: Mapping[str, str] | None = None

    @property
    def root(self) -> int:
        return self.joints["root"]

    @property
    def spine_top(self) -> int:
        return self.joints["spine_top"]

    @property
    def hip_left(self) -> int:
        return self.joints["hip_left"]

    @property
    def hip_right(self) -> int:
        return self.joints["hip_right"]

    def feature_joints(self) -> list[int]:
        """Joints whose positions the body frame and the limb vectors need (sorted, unique)."""
        return sorted(set(self.joints.values()))

    def subset(self, joints: list[int]) -> "SkeletonRoles":
        """The same roles indexed into an array holding only ``joints`` (in that order), for
        positions computed for a joint subset such as :meth:`feature_joints`."""
        slot = {j: i for i, j in enumerate(joints)}
        return SkeletonRoles(self.kind, {r: slot[j] for r, j in self.joints.items()},
                             np.vectorize(slot.__getitem__)(self.limbs), self.side[joints],
                             self.synthetic_first_frame, self.reasons)


def normalise_name(name: str) -> str:
    """Joint-name key for matching: namespace prefix (``mixamorig:``) dropped, case folded."""
    return name.rsplit(":", 1)[-1].strip().casefold()


def load_role_table(path: str | Path) -> tuple[SkeletonKind, ...]:
    """Read user skeleton kinds from JSON or TOML.

    Shape (JSON shown; TOML the same as tables)::

        {"skeletons": {"my_rig": {"root": "pelvis", "spine_top": "spine_02",
            "hip_left": "thigh_l", "hip_right": "thigh_r", "knee_left": "calf_l", ...,
            "wrist_right": "hand_r", "signature": ["spine_01"], "synthetic_first_frame": false}}}

    Every role in :data:`JOINT_ROLES` is required.
    """
    path = Path(path)
    text = read_text(path, "skeleton table")
    if path.suffix.lower() == ".toml":
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise MocapError(f"invalid TOML: {exc}", path) from None
        except (RecursionError, ValueError) as exc:  # tomllib recurses per nesting level
            raise MocapError(f"invalid TOML: {type(exc).__name__} (nested too deep?)", path) from None
    else:
        data = parse_json(text, path)
    table = data.get("skeletons") if isinstance(data, dict) else None
    if not isinstance(table, dict) or not table:
        raise MocapError("expected a 'skeletons' table of skeleton kinds", path)
    kinds = []
    for name, entry in table.items():
        if not isinstance(entry, dict):
            raise MocapError(f"skeleton {name!r}: expected a table of roles", path)
        missing = [r for r in JOINT_ROLES if not isinstance(entry.get(r), str)]
        if missing:
            raise MocapError(f"skeleton {name!r}: missing roles {', '.join(missing)}", path)
        unknown = set(entry) - set(JOINT_ROLES) - {"signature", "synthetic_first_frame", "description"}
        if unknown:
            raise MocapError(f"skeleton {name!r}: unknown keys {', '.join(sorted(unknown))}", path)
        signature = entry.get("signature", [])
        if not (isinstance(signature, list) and all(isinstance(s, str) for s in signature)):
            raise MocapError(f"skeleton {name!r}: 'signature' must be a list of joint names", path)
        kinds.append(SkeletonKind(str(name), {r: entry[r] for r in JOINT_ROLES}, tuple(signature),
                                  bool(entry.get("synthetic_first_frame", False)),
                                  str(entry.get("description", f"user table {path.name}"))))
    return tuple(kinds)


#: ``SkeletonRoles.kind`` of skeletons found by :mod:`.skeleton_detect` rather than the table.
DETECTED_KIND = "detected"


def detect_roles(names: Sequence[str], parents: np.ndarray, *,
                 extra: Iterable[SkeletonKind] = (), path: str | None = None,
                 offsets: np.ndarray | None = None, pose: np.ndarray | None = None) -> SkeletonRoles:
    """Find the table entry matching a hierarchy's joint names and resolve its roles; when none
    matches, find the roles from names and topology (:func:`.skeleton_detect.detect_human`).

    User kinds in ``extra`` are tried before the built-in ones.

    Args:
        names: joint names, ``joints`` of them.
        parents: ``(joints,)`` parent indices (-1 for roots), to derive left/right sides.
        offsets: ``(joints, 3)`` rest OFFSETs, for the geometric checks of the fallback.
        pose: ``(joints, 3)`` positions of one real frame, the fallback's second try.
    Raises:
        MocapError: ``"not a human skeleton: ..."`` when neither the table nor detection finds one.
    """
    lookup: dict[str, int] = {}
    for index, name in enumerate(names):
        lookup.setdefault(normalise_name(name), index)
    for kind in (*extra, *BUILTIN_KINDS):
        missing = sorted(kind.required_names() - lookup.keys())
        if not missing:
            joints = {role: lookup[normalise_name(joint)] for role, joint in kind.roles.items()}
            limbs = np.array([[joints[a], joints[b]] for a, b in (LIMB_ROLES[n] for n in LIMB_ORDER)],
                             dtype=np.int64)
            reasons = {role: f"role table {kind.name}" for role in kind.roles}
            return SkeletonRoles(kind.name, joints, limbs, joint_sides(parents, joints),
                                 kind.synthetic_first_frame, reasons)
    from .skeleton_detect import detect_human  # the fallback when no table entry matches

    found = detect_human(names, parents, offsets, path=path, pose=pose)
    joints = dict(found.joints)
    limbs = np.array([[joints[a], joints[b]] for a, b in (LIMB_ROLES[n] for n in LIMB_ORDER)],
                     dtype=np.int64)
    return SkeletonRoles(DETECTED_KIND, joints, limbs, joint_sides(parents, joints), False,
                         dict(found.reasons))


def joint_sides(parents: np.ndarray, joints: Mapping[str, int]) -> np.ndarray:
    """Per joint -1 (right), 0 (centre) or +1 (left), from the hierarchy alone.

    A side holds the subtrees of its hip and shoulder joints, plus their ancestors up to (not
    including) the first joint shared with the other side, so clavicles and hip joints count too.
    """
    count = len(parents)
    children: list[list[int]] = [[] for _ in range(count)]
    for joint, parent in enumerate(parents):
        if parent >= 0:
            children[int(parent)].append(joint)

    def ancestors(joint: int) -> list[int]:
        chain = []
        while joint >= 0:
            chain.append(joint)
            joint = int(parents[joint])
        return chain

    side = np.zeros(count, dtype=np.int8)
    for limb in ("hip", "shoulder"):
        left, right = joints[f"{limb}_left"], joints[f"{limb}_right"]
        left_chain, right_chain = ancestors(left), ancestors(right)
        shared = set(left_chain) & set(right_chain)
        for chain, value in ((left_chain, 1), (right_chain, -1)):
            stack = [j for j in chain if j not in shared]
            while stack:
                joint = stack.pop()
                if side[joint] == value:
                    continue
                side[joint] = value
                stack.extend(children[joint])
    return side
