"""motion: load_motion ties file, roles, positions and features; first_frame and the synthetic T-pose."""

from __future__ import annotations

import json

import numpy as np
import pytest

import synthetic as syn
from mocapsphere_core.bvh import parse_bvh
from mocapsphere_core.errors import MocapError
from mocapsphere_core.motion import load_motion, motion_from_bvh
from mocapsphere_core.skeletons import BUILTIN_KINDS, SkeletonKind, load_role_table


def write_humanoid(tmp_path, kind, frames=5, frame_time=1 / 120, name=None, seed=0):
    root = syn.humanoid(kind, all_positions=(kind == "bandai_namco"))
    motion = syn.tpose_motion(root, frames)
    rot = np.array([c.endswith("rotation") for n, _ in syn.flatten(root) for c in n.channels])
    motion[1:, rot] += np.random.default_rng(seed).uniform(-20, 20, (frames - 1, rot.sum()))
    return syn.write_file(tmp_path / (name or f"{kind}.bvh"), syn.write_bvh(root, motion, frame_time))


def test_cgspeed_tpose_frame_is_skipped_by_default(tmp_path):
    path = write_humanoid(tmp_path, "cmu_cgspeed_mb")
    motion = load_motion(path)
    assert motion.first_frame == 1 and motion.roles.kind == "cmu_cgspeed_mb"
    assert load_motion(path, include_tpose=True).first_frame == 0
    assert motion.num_frames == 5  # the T-pose stays loadable


def test_bandai_and_others_start_at_frame_zero(tmp_path):
    for kind in ("bandai_namco", "mixamo", "cmu_cgspeed_daz", "cmu_amc2bvh"):
        assert load_motion(write_humanoid(tmp_path, kind)).first_frame == 0


def test_single_frame_cgspeed_keeps_frame_zero(tmp_path):
    assert load_motion(write_humanoid(tmp_path, "cmu_cgspeed_mb", frames=1)).first_frame == 0


def test_fields_shapes_and_frame_time(tmp_path):
    path = write_humanoid(tmp_path, "bandai_namco", frames=7, frame_time=1 / 30)
    motion = load_motion(path)
    joints = motion.bvh.hierarchy.num_joints
    assert motion.path == str(path) and motion.frame_time == pytest.approx(1 / 30)
    assert motion.positions.shape == (7, joints, 3) and motion.positions.dtype == np.float64
    assert motion.features.shape == (7, 24) and motion.features.dtype == np.float32
    assert motion.names == motion.bvh.hierarchy.names
    np.testing.assert_array_equal(motion.parents, motion.bvh.hierarchy.parents)
    assert load_motion(path, frame_time=0.01).frame_time == 0.01


def test_positions_false_gives_the_same_features(tmp_path):
    path = write_humanoid(tmp_path, "cmu_cgspeed_mb", frames=9, seed=4)
    full = load_motion(path)
    lean = load_motion(path, positions=False)
    np.testing.assert_array_equal(lean.features, full.features)
    wanted = full.roles.feature_joints()
    assert lean.positions.shape == (9, len(wanted), 3)
    np.testing.assert_allclose(lean.positions, full.positions[:, wanted])


def test_user_skeletons_are_used(tmp_path):
    table = {k.name: k for k in BUILTIN_KINDS}["mixamo"]
    path = syn.write_file(tmp_path / "t.json",
                          json.dumps({"skeletons": {"mine": {**table.roles, "synthetic_first_frame": True}}}))
    motion = load_motion(write_humanoid(tmp_path, "mixamo"), skeletons=load_role_table(path))
    assert motion.roles.kind == "mine" and motion.first_frame == 1


def test_no_frames_and_unknown_skeleton_are_errors(tmp_path):
    root = syn.humanoid("bandai_namco", all_positions=True)
    empty = syn.write_file(tmp_path / "empty.bvh", syn.write_bvh(root, np.zeros((0, syn.channel_count(root)))))
    with pytest.raises(MocapError, match="no frames") as info:
        load_motion(empty)
    assert info.value.path == str(empty)
    odd = syn.joint("a", (0, 0, 0), syn.ROOT6, [syn.joint("b", (0, 1, 0))])
    with pytest.raises(MocapError, match="not a human skeleton"):
        motion_from_bvh(parse_bvh(syn.write_bvh(odd, np.zeros((2, 9))), "odd.bvh"))


def test_extra_kind_objects_accepted():
    table = {k.name: k for k in BUILTIN_KINDS}["cmu_amc2bvh"]
    kind = SkeletonKind("amc_tpose", dict(table.roles), synthetic_first_frame=True)
    root = syn.humanoid("cmu_amc2bvh")
    bvh = parse_bvh(syn.write_bvh(root, syn.tpose_motion(root, 3)))
    assert motion_from_bvh(bvh, skeletons=[kind]).first_frame == 1
    assert motion_from_bvh(bvh, skeletons=[kind], include_tpose=True).first_frame == 0
