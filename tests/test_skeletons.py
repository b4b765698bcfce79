"""skeletons: detection of the built-in kinds, user role tables (JSON, TOML), unknown skeletons, sides."""

from __future__ import annotations

import json

import numpy as np
import pytest

import synthetic as syn
from mocapsphere_core.bvh import parse_bvh
from mocapsphere_core.errors import MocapError
from mocapsphere_core.skeletons import (BUILTIN_KINDS, JOINT_ROLES, LIMB_ORDER, LIMB_ROLES, detect_roles,
                                        load_role_table, normalise_name)


def hierarchy_of(root):
    bvh = parse_bvh(syn.write_bvh(root, syn.tpose_motion(root, 1)))
    return bvh.hierarchy


def renamed(root, mapping):
    for node, _ in syn.flatten(root):
        node.name = mapping.get(node.name, node.name)
    return root


@pytest.mark.parametrize("kind", syn.HUMANOID_KINDS)
def test_builtin_kinds_detected(kind):
    hier = hierarchy_of(syn.humanoid(kind))
    roles = detect_roles(hier.names, hier.parents)
    assert roles.kind == kind
    table = {k.name: k for k in BUILTIN_KINDS}[kind]
    for role in JOINT_ROLES:
        assert normalise_name(hier.names[roles.joints[role]]) == normalise_name(table.roles[role])
    assert roles.limbs.shape == (8, 2)
    for i, limb in enumerate(LIMB_ORDER):
        start, end = LIMB_ROLES[limb]
        assert roles.limbs[i].tolist() == [roles.joints[start], roles.joints[end]]
    assert roles.synthetic_first_frame == (kind == "cmu_cgspeed_mb")
    assert (roles.root, roles.spine_top, roles.hip_left, roles.hip_right) == tuple(
        roles.joints[r] for r in ("root", "spine_top", "hip_left", "hip_right"))


def test_mixamo_prefix_is_ignored_and_case_folded():
    hier = hierarchy_of(syn.humanoid("mixamo"))
    assert all(n.startswith("mixamorig:") for n in hier.names)
    assert detect_roles(hier.names, hier.parents).kind == "mixamo"
    upper = [n.upper() for n in hier.names]
    assert detect_roles(upper, hier.parents).kind == "mixamo"
    other = [n.replace("mixamorig:", "Character1:") for n in hier.names]
    assert detect_roles(other, hier.parents).kind == "mixamo"


def test_cgspeed_signature_tells_it_from_mixamo():
    root = syn.humanoid("cmu_cgspeed_mb")
    hier = hierarchy_of(root)
    assert detect_roles(hier.names, hier.parents).kind == "cmu_cgspeed_mb"
    names = ["Waist" if n == "LowerBack" else n for n in hier.names]  # signature joint gone
    assert detect_roles(names, hier.parents).kind == "mixamo"


RIG = {"joint_Root": "base", "Hips": "pelvis", "Spine": "spine_02", "Chest": "spine_03",
       "UpperLeg_L": "thigh_l", "UpperLeg_R": "thigh_r", "LowerLeg_L": "calf_l", "LowerLeg_R": "calf_r",
       "Foot_L": "foot_l", "Foot_R": "foot_r", "Shoulder_L": "clavicle_l", "Shoulder_R": "clavicle_r",
       "UpperArm_L": "upperarm_l", "UpperArm_R": "upperarm_r", "LowerArm_L": "lowerarm_l",
       "LowerArm_R": "lowerarm_r", "Hand_L": "hand_l", "Hand_R": "hand_r"}
RIG_ROLES = {"root": "pelvis", "spine_top": "spine_02", "hip_left": "thigh_l", "hip_right": "thigh_r",
             "knee_left": "calf_l", "knee_right": "calf_r", "ankle_left": "foot_l", "ankle_right": "foot_r",
             "shoulder_left": "upperarm_l", "shoulder_right": "upperarm_r", "elbow_left": "lowerarm_l",
             "elbow_right": "lowerarm_r", "wrist_left": "hand_l", "wrist_right": "hand_r"}


def _toml(entry):
    lines = ["[skeletons.my_rig]"]
    for key, value in entry.items():
        lines.append(f"{key} = {json.dumps(value)}")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("suffix", [".json", ".toml"])
def test_user_table_json_and_toml(tmp_path, suffix):
    entry = {**RIG_ROLES, "signature": ["spine_03"], "synthetic_first_frame": True, "description": "ue rig"}
    text = json.dumps({"skeletons": {"my_rig": entry}}) if suffix == ".json" else _toml(entry)
    path = syn.write_file(tmp_path / f"rigs{suffix}", text)
    kinds = load_role_table(path)
    assert [k.name for k in kinds] == ["my_rig"] and kinds[0].synthetic_first_frame
    hier = hierarchy_of(renamed(syn.humanoid("bandai_namco"), RIG))
    found = detect_roles(hier.names, hier.parents)  # the names alone find it (not the table) ...
    assert found.kind == "detected" and hier.names[found.hip_left] == "thigh_l"
    roles = detect_roles(hier.names, hier.parents, extra=kinds)  # ... and the user's table wins
    assert roles.kind == "my_rig" and roles.synthetic_first_frame
    assert hier.names[roles.hip_left] == "thigh_l" and hier.names[roles.spine_top] == "spine_02"


def test_user_kinds_come_before_builtin(tmp_path):
    table = {k.name: k for k in BUILTIN_KINDS}["mixamo"]
    entry = dict(table.roles, spine_top="Spine1")
    path = syn.write_file(tmp_path / "t.json", json.dumps({"skeletons": {"mine": entry}}))
    hier = hierarchy_of(syn.humanoid("mixamo"))
    roles = detect_roles(hier.names, hier.parents, extra=load_role_table(path))
    assert roles.kind == "mine" and hier.names[roles.spine_top] == "mixamorig:Spine1"


@pytest.mark.parametrize("content, words", [
    ('{"skeletons": {"r": {"root": "a"}}}', "missing roles"),
    ('{"skeletons": {}}', "skeletons"),
    ('[1, 2]', "skeletons"),
    ('{"skeletons": {"r": 3}}', "table of roles"),
    ('{"skeletons": {"r": ' + json.dumps({**RIG_ROLES, "elbow": "x"}) + '}}', "unknown keys"),
    ('{"skeletons": {"r": ' + json.dumps({**RIG_ROLES, "signature": "spine"}) + '}}', "signature"),
    ('{"skeletons":\n {"r": ,}}', "malformed JSON"),
])
def test_bad_json_tables(tmp_path, content, words):
    path = syn.write_file(tmp_path / "t.json", content)
    with pytest.raises(MocapError, match=words) as info:
        load_role_table(path)
    assert info.value.path == str(path)
    if words == "malformed JSON":
        assert info.value.line == 2


def test_bad_toml_and_missing_file(tmp_path):
    with pytest.raises(MocapError, match="invalid TOML"):
        load_role_table(syn.write_file(tmp_path / "t.toml", "[skeletons.r\nroot = 1\n"))
    with pytest.raises(MocapError, match="cannot read"):
        load_role_table(tmp_path / "missing.json")


def test_unknown_skeleton_is_a_clear_error():
    leaf = syn.joint("b", (0, 1, 0))
    hier = hierarchy_of(syn.joint("a", (0, 0, 0), syn.ROOT6, [leaf]))
    with pytest.raises(MocapError) as info:
        detect_roles(hier.names, hier.parents, path="rig.bvh", offsets=hier.offsets)
    err = info.value
    assert err.path == "rig.bvh" and err.reason.startswith("not a human skeleton: ")
    assert "left hip-knee-ankle chain" in err.reason and "mirrored limb chains" in err.reason


@pytest.mark.parametrize("kind", syn.HUMANOID_KINDS)
def test_sides(kind):
    hier = hierarchy_of(syn.humanoid(kind))
    roles = detect_roles(hier.names, hier.parents)
    side = roles.side
    assert side.shape == (hier.num_joints,) and side.dtype == np.int8
    for role, j in roles.joints.items():
        expected = 1 if role.endswith("_left") else -1 if role.endswith("_right") else 0
        assert side[j] == expected, (role, hier.names[j])
    # Whole subtrees: everything under a left hip or shoulder is left.
    for j in range(hier.num_joints):
        p = hier.parents[j]
        if p >= 0 and side[p] != 0:
            assert side[j] == side[p]
    assert (side == 1).sum() == (side == -1).sum()  # the synthetic humanoids are symmetric


def test_sides_include_collar_and_hip_joints():
    hier = hierarchy_of(syn.humanoid("cmu_cgspeed_mb"))
    side = detect_roles(hier.names, hier.parents).side
    by_name = dict(zip(hier.names, side.tolist()))
    assert by_name["LHipJoint"] == 1 and by_name["RHipJoint"] == -1
    assert by_name["LeftShoulder"] == 1 and by_name["RightShoulder"] == -1
    assert by_name["Hips"] == by_name["Spine1"] == by_name["Head"] == by_name["LowerBack"] == 0
