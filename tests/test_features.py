"""features: body frame and 24-D limb feature: known answers on a T-pose, invariance to moving,
turning and scaling the body, the CMU zero-length-axis trap, dtype/shape/unit norms."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import synthetic as syn
from mocapsphere_core.bvh import parse_bvh
from mocapsphere_core.errors import MocapError
from mocapsphere_core.features import FEATURE_DIM, body_frames, limb_features
from mocapsphere_core.kinematics import world_positions
from mocapsphere_core.skeletons import BUILTIN_KINDS, LIMB_ORDER, SkeletonKind, detect_roles

TPOSE = {"upper_leg_left": (0, -1, 0), "upper_leg_right": (0, -1, 0), "lower_leg_left": (0, -1, 0),
         "lower_leg_right": (0, -1, 0), "upper_arm_left": (1, 0, 0), "upper_arm_right": (-1, 0, 0),
         "lower_arm_left": (1, 0, 0), "lower_arm_right": (-1, 0, 0)}


def pose(kind="cmu_cgspeed_mb", motion=None, frames=1, **kwargs):
    root = syn.humanoid(kind, all_positions=(kind == "bandai_namco"), **kwargs)
    if motion is None:
        motion = syn.tpose_motion(root, frames)
    bvh = parse_bvh(syn.write_bvh(root, motion, number_format="%r"))
    roles = detect_roles(bvh.hierarchy.names, bvh.hierarchy.parents)
    return root, bvh, roles, world_positions(bvh)


def random_pose_motion(root, frames, rng, spread=40.0):
    """Joint angles within ±spread degrees around the T-pose (roots keep their position channels)."""
    motion = syn.tpose_motion(root, frames)
    col = 0
    for node, parent in syn.flatten(root):
        for chan in node.channels or ():
            if chan.endswith("rotation"):
                motion[:, col] += rng.uniform(-spread, spread, frames)
            col += 1
    return motion


@pytest.mark.parametrize("kind", syn.HUMANOID_KINDS)
def test_tpose_facing_z_known_answer(kind):
    _, _, roles, positions = pose(kind)
    origins, axes = body_frames(positions, roles)
    np.testing.assert_allclose(origins[0], positions[0, roles.root])
    np.testing.assert_allclose(axes[0], np.eye(3), atol=1e-12)  # OX = +X (left), OY = +Y, OZ = +Z
    feats = limb_features(positions, roles)
    assert feats.shape == (1, FEATURE_DIM) and feats.dtype == np.float32
    expected = np.concatenate([TPOSE[limb] for limb in LIMB_ORDER])
    np.testing.assert_allclose(feats[0], expected, atol=1e-6)


def test_knee_bend_points_lower_leg_back():
    root = syn.humanoid("cmu_cgspeed_mb")
    motion = syn.tpose_motion(root, 1)
    motion[0, syn.column(root, "LeftLeg", "Xrotation")] = 90.0  # shin swings about +X: -Y -> -Z
    _, _, roles, positions = pose(motion=motion)
    feats = limb_features(positions, roles).reshape(8, 3)
    np.testing.assert_allclose(feats[LIMB_ORDER.index("lower_leg_left")], (0, 0, -1), atol=1e-6)
    np.testing.assert_allclose(feats[LIMB_ORDER.index("upper_leg_left")], (0, -1, 0), atol=1e-6)


@pytest.mark.parametrize("kind", syn.HUMANOID_KINDS)
def test_features_invariant_to_rigid_motion_and_scale(kind):
    rng = np.random.default_rng(7)
    root = syn.humanoid(kind, all_positions=(kind == "bandai_namco"))
    motion = random_pose_motion(root, 25, rng)
    _, bvh, roles, positions = pose(kind, motion)
    base = limb_features(positions, roles)
    turns = Rotation.random(25, random_state=3).as_matrix()
    moved = np.einsum("fij,fnj->fni", turns, positions) * 3.7 + rng.uniform(-500, 500, (25, 1, 3))
    np.testing.assert_allclose(limb_features(moved, roles), base, atol=2e-5)
    # The same through the file: a bigger skeleton (scaled OFFSETs) gives the same features.
    big = syn.humanoid(kind, all_positions=(kind == "bandai_namco"), scale=2.5)
    motion_big = motion.copy()
    scaled_offsets = syn.tpose_motion(big, 25)
    is_pos = np.array([c.endswith("position") for n, _ in syn.flatten(big) for c in n.channels])
    motion_big[:, is_pos] = scaled_offsets[:, is_pos]
    _, _, roles_big, pos_big = pose(kind, motion_big, scale=2.5)
    np.testing.assert_allclose(limb_features(pos_big, roles_big), base, atol=2e-5)


def test_turning_the_root_channel_leaves_features():
    rng = np.random.default_rng(11)
    root = syn.humanoid("cmu_cgspeed_mb")
    motion = random_pose_motion(root, 30, rng)
    _, _, roles, positions = pose(motion=motion)
    base = limb_features(positions, roles)
    old = Rotation.from_euler("ZYX", motion[:, 3:6], degrees=True)
    turned = motion.copy()
    turned[:, 3:6] = (Rotation.random(30, random_state=5) * old).as_euler("ZYX", degrees=True)
    turned[:, :3] += rng.uniform(-100, 100, (30, 3))
    _, _, _, moved = pose(motion=turned)
    np.testing.assert_allclose(limb_features(moved, roles), base, atol=2e-5)


def test_unit_norm_and_orthonormal_right_handed_axes():
    rng = np.random.default_rng(2)
    root = syn.humanoid("bandai_namco", all_positions=True)
    _, _, roles, positions = pose("bandai_namco", random_pose_motion(root, 200, rng, spread=90))
    _, axes = body_frames(positions, roles)
    np.testing.assert_allclose(axes @ axes.transpose(0, 2, 1), np.broadcast_to(np.eye(3), axes.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(axes), 1.0, atol=1e-12)
    up = positions[:, roles.spine_top] - positions[:, roles.root]
    np.testing.assert_allclose(axes[:, 1], up / np.linalg.norm(up, axis=1, keepdims=True), atol=1e-12)
    across = positions[:, roles.hip_left] - positions[:, roles.hip_right]
    assert (np.einsum("fi,fi->f", axes[:, 0], across) > 0).all()  # OX points right hip -> left hip
    feats = limb_features(positions, roles)
    assert feats.flags.c_contiguous and feats.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(feats.reshape(-1, 8, 3), axis=2), 1.0, atol=1e-6)
    # each limb really is its bone direction expressed in the frame
    bone = positions[:, roles.limbs[4, 1]] - positions[:, roles.limbs[4, 0]]
    local = np.einsum("fij,fj->fi", axes, bone / np.linalg.norm(bone, axis=1, keepdims=True))
    np.testing.assert_allclose(feats[:, 12:15], local, atol=1e-6)


def _cmu_kind_with(**changes):
    table = {k.name: k for k in BUILTIN_KINDS}["cmu_cgspeed_mb"]
    return SkeletonKind("trap", {**table.roles, **changes}, table.signature)


@pytest.mark.parametrize("changes, words", [
    ({"spine_top": "LowerBack"}, "up axis"),                             # zero OFFSET in cgspeed files
    ({"hip_left": "LHipJoint", "hip_right": "RHipJoint"}, "hip axis"),  # both at the root
    ({"knee_left": "LeftUpLeg"}, "zero-length limb"),
])
def test_cmu_zero_length_axes_raise_never_nan(changes, words):
    _, bvh, _, positions = pose(frames=3)
    roles = detect_roles(bvh.hierarchy.names, bvh.hierarchy.parents, extra=[_cmu_kind_with(**changes)])
    assert roles.kind == "trap"
    with pytest.raises(MocapError, match=words):
        limb_features(positions, roles, "trap.bvh")


def test_hip_axis_parallel_to_up_axis_raises():
    root = syn.humanoid("cmu_cgspeed_mb")
    motion = syn.tpose_motion(root, 2)
    motion[1, syn.column(root, "LowerBack", "Zrotation")] = 90.0  # spine lies along the hip axis
    _, _, roles, positions = pose(motion=motion)
    with pytest.raises(MocapError, match="across the up axis") as info:
        limb_features(positions, roles, "p.bvh")
    assert "first frame 1" in info.value.reason and info.value.path == "p.bvh"


def test_non_finite_positions_raise():
    _, _, roles, positions = pose(frames=2)
    positions = positions.copy()
    positions[1, roles.hip_left, 0] = np.inf
    with pytest.raises(MocapError, match="not finite"):
        limb_features(positions, roles)


def test_overflowing_file_values_raise_not_nan():
    """Huge finite values overflow FK to inf (inf - inf = NaN): must be an error, not NaN features."""
    import warnings

    root = syn.humanoid("bandai_namco", all_positions=True)
    motion = syn.tpose_motion(root, 1)
    motion[0, syn.column(root, "joint_Root", "Xposition")] = 1.7e308
    motion[0, syn.column(root, "Hips", "Xposition")] = 1.7e308
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        _, _, roles, positions = pose("bandai_namco", motion)
        with pytest.raises(MocapError):
            limb_features(positions, roles)
