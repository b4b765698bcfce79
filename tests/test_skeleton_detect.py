"""skeleton_detect: every naming convention of the issue, built from its real joint names with a
human tree (twist bones, fingers, toes, IK helpers, eyes), plus topology-only and non-human trees."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import synthetic as syn
from mocapsphere_core.bvh import BvhMotion, parse_bvh
from mocapsphere_core.errors import MocapError
from mocapsphere_core.motion import motion_from_bvh
from mocapsphere_core.readers import read_motion_file
from mocapsphere_core.skeleton_detect import detect_human, parse_name
from mocapsphere_core.skeletons import JOINT_ROLES, detect_roles

# Rest points in cm, Y up, facing +Z; the body's left is +X (x is mirrored for the right side).
POINTS = {
    "floor": (0, 0, 0), "pelvis": (0, 95, 0), "waist": (0, 100, 0), "spine1": (0, 108, 0),
    "spine2": (0, 118, 0), "spine3": (0, 128, 0), "chest": (0, 138, 0), "neck": (0, 150, 0),
    "neck2": (0, 155, 0), "head": (0, 162, 0), "headtop": (0, 178, 0),
    "hip": (9, 92, 0), "thigh_mid": (9, 71, 0), "knee": (9, 50, 1), "shin_mid": (9, 29, 0),
    "ankle": (9, 8, 0), "heel": (9, 0, -4), "toe": (9, 1, 12), "toe_end": (9, 0, 18),
    "side_pelvis": (9, 100, 2), "breast": (8, 130, 8), "eye": (3, 166, 8),
    "collar": (3, 140, 0), "shoulder": (17, 142, 0), "upperarm_mid": (31, 142, 0), "elbow": (45, 142, -1),
    "forearm_mid": (57, 142, 0), "wrist": (70, 142, 0), "hand": (74, 142, 0), "index1": (78, 142, 2),
    "index2": (81, 142, 2), "middle1": (78, 142, 0), "thumb1": (72, 141, 4), "thumb2": (74, 140, 6),
}

# Per convention: side tokens (left, right); centre rows (name, parent, point) from the root;
# per side rows with {S}; the expected joint of each role (with {S} for the limbs).
CONVENTIONS = {
    "biovision": dict(  # classic Biovision: no toes, no fingers
        sides=("Left", "Right"),
        centre=[("Hips", None, "pelvis"), ("Chest", "Hips", "chest"), ("Neck", "Chest", "neck"),
                ("Head", "Neck", "head")],
        side=[("{S}UpLeg", "Hips", "hip"), ("{S}LowLeg", "{S}UpLeg", "knee"), ("{S}Foot", "{S}LowLeg", "ankle"),
              ("{S}Collar", "Chest", "collar"), ("{S}UpArm", "{S}Collar", "shoulder"),
              ("{S}LowArm", "{S}UpArm", "elbow"), ("{S}Hand", "{S}LowArm", "wrist")],
        expect=("Hips", "Chest", "{S}UpLeg", "{S}LowLeg", "{S}Foot", "{S}UpArm", "{S}LowArm", "{S}Hand")),
    "mocapbank": dict(
        sides=("Left", "Right"),
        centre=[("Hips", None, "pelvis"), ("Chest", "Hips", "spine2"), ("Chest2", "Chest", "chest"),
                ("Neck", "Chest2", "neck"), ("Head", "Neck", "head")],
        side=[("{S}Hip", "Hips", "hip"), ("{S}Knee", "{S}Hip", "knee"), ("{S}Ankle", "{S}Knee", "ankle"),
              ("{S}Toe", "{S}Ankle", "toe"), ("{S}Collar", "Chest2", "collar"),
              ("{S}Shoulder", "{S}Collar", "shoulder"), ("{S}Elbow", "{S}Shoulder", "elbow"),
              ("{S}Wrist", "{S}Elbow", "wrist")],
        expect=("Hips", "Chest", "{S}Hip", "{S}Knee", "{S}Ankle", "{S}Shoulder", "{S}Elbow", "{S}Wrist")),
    "character_creator": dict(  # iClone / CC3: legs hang from CC_Base_Pelvis, the spine from CC_Base_Hip
        sides=("L", "R"),
        centre=[("CC_Base_BoneRoot", None, "floor"), ("CC_Base_Hip", "CC_Base_BoneRoot", "pelvis"),
                ("CC_Base_Pelvis", "CC_Base_Hip", "pelvis"), ("CC_Base_Waist", "CC_Base_Hip", "waist"),
                ("CC_Base_Spine01", "CC_Base_Waist", "spine2"), ("CC_Base_Spine02", "CC_Base_Spine01", "chest"),
                ("CC_Base_NeckTwist01", "CC_Base_Spine02", "neck"),
                ("CC_Base_NeckTwist02", "CC_Base_NeckTwist01", "neck2"),
                ("CC_Base_Head", "CC_Base_NeckTwist02", "head")],
        side=[("CC_Base_{S}_Thigh", "CC_Base_Pelvis", "hip"), ("CC_Base_{S}_Calf", "CC_Base_{S}_Thigh", "knee"),
              ("CC_Base_{S}_Foot", "CC_Base_{S}_Calf", "ankle"), ("CC_Base_{S}_ToeBase", "CC_Base_{S}_Foot", "toe"),
              ("CC_Base_{S}_ThighTwist01", "CC_Base_{S}_Thigh", "thigh_mid"),
              ("CC_Base_{S}_CalfTwist01", "CC_Base_{S}_Calf", "shin_mid"),
              ("CC_Base_{S}_Clavicle", "CC_Base_Spine02", "collar"),
              ("CC_Base_{S}_Upperarm", "CC_Base_{S}_Clavicle", "shoulder"),
              ("CC_Base_{S}_UpperarmTwist01", "CC_Base_{S}_Upperarm", "upperarm_mid"),
              ("CC_Base_{S}_Forearm", "CC_Base_{S}_Upperarm", "elbow"),
              ("CC_Base_{S}_ElbowShareBone", "CC_Base_{S}_Forearm", "elbow"),
              ("CC_Base_{S}_ForearmTwist01", "CC_Base_{S}_Forearm", "forearm_mid"),
              ("CC_Base_{S}_Hand", "CC_Base_{S}_Forearm", "wrist"),
              ("CC_Base_{S}_Index1", "CC_Base_{S}_Hand", "index1"),
              ("CC_Base_{S}_Index2", "CC_Base_{S}_Index1", "index2"),
              ("CC_Base_{S}_Mid1", "CC_Base_{S}_Hand", "middle1"), ("CC_Base_{S}_Thumb1", "CC_Base_{S}_Hand", "thumb1"),
              ("CC_Base_{S}_Eye", "CC_Base_Head", "eye")],
        expect=("CC_Base_Pelvis", "CC_Base_Waist", "CC_Base_{S}_Thigh", "CC_Base_{S}_Calf", "CC_Base_{S}_Foot",
                "CC_Base_{S}_Upperarm", "CC_Base_{S}_Forearm", "CC_Base_{S}_Hand")),
    "3dsmax_biped": dict(  # the thighs hang from "Bip01 Spine", the clavicles from "Bip01 Neck"
        sides=("L", "R"),
        centre=[("Bip01", None, "pelvis"), ("Bip01 Pelvis", "Bip01", "pelvis"),
                ("Bip01 Spine", "Bip01 Pelvis", "waist"),
                ("Bip01 Spine1", "Bip01 Spine", "spine2"), ("Bip01 Spine2", "Bip01 Spine1", "chest"),
                ("Bip01 Neck", "Bip01 Spine2", "neck"), ("Bip01 Head", "Bip01 Neck", "head"),
                ("Bip01 HeadNub", "Bip01 Head", "headtop")],
        side=[("Bip01 {S} Thigh", "Bip01 Spine", "hip"), ("Bip01 {S} Calf", "Bip01 {S} Thigh", "knee"),
              ("Bip01 {S} Foot", "Bip01 {S} Calf", "ankle"), ("Bip01 {S} Toe0", "Bip01 {S} Foot", "toe"),
              ("Bip01 {S} Toe0Nub", "Bip01 {S} Toe0", "toe_end"),
              ("Bip01 {S} Clavicle", "Bip01 Neck", "collar"), ("Bip01 {S} UpperArm", "Bip01 {S} Clavicle", "shoulder"),
              ("Bip01 {S} Forearm", "Bip01 {S} UpperArm", "elbow"),
              ("Bip01 {S} ForeTwist", "Bip01 {S} Forearm", "forearm_mid"),
              ("Bip01 {S} Hand", "Bip01 {S} Forearm", "wrist"), ("Bip01 {S} Finger0", "Bip01 {S} Hand", "thumb1"),
              ("Bip01 {S} Finger01", "Bip01 {S} Finger0", "thumb2"), ("Bip01 {S} Finger1", "Bip01 {S} Hand", "index1")],
        expect=("Bip01 Spine", "Bip01 Spine1", "Bip01 {S} Thigh", "Bip01 {S} Calf", "Bip01 {S} Foot",
                "Bip01 {S} UpperArm", "Bip01 {S} Forearm", "Bip01 {S} Hand")),
    "unreal": dict(  # UE4/UE5 mannequin, with its IK helper bones
        sides=("l", "r"),
        centre=[("root", None, "floor"), ("pelvis", "root", "pelvis"), ("spine_01", "pelvis", "spine1"),
                ("spine_02", "spine_01", "spine2"), ("spine_03", "spine_02", "chest"), ("neck_01", "spine_03", "neck"),
                ("head", "neck_01", "head"), ("ik_foot_root", "root", "floor"), ("ik_hand_root", "root", "floor")],
        side=[("thigh_{S}", "pelvis", "hip"), ("calf_{S}", "thigh_{S}", "knee"), ("foot_{S}", "calf_{S}", "ankle"),
              ("ball_{S}", "foot_{S}", "toe"), ("thigh_twist_01_{S}", "thigh_{S}", "thigh_mid"),
              ("calf_twist_01_{S}", "calf_{S}", "shin_mid"), ("clavicle_{S}", "spine_03", "collar"),
              ("upperarm_{S}", "clavicle_{S}", "shoulder"), ("upperarm_twist_01_{S}", "upperarm_{S}", "upperarm_mid"),
              ("lowerarm_{S}", "upperarm_{S}", "elbow"), ("lowerarm_twist_01_{S}", "lowerarm_{S}", "forearm_mid"),
              ("hand_{S}", "lowerarm_{S}", "wrist"), ("index_01_{S}", "hand_{S}", "index1"),
              ("index_02_{S}", "index_01_{S}", "index2"), ("middle_01_{S}", "hand_{S}", "middle1"),
              ("thumb_01_{S}", "hand_{S}", "thumb1"), ("ik_foot_{S}", "ik_foot_root", "ankle"),
              ("ik_hand_{S}", "ik_hand_root", "wrist")],
        expect=("pelvis", "spine_01", "thigh_{S}", "calf_{S}", "foot_{S}", "upperarm_{S}", "lowerarm_{S}", "hand_{S}")),
    "blender_rigify": dict(  # Rigify metarig names: shoulder.L is the clavicle
        sides=("L", "R"),
        centre=[("spine", None, "pelvis"), ("spine.001", "spine", "spine1"), ("spine.002", "spine.001", "spine2"),
                ("spine.003", "spine.002", "chest"), ("spine.004", "spine.003", "neck"),
                ("spine.005", "spine.004", "neck2"), ("spine.006", "spine.005", "head")],
        side=[("thigh.{S}", "spine", "hip"), ("shin.{S}", "thigh.{S}", "knee"), ("foot.{S}", "shin.{S}", "ankle"),
              ("toe.{S}", "foot.{S}", "toe"), ("heel.02.{S}", "foot.{S}", "heel"),
              ("pelvis.{S}", "spine", "side_pelvis"),
              ("breast.{S}", "spine.003", "breast"), ("shoulder.{S}", "spine.003", "collar"),
              ("upper_arm.{S}", "shoulder.{S}", "shoulder"), ("forearm.{S}", "upper_arm.{S}", "elbow"),
              ("hand.{S}", "forearm.{S}", "wrist"), ("f_index.01.{S}", "hand.{S}", "index1"),
              ("f_index.02.{S}", "f_index.01.{S}", "index2"), ("thumb.01.{S}", "hand.{S}", "thumb1")],
        expect=("spine", "spine.001", "thigh.{S}", "shin.{S}", "foot.{S}", "upper_arm.{S}", "forearm.{S}", "hand.{S}")),
    "l_hip": dict(
        sides=("l", "r"),
        centre=[("pelvis", None, "pelvis"), ("spine1", "pelvis", "spine1"), ("spine2", "spine1", "spine2"),
                ("spine3", "spine2", "chest"), ("neck", "spine3", "neck"), ("head", "neck", "head")],
        side=[("{S}_hip", "pelvis", "hip"), ("{S}_knee", "{S}_hip", "knee"), ("{S}_ankle", "{S}_knee", "ankle"),
              ("{S}_toes", "{S}_ankle", "toe"), ("{S}_collar", "spine3", "collar"),
              ("{S}_shoulder", "{S}_collar", "shoulder"), ("{S}_elbow", "{S}_shoulder", "elbow"),
              ("{S}_wrist", "{S}_elbow", "wrist"), ("{S}_hand", "{S}_wrist", "hand")],
        expect=("pelvis", "spine1", "{S}_hip", "{S}_knee", "{S}_ankle", "{S}_shoulder", "{S}_elbow", "{S}_wrist")),
    "smpl": dict(  # SMPL's 24 joints; L_Foot is the toe joint, L_Hand the knuckles
        sides=("L", "R"),
        centre=[("Pelvis", None, "pelvis"), ("Spine1", "Pelvis", "spine1"), ("Spine2", "Spine1", "spine2"),
                ("Spine3", "Spine2", "chest"), ("Neck", "Spine3", "neck"), ("Head", "Neck", "head")],
        side=[("{S}_Hip", "Pelvis", "hip"), ("{S}_Knee", "{S}_Hip", "knee"), ("{S}_Ankle", "{S}_Knee", "ankle"),
              ("{S}_Foot", "{S}_Ankle", "toe"), ("{S}_Collar", "Spine3", "collar"),
              ("{S}_Shoulder", "{S}_Collar", "shoulder"), ("{S}_Elbow", "{S}_Shoulder", "elbow"),
              ("{S}_Wrist", "{S}_Elbow", "wrist"), ("{S}_Hand", "{S}_Wrist", "hand")],
        expect=("Pelvis", "Spine1", "{S}_Hip", "{S}_Knee", "{S}_Ankle", "{S}_Shoulder", "{S}_Elbow", "{S}_Wrist")),
    "xsens_mvn": dict(  # MVN: vertebrae L5 L3 T12 T8; LeftShoulder is the clavicle
        sides=("Left", "Right"),
        centre=[("Pelvis", None, "pelvis"), ("L5", "Pelvis", "spine1"), ("L3", "L5", "spine2"), ("T12", "L3", "spine3"),
                ("T8", "T12", "chest"), ("Neck", "T8", "neck"), ("Head", "Neck", "head")],
        side=[("{S}UpperLeg", "Pelvis", "hip"), ("{S}LowerLeg", "{S}UpperLeg", "knee"),
              ("{S}Foot", "{S}LowerLeg", "ankle"),
              ("{S}Toe", "{S}Foot", "toe"), ("{S}Shoulder", "T8", "collar"), ("{S}UpperArm", "{S}Shoulder", "shoulder"),
              ("{S}ForeArm", "{S}UpperArm", "elbow"), ("{S}Hand", "{S}ForeArm", "wrist")],
        expect=("Pelvis", "L5", "{S}UpperLeg", "{S}LowerLeg", "{S}Foot", "{S}UpperArm", "{S}ForeArm", "{S}Hand")),
}
ROLE_ORDER = ("root", "spine_top", "hip", "knee", "ankle", "shoulder", "elbow", "wrist")


def build(centre, side_rows, sides, rename=lambda n: n) -> syn.Joint:
    """A BVH joint tree from (name, parent, point) rows; ``{S}`` rows are written once per side."""
    rows = [(n, p, POINTS[k], 0) for n, p, k in centre]
    for token, sign in zip(sides, (1, -1)):
        rows += [(n.replace("{S}", token), p and p.replace("{S}", token), POINTS[k], sign) for n, p, k in side_rows]
    nodes, absolute, root = {}, {}, None
    for name, parent, point, sign in rows:
        at = np.array(point, float) * ([sign or 1, 1, 1])
        absolute[name] = at
        offset = at - (absolute[parent] if parent else 0)
        nodes[name] = syn.joint(rename(name), offset, syn.ROOT6 if parent is None else syn.ROT_ZYX)
        if parent is None:
            root = nodes[name]
        else:
            nodes[parent].children.append(nodes[name])
    for node in nodes.values():
        if not node.children:
            node.end_site = (0.0, 2.0, 0.0)
    return root


def expected_roles(conv) -> dict[str, str]:
    out = {"root": conv["expect"][0], "spine_top": conv["expect"][1]}
    for role, name in zip(ROLE_ORDER[2:], conv["expect"][2:]):
        for token, side in zip(conv["sides"], ("left", "right")):
            out[f"{role}_{side}"] = name.replace("{S}", token)
    return out


def hierarchy(root):
    return parse_bvh(syn.write_bvh(root, syn.tpose_motion(root, 1))).hierarchy


@pytest.mark.parametrize("name", sorted(CONVENTIONS))
def test_convention_detected_from_names(name):
    conv = CONVENTIONS[name]
    hier = hierarchy(build(conv["centre"], conv["side"], conv["sides"]))
    roles = detect_roles(hier.names, hier.parents, offsets=hier.offsets)
    assert roles.kind == "detected"
    got = {role: hier.names[j] for role, j in roles.joints.items()}
    assert got == expected_roles(conv)
    for role in JOINT_ROLES:
        assert roles.reasons[role]
    assert roles.reasons["hip_left"].startswith("name:") and roles.reasons["root"].startswith("topology:")
    # left really is +X (the layout's left) and every left-side joint carries side +1
    assert hier.offsets[roles.joints["hip_left"]][0] > 0 or roles.side[roles.joints["hip_left"]] == 1
    assert roles.side[roles.joints["wrist_left"]] == 1 and roles.side[roles.joints["wrist_right"]] == -1


@pytest.mark.parametrize("name", sorted(CONVENTIONS))
def test_convention_features_match_the_named_joints(name):
    """Under random rotations the 24-D feature is built from exactly the expected joints."""
    conv = CONVENTIONS[name]
    root = build(conv["centre"], conv["side"], conv["sides"])
    rng = np.random.default_rng(3)
    motion = syn.random_motion(root, 5, rng) * 0.3
    bvh = parse_bvh(syn.write_bvh(root, motion), f"{name}.bvh")
    m = motion_from_bvh(bvh)
    names = bvh.hierarchy.names
    expect = expected_roles(conv)
    pos = m.positions
    knee, hip = names.index(expect["knee_left"]), names.index(expect["hip_left"])
    thigh = pos[:, knee] - pos[:, hip]
    thigh /= np.linalg.norm(thigh, axis=1, keepdims=True)
    axes = __import__("mocapsphere_core.features", fromlist=["body_frames"]).body_frames(pos, m.roles)[1]
    local = np.einsum("fij,fj->fi", axes, thigh)
    assert np.allclose(m.features[:, 0:3], local, atol=1e-5)
    assert np.isfinite(m.features).all()


def test_smpl_fbx_prefix_and_namespace():
    conv = CONVENTIONS["smpl"]
    hier = hierarchy(build(conv["centre"], conv["side"], conv["sides"], rename=lambda n: "m_avg_" + n))
    roles = detect_roles(hier.names, hier.parents, offsets=hier.offsets)
    assert hier.names[roles.joints["knee_left"]] == "m_avg_L_Knee"
    hier = hierarchy(build(conv["centre"], conv["side"], conv["sides"], rename=lambda n: "Armature:" + n))
    roles = detect_roles(hier.names, hier.parents, offsets=hier.offsets)
    assert hier.names[roles.joints["elbow_right"]] == "Armature:R_Elbow"


def test_detected_equals_table_on_the_same_rig():
    """A Mixamo rig renamed to Xsens names gives the same features as the Mixamo table entry."""
    root = syn.humanoid("mixamo")
    rng = np.random.default_rng(5)
    motion = syn.random_motion(root, 6, rng) * 0.3
    table = motion_from_bvh(parse_bvh(syn.write_bvh(root, motion)))
    xsens = {"UpLeg": "UpperLeg", "Leg": "LowerLeg", "Arm": "UpperArm"}
    for node, _ in syn.flatten(root):
        base = node.name.split(":")[1]
        for side in ("Left", "Right"):
            if base.startswith(side) and base[len(side):] in xsens:
                base = side + xsens[base[len(side):]]
        node.name = base
    detected = motion_from_bvh(parse_bvh(syn.write_bvh(root, motion)))
    assert table.roles.kind == "mixamo" and detected.roles.kind == "detected"
    assert np.allclose(table.features, detected.features, atol=1e-6)


def _rename_all(root, fmt):
    for i, (node, _) in enumerate(syn.flatten(root)):
        node.name = fmt(i)
    return root


def test_topology_alone_with_meaningless_names_uses_the_toes_for_left():
    conv = CONVENTIONS["unreal"]
    root = _rename_all(build(conv["centre"], conv["side"], conv["sides"]), lambda i: f"j{i:02d}")
    hier = hierarchy(root)
    roles = detect_roles(hier.names, hier.parents, offsets=hier.offsets)
    from mocapsphere_core.skeleton_detect import rest_positions
    rest = rest_positions(hier.parents, hier.offsets)
    for role in ("hip", "knee", "ankle", "shoulder", "elbow", "wrist"):
        assert rest[roles.joints[f"{role}_left"]][0] > 0 > rest[roles.joints[f"{role}_right"]][0], role
    assert np.allclose(rest[roles.joints["knee_left"]], POINTS["knee"])
    assert np.allclose(rest[roles.joints["elbow_right"]], np.array(POINTS["elbow"]) * [-1, 1, 1])
    assert np.allclose(rest[roles.root], POINTS["pelvis"])
    assert "geometry" in roles.reasons["hip_left"] and "topology" in roles.reasons["elbow_left"]
    # mirrored geometry (the figure faces -Z): still the anatomical left, found from the toes
    flipped = _rename_all(build(conv["centre"], conv["side"], conv["sides"]), lambda i: f"j{i:02d}")
    for node, _ in syn.flatten(flipped):
        node.offset = (-node.offset[0], node.offset[1], -node.offset[2])
    hier = hierarchy(flipped)
    rest = rest_positions(hier.parents, hier.offsets)
    roles = detect_roles(hier.names, hier.parents, offsets=hier.offsets)
    assert rest[roles.joints["hip_left"]][0] < 0  # faces -Z, so its left is -X


def test_topology_with_side_words_only():
    conv = CONVENTIONS["unreal"]
    root = build(conv["centre"], conv["side"], conv["sides"])
    for i, (node, _) in enumerate(syn.flatten(root)):
        side = node.name.rsplit("_", 1)[-1] if node.name.endswith(("_l", "_r")) else None
        node.name = f"bone{i}_{side.upper()}" if side else f"bone{i}"
    hier = hierarchy(root)
    roles = detect_roles(hier.names, hier.parents, offsets=hier.offsets)
    assert hier.names[roles.joints["wrist_left"]].endswith("_L")
    assert hier.names[roles.joints["knee_right"]].endswith("_R")
    assert "names of the chain" in roles.reasons["knee_right"]


def _quadruped():
    """Hind legs at the pelvis, front legs at the chest, a horizontal spine, a tail, a head."""
    def leg(prefix, x, z):
        return syn.joint(f"{prefix}1", (x, 0, 0), children=[syn.joint(f"{prefix}2", (0, -30, 0), children=[
            syn.joint(f"{prefix}3", (0, -30, 0), children=[syn.joint(f"{prefix}4", (0, -5, 5))])])])
    head = syn.joint("neck", (0, 10, 10), children=[syn.joint("skull", (0, 5, 10))])
    chest = syn.joint("c", (0, 0, 60), children=[leg("fa", 10, 0), leg("fb", -10, 0), head])
    tail = syn.joint("t1", (0, 0, -10), children=[syn.joint("t2", (0, 0, -10))])
    return syn.joint("pelvis", (0, 70, 0), syn.ROOT6, [leg("ha", 10, 0), leg("hb", -10, 0), tail,
                                                      syn.joint("s1", (0, 0, 30), children=[chest])])


def test_non_human_trees_are_refused_by_name():
    quad = hierarchy(_quadruped())
    with pytest.raises(MocapError, match="not a human skeleton") as info:
        detect_roles(quad.names, quad.parents, offsets=quad.offsets, path="dog.bvh")
    assert "spine does not rise" in info.value.reason and info.value.path == "dog.bvh"
    snake = syn.joint("s0", (0, 0, 0), syn.ROOT6)
    node = snake
    for i in range(1, 12):
        child = syn.joint(f"s{i}", (0, 0, 10))
        node.children.append(child)
        node = child
    hier = hierarchy(snake)
    with pytest.raises(MocapError, match="0 pair"):
        detect_roles(hier.names, hier.parents, offsets=hier.offsets)
    conv = CONVENTIONS["mocapbank"]
    legs_only = [r for r in conv["side"] if r[2] in ("hip", "knee", "ankle", "toe")]
    hier = hierarchy(build(conv["centre"], legs_only, conv["sides"]))
    with pytest.raises(MocapError) as info:
        detect_roles(hier.names, hier.parents, offsets=hier.offsets)
    assert "left shoulder-elbow-wrist chain" in info.value.reason
    assert "finds 1 pair(s) of mirrored limb chains" in info.value.reason


def test_no_side_names_and_no_toes_is_refused():
    conv = CONVENTIONS["biovision"]
    root = _rename_all(build(conv["centre"], conv["side"], conv["sides"]), lambda i: f"n{i}")
    hier = hierarchy(root)
    with pytest.raises(MocapError, match="left and right cannot be told apart"):
        detect_roles(hier.names, hier.parents, offsets=hier.offsets)


def _sw(name):
    parts = parse_name(name)
    return parts.side, parts.word


def test_parse_name_examples():
    assert _sw("Bip01 L UpperArm") == (1, "upperarm")
    assert _sw("thigh.L") == (1, "thigh") and _sw("DEF-shin.R") == (-1, "shin")
    assert _sw("lfemur") == (1, "femur") and _sw("rradius") == (-1, "radius")
    assert parse_name("L5").side == 0 and parse_name("Root").side == 0 and parse_name("Radius").side == 0
    assert parse_name("upperarm_twist_01_l").word == "upperarmtwist"  # never a role
    assert _sw("mixamorig:RightForeArm") == (-1, "forearm")


def test_table_still_wins_for_table_skeletons():
    for kind in syn.HUMANOID_KINDS:
        hier = hierarchy(syn.humanoid(kind))
        assert detect_roles(hier.names, hier.parents, offsets=hier.offsets).kind == kind


def test_detect_human_without_offsets_names_only():
    conv = CONVENTIONS["smpl"]
    hier = hierarchy(build(conv["centre"], conv["side"], conv["sides"]))
    det = detect_human(hier.names, hier.parents, None)
    assert hier.names[det.joints["spine_top"]] == "Spine1" and det.method == "names"


SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


@pytest.mark.shared_data
def test_real_skeletons_with_every_name_removed_get_the_table_roles():
    """cgspeed CMU, Bandai Namco 1 and 2 and CMU ASF/AMC with all joints renamed j0, j1, ...: the
    topology (and the toes for left/right) finds exactly the joints the role table names. (Over
    all 385 shared files: 383 the same, 2 Bandai dash/run clips with left and right swapped,
    because their first frame, where a posed rig is judged, leans; names fix that.)"""
    files = [SHARED / "asf-amc" / "11_01.amc"]
    for folder in ("cmu", "bandai1", "bandai2"):
        files += sorted((SHARED / folder / "bvh").glob("*.bvh"))[:4]
    files = [f for f in files if f.exists()]
    if len(files) < 5:
        pytest.skip("../shared/data not found")
    for f in files:
        bvh = read_motion_file(f)[1]
        table = motion_from_bvh(bvh, positions=False)
        anon = dataclasses.replace(bvh.hierarchy, names=tuple(f"j{i}" for i in range(bvh.hierarchy.num_joints)))
        found = motion_from_bvh(BvhMotion(bvh.path, anon, bvh.frame_time, bvh.motion), positions=False)
        assert found.roles.kind == "detected"
        assert dict(found.roles.joints) == dict(table.roles.joints), f.name
        assert np.array_equal(found.features, table.features)


def test_random_trees_are_not_human():
    for seed in range(15):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(20, 800))
        parents = np.array([-1] + [int(rng.integers(max(0, i - 20), i)) for i in range(1, n)])
        with pytest.raises(MocapError, match="not a human skeleton"):
            detect_human([f"j{i}" for i in range(n)], parents, rng.normal(size=(n, 3)),
                         pose=np.cumsum(rng.normal(size=(n, 3)), axis=0))


def test_skeleton_command_explains_each_file(tmp_path):
    import subprocess
    import sys

    conv = CONVENTIONS["3dsmax_biped"]
    root = build(conv["centre"], conv["side"], conv["sides"])
    biped = syn.write_file(tmp_path / "biped.bvh", syn.write_bvh(root, syn.tpose_motion(root, 3)))
    dog = syn.write_file(tmp_path / "dog.bvh", syn.write_bvh(_quadruped(), syn.tpose_motion(_quadruped(), 3)))
    rig = syn.humanoid("mixamo")
    mix = syn.write_file(tmp_path / "mixamo.bvh", syn.write_bvh(rig, syn.tpose_motion(rig, 2)))
    out = subprocess.run([sys.executable, "-m", "mocapsphere_core.cli", "skeleton", str(biped), str(dog), str(mix)],
                         capture_output=True, text=True)
    assert out.returncode == 1  # one file refused
    text = out.stdout
    assert f"{biped}: 3 frames at 120 fps, 34 joints, skeleton detected" in text
    assert "hip_left        Bip01 L Thigh" in text and "name: side 'L', bone 'thigh', nearest above the knee" in text
    assert "root            Bip01 Spine                  topology: common ancestor of the two hips" in text
    assert f"{dog}: refused: not a human skeleton:" in text and "spine does not rise" in text
    assert f"{mix}: 2 frames at 120 fps" in text and "skeleton mixamo (role table" in text
    assert "frame rates: not checked" in text
